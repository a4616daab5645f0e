"""The implementations measured, each timed over the same window of training steps.

A ``Case`` is one measurement. Every impl times env steps ``start = warmup + skip`` to
``end = start + window``: the wall time between "env step ``start`` taken" and "env step
``end`` taken", which holds exactly ``window`` env steps and ``window`` gradient updates.
Buffers are first pre-filled with ``prefill`` synthetic transitions (``bench.settings``) so
that sampling costs what it costs in a buffer that large; the warm-up then runs as usual.

The TD3 rows (``ddpg-tui-td3``, ``ddpg-tui-td3-float32``, ``sb3-td3``, ``cleanrl-td3``) time
the same window on the same settings with TD3's update: two critics, target policy smoothing,
and the actor and targets updated every ``policy_delay``-th critic update.

Add an impl by writing ``measure(case, threads) -> rates(...)`` and registering it in ``IMPLS``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym

from bench.settings import EPISODE, STRATEGIES, Settings, synthetic
from ddpg.run.resources import env_dims


@dataclass(frozen=True)
class Case:
    env: str
    strategy: str
    buffer: int
    impl: str
    prefill: int = 0
    skip: int = 100
    window: int = 1_000
    seed: int = 0
    settings: Settings = field(default_factory=Settings)

    @property
    def start(self) -> int:
        return self.settings.warmup + self.skip

    @property
    def end(self) -> int:
        return self.start + self.window


def stamp() -> tuple[float, float]:
    """(wall, CPU) seconds; CPU time is this process's, every thread included."""
    return time.perf_counter(), time.process_time()


def rates(case: Case, clock: dict[int, tuple]) -> dict[str, float]:
    """Steps per wall second (``sps``) and per CPU second (``cpu_sps``: a busy machine, whose
    other processes take turns on the cores, slows it far less) between the two marks."""
    if not (clock.get(case.start) and clock.get(case.end)):
        raise RuntimeError(f"steps {case.start} and {case.end} were not both reached (marks: {sorted(clock)})")
    (w0, c0), (w1, c1) = clock[case.start], clock[case.end]
    return {"sps": case.window / (w1 - w0), "cpu_sps": case.window / (c1 - c0)}


def _prefill(case: Case):
    return synthetic(case.env, *env_dims(case.env), min(case.prefill, case.buffer), case.seed)


# -- ddpg-tui ------------------------------------------------------------------------------
LOG_EVERY = 50  # Update events come every LOG_EVERY updates: skip and window are multiples


def ddpg_tui_config(case: Case, threads: int, seed: int | None = None, matmul: str = "auto",
                    algorithm: str = "ddpg"):
    """The RunConfig every ddpg-tui row trains with (``seed``: the case's by default;
    ``matmul``: agent.matmul, "auto" as a user's run has it; ``algorithm``: agent.algorithm,
    "td3" with the settings' policy noise, noise clip and policy delay)."""
    from ddpg.configuration.builder import build_config

    s = case.settings
    if case.skip % LOG_EVERY or case.window % LOG_EVERY:
        raise ValueError(f"ddpg-tui: skip and window must be multiples of {LOG_EVERY}")
    td3 = {"policy_noise": s.policy_noise, "noise_clip": s.noise_clip, "policy_delay": s.policy_delay,
           "implementation": "fused"} if algorithm == "td3" else {}  # fused: DDPG's default already
    return build_config(None, {
        "env": {"id": case.env},
        "agent": {"algorithm": algorithm, "hidden": list(s.hidden), "batch_size": s.batch_size,
                  "actor_lr": s.lr, "critic_lr": s.lr, "gamma": s.gamma, "tau": s.tau, "matmul": matmul,
                  "noise": {"kind": "gaussian", "sigma": s.noise_sigma}, **td3},
        "buffer": {"size": case.buffer, "strategy": STRATEGIES[case.strategy]},
        "train": {"steps": case.end, "warmup_steps": s.warmup, "eval_every": 10**9,
                  "log_every": LOG_EVERY, "seed": case.seed if seed is None else seed, "threads": threads},
    })


def ddpg_tui(case: Case, threads: int, matmul: str = "auto", algorithm: str = "ddpg") -> dict[str, float]:
    from ddpg.run.trainer import Trainer

    config = ddpg_tui_config(case, threads, matmul=matmul, algorithm=algorithm)
    trainer = Trainer(config)
    add, written = trainer.buffer.add, 0
    for obs, action, reward, next_obs, done in _prefill(case):
        for i in range(len(reward)):
            add(obs[i], action[i], float(reward[i]), next_obs[i], bool(done[i]))
            written += 1
            if written % EPISODE == 0:
                trainer.buffer.end_episode()
    trainer.buffer.end_episode()
    return timed_run(trainer, case)


def timed_run(trainer, case: Case) -> dict[str, float]:
    """``rates`` of ``trainer``'s own run between the case's start and end steps."""
    from ddpg.run.events import Finished, Update

    clock: dict[int, tuple] = {}
    events = trainer.run()
    for event in events:  # an Update at step s arrives right after update s (and env step s)
        if isinstance(event, Update):
            clock[event.step] = stamp()
            if event.step >= case.end:
                break
        elif isinstance(event, Finished):  # before `end`: failed, or too few updates to time
            raise RuntimeError(f"ddpg-tui run {event.status} at step {event.step} with updates "
                               f"timed at {sorted(clock)}: {event.message or 'buffer < batch?'}")
    events.close()  # skips the final evaluation
    return rates(case, clock)


# -- Stable-Baselines3 ------------------------------------------------------------------------
def sb3_model(case: Case, algorithm: str = "ddpg"):
    """SB3's DDPG or TD3 (``algorithm``) on the case's settings, every one set explicitly: SB3's
    own defaults differ (TD3's: 400-300 networks, no exploration noise, 100 warm-up steps)."""
    import numpy as np
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    s = case.settings
    env = gym.make(case.env)
    act_dim = env.action_space.shape[0]
    td3 = {"policy_delay": s.policy_delay, "target_policy_noise": s.policy_noise,
           "target_noise_clip": s.noise_clip} if algorithm == "td3" else {}
    return (TD3 if algorithm == "td3" else DDPG)(
        "MlpPolicy", env, learning_rate=s.lr, buffer_size=case.buffer, learning_starts=s.warmup,
        batch_size=s.batch_size, tau=s.tau, gamma=s.gamma, train_freq=1, gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(act_dim), s.noise_sigma * np.ones(act_dim)),
        policy_kwargs={"net_arch": list(s.hidden)}, device="cpu", seed=case.seed, **td3,
    )


def sb3(case: Case, threads: int, algorithm: str = "ddpg") -> dict[str, float]:
    import numpy as np
    from stable_baselines3.common.callbacks import BaseCallback

    clock: dict[int, tuple] = {}

    class Clock(BaseCallback):  # on_step runs after each env step, before that step's update
        def _on_step(self) -> bool:
            if self.num_timesteps in (case.start, case.end):
                clock[self.num_timesteps] = stamp()
            return self.num_timesteps < case.end

    model = sb3_model(case, algorithm)
    rb = model.replay_buffer
    for obs, action, reward, next_obs, done in _prefill(case):
        idx = (rb.pos + np.arange(len(reward))) % rb.buffer_size
        rb.observations[idx, 0], rb.next_observations[idx, 0] = obs, next_obs
        rb.actions[idx, 0], rb.rewards[idx, 0], rb.dones[idx, 0] = action, reward, done
        rb.full = rb.full or rb.pos + len(reward) >= rb.buffer_size
        rb.pos = int((rb.pos + len(reward)) % rb.buffer_size)
    model.learn(total_timesteps=case.end + 1, callback=Clock())
    return rates(case, clock)


def sb3_td3(case: Case, threads: int) -> dict[str, float]:
    return sb3(case, threads, algorithm="td3")


# -- CleanRL-style loops --------------------------------------------------------------------
def cleanrl(case: Case, threads: int) -> dict[str, float]:
    from bench import cleanrl_ddpg

    clock = {case.start: (), case.end: ()}
    cleanrl_ddpg.train(case.env, case.settings, case.buffer, case.end, seed=case.seed,
                       prefill=_prefill(case), clock=clock)
    return rates(case, clock)


def cleanrl_td3(case: Case, threads: int) -> dict[str, float]:
    from bench import cleanrl_td3 as loop

    clock = {case.start: (), case.end: ()}
    loop.train(case.env, case.settings, case.buffer, case.end, seed=case.seed, prefill=_prefill(case), clock=clock)
    return rates(case, clock)


@dataclass(frozen=True)
class Impl:
    measure: Callable[[Case, int], dict[str, float]]
    strategies: tuple[str, ...]  # the sampling strategies it can be measured with
    module: str | None = None  # an optional dependency; rows are skipped without it
    algorithm: str = "ddpg"  # "td3": a TD3 row (bench.harness.Mode.td3_buffers says where)


def ddpg_tui_float32(case: Case, threads: int) -> dict[str, float]:
    """ddpg-tui with every product in float32: what "auto" gives on a CPU without native
    bfloat16 products, most laptops and servers (on such a CPU the two rows measure the same)."""
    return ddpg_tui(case, threads, matmul="float32")


def ddpg_tui_td3(case: Case, threads: int) -> dict[str, float]:
    """ddpg-tui's TD3 on the fused path (ddpg/algorithm/fused_td3.py), products "auto":
    bfloat16 where the CPU multiplies it natively, else float32."""
    return ddpg_tui(case, threads, algorithm="td3")


def ddpg_tui_td3_float32(case: Case, threads: int) -> dict[str, float]:
    """ddpg-tui's fused TD3 with every product in float32."""
    return ddpg_tui(case, threads, matmul="float32", algorithm="td3")


IMPLS: dict[str, Impl] = {
    "ddpg-tui": Impl(ddpg_tui, tuple(STRATEGIES)),
    "ddpg-tui-float32": Impl(ddpg_tui_float32, ("uniform",)),
    "sb3": Impl(sb3, ("uniform",), "stable_baselines3"),
    "cleanrl": Impl(cleanrl, ("uniform",)),
    "ddpg-tui-td3": Impl(ddpg_tui_td3, ("uniform",), algorithm="td3"),
    "ddpg-tui-td3-float32": Impl(ddpg_tui_td3_float32, ("uniform",), algorithm="td3"),
    "sb3-td3": Impl(sb3_td3, ("uniform",), "stable_baselines3", algorithm="td3"),
    "cleanrl-td3": Impl(cleanrl_td3, ("uniform",), algorithm="td3"),
}

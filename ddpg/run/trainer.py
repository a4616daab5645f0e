"""The training loop of Algorithm 1 as an iterator of typed events.

``train(config)`` is lazy: a consumer that stops pulling events pauses training, and one
that asks ``should_stop`` ends it at the next episode boundary with status ``interrupted``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch

from ddpg.algorithm.build import make_agent
from ddpg.algorithm.noise import make_noise
from ddpg.algorithm.update_stats import UpdateStats
from ddpg.checkpoints.buffer_chunks import FOLDER, ChunkWriter
from ddpg.checkpoints.files import BUFFER_FILES, LATEST, CheckpointError, load_checkpoint, save_checkpoint
from ddpg.checkpoints.names import has_checkpoint
from ddpg.checkpoints.policy_files import PolicyInfo, actor_from
from ddpg.configuration.models import RunConfig
from ddpg.envs.make import EpisodeProgress, make_env
from ddpg.run import rng
from ddpg.run.events import (STOPPED_EARLY, Checkpoint, Episode, Eval, Event, FinalEval, Finished, RunStarted,
                              Update)
from ddpg.run.policy_evaluation import evaluate_policy, final_eval_seed
from ddpg.run.policy_keeper import PolicyKeeper
from ddpg.run.provenance import provenance
from ddpg.run.threads import resolve_threads
from ddpg.strategies.make_buffer import make_buffer

# Offsets keep the env, the evaluation env and the buffer on independent random streams.
_EVAL_SEED_OFFSET = 1_000_003
_BUFFER_SEED_OFFSET = 7_919
VALUE_TAIL_WEIGHT = 0.01  # the most the unobserved tail may weigh in an evaluation state's value
MAX_TAIL_STEPS = 1_000  # the most an evaluation steps past a time limit to observe that tail


def _tail_steps(gamma: float) -> int:
    """Steps past a time limit after which what is left of the return weighs at most
    VALUE_TAIL_WEIGHT, from every state of the episode (at most MAX_TAIL_STEPS)."""
    if gamma <= 0.0:
        return 0
    if gamma >= 1.0:
        return MAX_TAIL_STEPS
    return min(math.ceil(math.log(VALUE_TAIL_WEIGHT) / math.log(gamma)), MAX_TAIL_STEPS)


def _value_states(length: int, observed: int, gamma: float, ended: bool) -> np.ndarray:
    """Which of an evaluation episode's ``length`` states the value check uses, when
    ``observed`` rewards were seen from its first state on (the episode's own, then those
    past its time limit). Q bootstraps through a time limit, so a state counts only where
    the return it misses from step ``observed`` on weighs at most VALUE_TAIL_WEIGHT; after a
    termination (``ended``) nothing is missing and every state counts."""
    if ended:
        return np.ones(length, dtype=bool)
    return gamma ** (observed - np.arange(length)) <= VALUE_TAIL_WEIGHT


def _under_time_limit(env: gym.Env) -> gym.Env | None:
    """The env below its TimeLimit wrapper, which steps on past the limit; None without one."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return env.env
        env = env.env
    return None


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite."""


class Learner(Protocol):
    """What updates the networks of the trainers that step together: a single run's own
    agent (``Trainer``) or a population's batched update (``ddpg.run.population``)."""

    def policy(self) -> Sequence[np.ndarray]:
        """mu(s) of each member's current state, in [-1, 1]."""

    def learn(self) -> None:
        """One update of every member, each from a batch of its own buffer."""


def run_loop(members: list["Trainer"], learner: Learner,
             should_stop: Callable[[], bool] | None = None) -> Iterator[tuple[int, Event]]:
    """The training loop of Algorithm 1 for K trainers stepping together, as (member index,
    event) pairs; a single run is K = 1. Members share the schedule (steps budget, warm-up)
    whenever K > 1, and every member ends with its own Finished."""
    for k, member in enumerate(members):
        yield k, member.run_started()
    try:
        yield from _steps(members, learner, should_stop or (lambda: False))
    except Exception as exc:  # reported as events so every consumer marks the run failed
        # Members share their updates: one broken member fails them all.
        message = str(exc) if isinstance(exc, TrainingDiverged) else f"{type(exc).__name__}: {exc}"
        for k, member in enumerate(members):
            yield k, Finished("failed", member.step, member.episode, message)


def _steps(members: list["Trainer"], learner: Learner,
           should_stop: Callable[[], bool]) -> Iterator[tuple[int, Event]]:
    first = members[0]
    for member in members:
        member.begin_episode()
    while not first.done:
        policy = None if first.warming_up else learner.policy()
        for k, member in enumerate(members):
            member.collect(member.explore_from(None if policy is None else policy[k]))
        if all(map(Trainer.wants_update, members)):
            learner.learn()
        stop = None
        for k, member in enumerate(members):
            for event in member.after_step():
                yield k, event
            if member.episode_over:
                if stop is None:
                    # Stop only where every member is between episodes (always so for
                    # fixed-length episodes such as Pendulum's), so each member's
                    # checkpoint is a clean boundary. Asked once, after the first member's
                    # Episode event: a consumer that decides on it has seen that episode.
                    stop = all(m.episode_over for m in members) and should_stop()
                for event in member.episode_boundary(stop):
                    yield k, event
        if stop:
            return
    for k, member in enumerate(members):
        for event in member.finish():
            yield k, event


class Trainer:
    """One run's env, buffer, noise and agent, stepped from outside by ``run_loop``; its own
    ``Learner`` when it trains alone."""

    def __init__(self, config: RunConfig, checkpoint_dir: Path | None = None, threads: int | None = None):
        """``threads``: the count to train with, a checkpoint's (else ``train.threads``, resolved)."""
        self.config = config
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        self._chunks = ChunkWriter(self.checkpoint_dir / FOLDER) if self.checkpoint_dir is not None else None
        seed = config.train.seed
        self.threads = threads or resolve_threads(config.train.threads, config.agent.hidden)
        torch.set_num_threads(self.threads)
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.env = make_env(config.env.id, seed)
        self.eval_env = make_env(config.env.id, seed + _EVAL_SEED_OFFSET)
        space = self.env.action_space
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        obs_dim = int(np.prod(self.env.observation_space.shape))
        self.act_dim = int(np.prod(space.shape))
        self.obs_dim = obs_dim
        self.agent = make_agent(obs_dim, self.act_dim, config.agent, config.buffer.strategy.critic_loss)
        spec = self.env.spec
        self.buffer = make_buffer(
            config.buffer.strategy, config.buffer.size, obs_dim, self.act_dim, seed + _BUFFER_SEED_OFFSET,
            run_steps=config.step_budget(spec.max_episode_steps if spec else None),
        )
        self.noise = make_noise(config.agent.noise, self.act_dim, self.rng)
        self.batch_size = config.agent.batch_size
        self.step = 0
        self.episode = 0
        self.last_eval_step = -1
        self.episode_over = False
        self._progress = EpisodeProgress()
        self._stats: list[UpdateStats] = []
        self.policies = PolicyKeeper(self.checkpoint_dir, self._policy_info)
        self.stopped_early: str | None = None  # why the run ends before its budget (train.stop_at_return)

    def run(self, should_stop: Callable[[], bool] | None = None) -> Iterator[Event]:
        """This run alone: ``run_loop`` with K = 1, the trainer its own ``Learner``."""
        for _, event in run_loop([self], self, should_stop):
            yield event

    # -- action scaling: the actor and the buffer work in [-1, 1] -------------------------
    def _to_env(self, action: np.ndarray) -> np.ndarray:
        return self.low + (action + 1.0) * 0.5 * (self.high - self.low)

    def _from_env(self, action: np.ndarray) -> np.ndarray:
        return 2.0 * (action - self.low) / (self.high - self.low) - 1.0

    # -- the steps run_loop takes, in its order -------------------------------------------
    def run_started(self) -> RunStarted:
        c, t = self.config, self.config.train
        runs_dir = self.checkpoint_dir.parent if self.checkpoint_dir is not None else None  # RUNS_DIR/RUN_ID
        if self.step == 0:
            self.policies.start_fresh()
        return RunStarted(c.env.id, c.strategy_summary(), self.obs_dim, self.act_dim, t.steps,
                          t.episodes, t.seed, self.step, self.episode,
                          provenance(c, runs_dir=runs_dir, threads=self.threads))

    def begin_episode(self) -> None:
        self.obs, info = self.env.reset()
        self._ep_return, self._ep_length, self._ep_started = 0.0, 0, time.perf_counter()
        self._progress.begin(info)

    @property
    def done(self) -> bool:
        t = self.config.train
        if self.stopped_early is not None:
            return True
        return self.step >= t.steps if t.steps is not None else self.episode >= t.episodes

    @property
    def warming_up(self) -> bool:
        return self.step < self.config.train.warmup_steps

    def explore_from(self, policy_action: np.ndarray | None) -> np.ndarray:
        """A uniform random action during warm-up (``policy_action`` None), else mu(s) plus
        exploration noise."""
        if policy_action is None:
            return self._from_env(self.env.action_space.sample())
        return np.clip(policy_action + self.noise(), -1.0, 1.0)

    def collect(self, action: np.ndarray) -> None:
        """One env step with ``action`` (in [-1, 1]), stored in the buffer."""
        next_obs, reward, terminated, truncated, info = self.env.step(self._to_env(action))
        self.buffer.add(self.obs, action, float(reward), next_obs, bool(terminated))
        self._progress.step(info)
        self.step += 1
        self._ep_return += float(reward)
        self._ep_length += 1
        self.obs = next_obs
        self.episode_over = bool(terminated or truncated)

    def wants_update(self) -> bool:
        return self.step > self.config.train.warmup_steps and len(self.buffer) >= self.batch_size

    def record_update(self, batch, stats: UpdateStats) -> None:
        self._stats.append(stats)
        if self.buffer.prioritized:
            self.buffer.update_priorities(batch.indices, stats.td_errors)

    def after_step(self) -> Iterator[Event]:
        """The step's loss report, the episode that ends at it, then the evaluation taken at
        it, in that order (docs/cli.md, "Headless output"): an evaluation counts the episodes
        emitted before it, and every episode after it ends at a later step. A generator, so
        each event reaches the consumers before a later step (a checkpoint) can fail."""
        t = self.config.train
        if len(self._stats) >= t.log_every:
            yield self._update_event()
        due = self.step % t.eval_every == 0
        if not self.episode_over:
            if due:
                yield from self._evaluate_and_keep()
            return
        episode = self._end_episode()
        # The evaluation is taken before the Episode event goes out, so a consumer that sees
        # the episode (and asks for a stop on it) sees the state its checkpoint holds. It
        # touches neither the buffer nor the noise: the numbers are those of either order.
        evaluated = list(self._evaluate_and_keep()) if due else []
        yield episode
        yield from evaluated

    def _end_episode(self) -> Episode:
        self.buffer.end_episode()
        self.episode += 1
        elapsed = max(time.perf_counter() - self._ep_started, 1e-9)
        self.noise.reset()
        return Episode(
            self.episode, self.step, self._ep_return, self._ep_length, self.buffer.fill(),
            self.buffer.threshold, self._ep_length / elapsed, self._progress.distance,
        )

    def episode_boundary(self, stop: bool) -> Iterator[Event]:
        """After an episode's end: checkpoint and stop, or checkpoint when due and go on.
        Checkpoints are taken here, between episodes and before the env's reset: a resumed
        run restores the env's random stream and resets to the same state. The episode that
        ends the run gets its checkpoint from ``finish`` alone, once."""
        if stop:
            yield from self._checkpoint()
            yield Finished("interrupted", self.step, self.episode)
            return
        if self.episode % self.config.train.checkpoint_every == 0 and not self.done:
            yield from self._checkpoint()
        self.begin_episode()

    def finish(self) -> Iterator[Event]:
        if self._stats:
            yield self._update_event()
        if self.last_eval_step != self.step:
            yield from self._evaluate_and_keep()
        final_actor = self.agent.actor_state_dict()
        final = self.policies.save_final(final_actor, self.step, self.episode)
        if final is not None:
            yield final
        yield from self._final_evaluations(final_actor)
        yield from self._checkpoint()
        yield Finished("finished", self.step, self.episode, self.stopped_early)

    # -- Learner, for a run that trains alone ------------------------------------------
    def policy(self) -> tuple[np.ndarray]:
        return (self.agent.act(self.obs),)

    def learn(self) -> None:
        batch = self.buffer.sample(self.batch_size)
        self.record_update(batch, self.agent.update(batch))

    # -- checkpoints -----------------------------------------------------------------------
    @classmethod
    def restored(
        cls, config: RunConfig, meta: dict[str, Any], tensors: dict[str, Any], checkpoint_dir: Path | None
    ) -> "Trainer":
        """A trainer in the state a checkpoint recorded (see ``load_checkpoint``)."""
        trainer = cls(config, checkpoint_dir, meta.get("threads"))  # the count it trained with, on any machine
        try:
            trainer.load_state(meta, tensors)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"checkpoint state does not fit the run: {exc}".splitlines()[0]) from None
        return trainer

    def _streams(self) -> dict[str, np.random.Generator]:
        streams = {"trainer": self.rng}
        for prefix, env in (("", self.env), ("eval_", self.eval_env)):
            streams.update({prefix + k: v for k, v in rng.env_streams(env).items()})
        return streams

    def state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """(JSON-able meta, tensors) describing everything needed to continue exactly."""
        meta = {
            "step": self.step, "episode": self.episode, "last_eval_step": self.last_eval_step,
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "threads": self.threads,
            "random": rng.capture(self._streams()), "noise": self.noise.state(),
        }
        meta["policies"], kept = self.policies.state()
        tensors = {**self.agent.state_dict(), **kept, "buffer": self.buffer.state_dict(),
                   "torch_rng": rng.torch_state()}
        return meta, tensors

    def load_state(self, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
        if (meta["obs_dim"], meta["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError("checkpoint was made for other observation or action sizes")
        self.agent.load_state_dict(tensors)
        self.buffer.load_state_dict(tensors["buffer"])
        files = tensors.get(BUFFER_FILES)  # read from chunk files: in this trainer's folder?
        if files and self._chunks and Path(files["folder"]).resolve() == self._chunks.folder.resolve():
            self._chunks.adopt(files["manifest"], self.buffer.storage)  # the next checkpoint writes what changed
        rng.set_torch_state(tensors["torch_rng"])
        rng.restore(self._streams(), meta["random"])
        self.noise.load_state(meta["noise"])
        self.step, self.episode = int(meta["step"]), int(meta["episode"])
        self.last_eval_step = int(meta["last_eval_step"])
        self.policies.load_state(meta.get("policies"), tensors)

    def _checkpoint(self) -> Iterator[Checkpoint]:
        if self.checkpoint_dir is None:
            return
        if not self.agent.is_finite():
            raise TrainingDiverged(
                f"non-finite network weights at step {self.step}; the last good checkpoint is kept"
            )
        path = self.checkpoint_dir / LATEST
        meta, tensors = self.state()
        save_checkpoint(path, self.config, meta, tensors, self._chunks, self.buffer.storage)
        yield Checkpoint(self.step, self.episode, str(path))

    def _update_event(self) -> Update:
        stats, self._stats = self._stats, []
        means = torch.stack(
            [torch.stack([s.critic_loss, s.actor_loss, s.mean_q]) for s in stats]
        ).mean(dim=0).tolist()
        if not all(math.isfinite(v) for v in means):
            raise TrainingDiverged(f"non-finite loss at step {self.step}: critic/actor/Q = {means}")
        return Update(self.step, len(stats), *means)

    def _evaluate(self) -> Eval:
        """Run the policy without noise; compare Q(s, mu(s)) with the discounted return seen.

        The return seen from a state near a time limit is cut short while Q bootstraps through
        it, so after a truncated episode the policy steps on past the limit (those rewards
        count only towards the value check, not the evaluation return) until what is left
        weighs at most VALUE_TAIL_WEIGHT from every state (``_value_states``)."""
        gamma = self.config.agent.gamma
        returns, states, discounted, counted = [], [], [], []
        for _ in range(self.config.train.eval_episodes):
            obs, _ = self.eval_env.reset()
            rewards, terminated, truncated = [], False, False
            while not (terminated or truncated):
                states.append(obs)
                obs, reward, terminated, truncated, _ = self.eval_env.step(
                    self._to_env(self.agent.act(obs))
                )
                rewards.append(float(reward))
            returns.append(sum(rewards))
            tail, ended = ([], True) if terminated else self._rewards_past_the_limit(obs, gamma)
            seen = rewards + tail
            to_go, running = np.empty(len(seen)), 0.0
            for i in range(len(seen) - 1, -1, -1):
                running = seen[i] + gamma * running
                to_go[i] = running
            discounted.append(to_go[:len(rewards)])
            counted.append(_value_states(len(rewards), len(seen), gamma, ended))
        q = self.agent.q_values(np.asarray(states, dtype=np.float32)).reshape(-1)
        counted, to_go = np.concatenate(counted), np.concatenate(discounted)
        if counted.any():
            q_estimate, observed = float(q[counted].mean()), float(to_go[counted].mean())
        else:  # no unbiased observation: the critic's value alone, over every state
            q_estimate, observed = float(q.mean()), math.nan
        return Eval(
            self.step, self.episode, float(np.mean(returns)), float(np.std(returns)),
            q_estimate, observed, tuple(returns), int(counted.sum()),
        )

    def _rewards_past_the_limit(self, obs: np.ndarray, gamma: float) -> tuple[list[float], bool]:
        """The policy's rewards after a time limit cut an evaluation episode at ``obs``, and
        whether the env terminated on the way."""
        env, rewards, terminated = _under_time_limit(self.eval_env), [], False
        if env is None:
            return rewards, False
        for _ in range(_tail_steps(gamma)):
            obs, reward, terminated, _, _ = env.step(self._to_env(self.agent.act(obs)))
            rewards.append(float(reward))
            if terminated:
                break
        return rewards, terminated

    def evaluate(self) -> Eval:
        event = self._evaluate()
        self.last_eval_step = self.step
        return event

    def _evaluate_and_keep(self) -> Iterator[Event]:
        """A periodic evaluation, and the best policy file when it beats every earlier one."""
        evaluation = self.evaluate()
        yield evaluation
        saved = self.policies.offer(evaluation, self.agent.actor_state_dict)
        if saved is not None:
            yield saved
        target = self.config.train.stop_at_return
        if target is not None and evaluation.mean_return >= target and self.stopped_early is None:
            self.stopped_early = (f"{STOPPED_EARLY}: the evaluation at step {evaluation.step:,} reached "
                                  f"{evaluation.mean_return:,.1f}, train.stop_at_return {target:g}")

    def _final_evaluations(self, final_actor) -> Iterator[FinalEval]:
        """The final and the best policy, scored as ``ddpg-tui eval`` scores their files."""
        episodes = self.config.train.final_eval_episodes
        if episodes == 0:
            return
        kept = [("final", final_actor, self.step, self.episode)]
        if self.policies.best_actor is not None:
            kept.append(("best", self.policies.best_actor, self.policies.best_step, self.policies.best_episode))
        first_seed = final_eval_seed(self.config.train.seed)
        for policy, state, step, episode in kept:
            info = self._policy_info(step, episode, None)
            s = evaluate_policy(actor_from(state, info), info, episodes, first_seed)
            yield FinalEval(policy, step, episodes, s.mean, s.sd, s.low, s.high, s.returns, s.first_seed)

    def _policy_info(self, step: int, episode: int, score: float | None) -> PolicyInfo:
        agent = self.config.agent
        return PolicyInfo(self.config.env.id, self.obs_dim, self.act_dim, list(agent.hidden), agent.batch_norm,
                          self.low.tolist(), self.high.tolist(), step, episode, score,
                          self.checkpoint_dir.name if self.checkpoint_dir is not None else None)


def train(
    config: RunConfig,
    *,
    should_stop: Callable[[], bool] | None = None,
    checkpoint_dir: Path | None = None,
) -> Iterator[Event]:
    """Train DDPG as configured, yielding RunStarted, Episode, Update, Eval, Checkpoint
    (only with a ``checkpoint_dir``) and, last, Finished."""
    return Trainer(config, checkpoint_dir).run(should_stop)


def resume_or_train(
    config: RunConfig, checkpoint_dir: Path, *, should_stop: Callable[[], bool] | None = None
) -> Iterator[Event]:
    """The run's events: continued from the checkpoint in ``checkpoint_dir`` where there is one
    (a retry, or a resumed sweep or study: RunStarted says where it restarts), else fresh."""
    if has_checkpoint(checkpoint_dir):
        return resume(checkpoint_dir / LATEST, should_stop=should_stop, checkpoint_dir=checkpoint_dir)
    return train(config, should_stop=should_stop, checkpoint_dir=checkpoint_dir)


def resume(
    checkpoint: Path,
    *,
    should_stop: Callable[[], bool] | None = None,
    checkpoint_dir: Path | None = None,
) -> Iterator[Event]:
    """Continue a run from its checkpoint to the run's planned end, exactly as if it had
    never stopped. Raises CheckpointError for a file that is damaged or does not fit."""
    return Trainer.restored(*load_checkpoint(checkpoint), checkpoint_dir).run(should_stop)

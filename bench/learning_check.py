"""Does ddpg-tui learn HalfCheetah as a reference DDPG does? Seeds of ddpg-tui's
``halfcheetah-uniform`` preset and of Stable-Baselines3's DDPG on the same settings, trained
one after another on this machine, each evaluated every 5,000 steps over 10 noise-free
episodes. Prints and writes the final evaluations and steps/s side by side, the curves as CSV
and PNG, and a JSON line per run.

    python -m bench.learning_check                 # 100,000 steps, 3 ddpg-tui seeds, 1 SB3 seed
    python -m bench.learning_check --steps 20000 --seeds 1 --sb3-seeds 0   # a quick look

Steps/s is each run's steps over its wall time, evaluations included (the same protocol on
both sides), with one torch thread each. Needs the [mujoco] and [bench] extras.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

PRESET = "halfcheetah-uniform"
CLI = shutil.which("ddpg-tui", path=str(Path(sys.executable).parent)) or "ddpg-tui"


@dataclass
class Result:
    impl: str
    seed: int
    steps: int
    wall_s: float
    curve: list[tuple[int, float]]  # (step, mean evaluation return)

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_s

    @property
    def final(self) -> float:
        return self.curve[-1][1]

    def to_dict(self) -> dict:
        return {**asdict(self), "steps_per_second": self.steps_per_second, "final_eval": self.final}


def ddpg_tui_run(seed: int, steps: int, runs_dir: Path) -> Result:
    from app.store import RunStore

    started = time.perf_counter()
    done = subprocess.run([CLI, "run", "--preset", PRESET, "--steps", str(steps), "--set", f"train.seed={seed}",
                           "--runs-dir", str(runs_dir), "--no-ui", "--no-tensorboard", "--json"],
                          capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"ddpg-tui seed {seed} failed ({done.returncode}): {done.stderr[-2000:]}")
    run_id = next(json.loads(line)["run_id"] for line in done.stdout.splitlines() if '"run_id"' in line)
    with RunStore(runs_dir) as store:
        curve = [(r["step"], r["mean_return"]) for r in store.evals(run_id)]
    return Result("ddpg-tui", seed, steps, wall, curve)


def sb3_run(seed: int, steps: int) -> Result:
    """SB3's DDPG with the preset's settings: 256-256, lr 3e-4 for both networks, batch 256,
    tau 0.005, gamma 0.99, Gaussian noise 0.1, 25,000 random steps, one update per step."""
    import numpy as np
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.noise import NormalActionNoise

    from ddpg.configuration.builder import build_config
    from ddpg.envs.make import create_env
    from ddpg.run.process import prepare_training_process

    config = build_config(PRESET)
    a, t = config.agent, config.train
    assert a.actor_lr == a.critic_lr, "SB3's DDPG takes one learning rate"
    torch.set_num_threads(t.threads)
    prepare_training_process()
    env, eval_env = create_env(config.env.id), create_env(config.env.id)
    eval_env.reset(seed=seed + 1_000_000)
    curve: list[tuple[int, float]] = []

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % t.eval_every == 0:
                mean, _ = evaluate_policy(self.model, eval_env, n_eval_episodes=t.eval_episodes, deterministic=True)
                curve.append((self.num_timesteps, float(mean)))
            return True

    act_dim = env.action_space.shape[0]
    model = DDPG("MlpPolicy", env, learning_rate=a.actor_lr, buffer_size=config.buffer.size,
                 learning_starts=t.warmup_steps, batch_size=a.batch_size, tau=a.tau, gamma=a.gamma,
                 train_freq=1, gradient_steps=1,
                 action_noise=NormalActionNoise(np.zeros(act_dim), a.noise.sigma * np.ones(act_dim)),
                 policy_kwargs={"net_arch": list(a.hidden)}, device="cpu", seed=seed)
    started = time.perf_counter()
    model.learn(total_timesteps=steps, callback=Evaluate())
    return Result("sb3", seed, steps, time.perf_counter() - started, curve)


def _sb3_in_child(seed: int, steps: int) -> Result:
    """SB3 in a process of its own, timed from outside as each ddpg-tui run is (start-up included)."""
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "bench.learning_check", "--sb3-child", str(seed), "--steps", str(steps)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"SB3 seed {seed} failed ({done.returncode}): {done.stderr[-2000:]}")
    return Result(**{**json.loads(done.stdout.splitlines()[-1]), "wall_s": time.perf_counter() - started})


def table(results: list[Result]) -> str:
    lines = ["| impl | seed | final eval (10 episodes) | best eval | steps/s |", "| --- | ---: | ---: | ---: | ---: |"]
    for r in results:
        best = max(v for _, v in r.curve)
        lines.append(f"| {r.impl} | {r.seed} | {r.final:,.1f} | {best:,.1f} | {r.steps_per_second:,.1f} |")
    return "\n".join(lines)


def write_outputs(results: list[Result], out: Path, header: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".jsonl"), "w") as f:
        f.write(json.dumps(header) + "\n")
        for r in results:
            f.write(json.dumps(r.to_dict()) + "\n")
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["impl", "seed", "step", "mean_eval_return"])
        for r in results:
            writer.writerows([r.impl, r.seed, step, value] for step, value in r.curve)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(7, 4))
    for r in results:
        ax.plot(*zip(*r.curve), label=f"{r.impl} seed {r.seed}",
                color="tab:blue" if r.impl == "ddpg-tui" else "tab:orange", alpha=0.8)
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return (10 episodes, no noise)")
    ax.set_title(f"HalfCheetah-v5, {PRESET} settings")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, default=3, help="ddpg-tui seeds 0..N-1")
    parser.add_argument("--sb3-seeds", type=int, default=1, help="SB3 seeds 0..N-1 (skipped without SB3)")
    parser.add_argument("--runs-dir", type=Path, default=Path("bench/results/learning-check-runs"))
    parser.add_argument("--out", type=Path, default=Path("bench/results/learning-check"))
    parser.add_argument("--sb3-child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.sb3_child is not None:
        print(json.dumps(asdict(sb3_run(args.sb3_child, args.steps))))
        return 0
    header = {"preset": PRESET, "steps": args.steps, "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "load_average_at_start": os.getloadavg()}
    results = []
    for seed in range(args.seeds):
        results.append(ddpg_tui_run(seed, args.steps, args.runs_dir))
        print(json.dumps(results[-1].to_dict()), flush=True)
    for seed in range(args.sb3_seeds):
        results.append(_sb3_in_child(seed, args.steps))
        print(json.dumps(results[-1].to_dict()), flush=True)
    header["load_average_at_end"] = os.getloadavg()
    write_outputs(results, args.out, header)
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

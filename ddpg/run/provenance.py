"""What a run resolved to on the machine that trained it, beyond its config.

``agent.matmul = "auto"`` means bfloat16 products on some CPUs and float32 on others, so one
config and seed give different runs on different machines. Each run records the precision
it actually used, whether the CPU multiplies bfloat16 natively, the project's commit
(``ddpg.run.checkout``), the versions of the libraries that shape its numbers, and the OS, CPU
and instruction sets of the machine (``ddpg.run.machine``): ``provenance``, sent with RunStarted.
It also gets a config with every machine-dependent choice written out (``reproducing_config``).
"""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from ddpg.algorithm.device import bf16_products_available, resolve_bf16
from ddpg.configuration.models import AgentConfig, RunConfig
from ddpg.run.checkout import checkout_state
from ddpg.run.machine import machine
from ddpg.run.threads import resolve_threads

PRECISIONS = ("float32", "bfloat16")
# The libraries recorded beside torch, gymnasium and numpy, by key: their distribution names
# (the first installed counts), "not installed" where none is.
LIBRARIES = {
    "box2d": ("box2d", "box2d-py"),
    "mujoco": ("mujoco",),
    "scipy": ("scipy",),
    "stable-baselines3": ("stable-baselines3",),
    "ray": ("ray",),
    "optuna": ("optuna",),
}


def resolved_precision(agent: AgentConfig) -> str:
    """The hidden layers' product precision this machine trains ``agent`` with: only the
    fused path on a CPU has a choice (``ddpg.algorithm.device.resolve_bf16``)."""
    if agent.resolved_implementation != "fused":
        return "float32"
    return "bfloat16" if resolve_bf16([agent]) else "float32"


def provenance(config: RunConfig, runs_dir: Path | None = None, threads: int | None = None) -> dict[str, Any]:
    """What this run resolved to here; ``runs_dir``, the run store's folder, is not counted
    as a change to the checkout where it lies inside it. ``threads``: the torch threads it
    trains with (``ddpg.run.threads``; a checkpoint's count on a resume)."""
    return {
        "precision": resolved_precision(config.agent),
        "cpu_bf16": bf16_products_available(),
        "device": config.agent.device,
        "threads": threads if threads is not None else resolve_threads(config.train.threads, config.agent.hidden),
        # The critic's loss follows from the strategy (StrategyModel.critic_loss), not a field.
        "critic_loss": config.buffer.strategy.critic_loss,
        "value_critic": "first of two" if config.agent.algorithm == "td3" else "the only one",
        "torch": _version("torch"),
        "gymnasium": _version("gymnasium"),
        "numpy": _version("numpy"),
        "python": platform.python_version(),
        **{key: _version(*names) for key, names in LIBRARIES.items()},
        **checkout_state(exclude=runs_dir),  # commit, dirty
        **machine(),  # os, cpu, cpu_flags
    }


def _version(*names: str) -> str:
    for name in names:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return "not installed"


def reproducing_config(config: RunConfig, recorded: dict[str, Any]) -> RunConfig:
    """``config`` with the choices this machine made written out: the update path, the
    product precision it resolved ``agent.matmul`` to, and the threads ``train.threads`` gave."""
    out = config.model_copy(deep=True)
    out.agent.implementation = config.agent.resolved_implementation
    if isinstance(recorded.get("threads"), int) and recorded["threads"] >= 1:
        out.train.threads = recorded["threads"]
    if out.agent.implementation == "fused" and recorded.get("precision") in PRECISIONS:
        out.agent.matmul = recorded["precision"]
    return out


def config_file_text(run_id: str, config: RunConfig, recorded: dict[str, Any]) -> str:
    """``runs/RUN_ID/config.toml``: what the run resolved to, as comments, above the config
    that trains it again (``ddpg-tui run --preset runs/RUN_ID/config.toml``)."""
    import tomli_w

    cpu = "has" if recorded.get("cpu_bf16") else "has no"
    head = [
        f"# Run {run_id}, as it trained. `ddpg-tui run --preset THIS_FILE` trains it again:",
        "# the same seed, and the same numbers on a machine like this one.",
        f"# precision: {recorded.get('precision')} hidden-layer products (agent.matmul was "
        f"{config.agent.matmul!r}; this CPU {cpu} native bfloat16 products); device {recorded.get('device')}",
        f"# torch {recorded.get('torch')}, gymnasium {recorded.get('gymnasium')}, "
        f"numpy {recorded.get('numpy')}, python {recorded.get('python')}",
        *_recorded_since(recorded),
    ]
    body = tomli_w.dumps(reproducing_config(config, recorded).model_dump(mode="json", exclude_none=True))
    return "\n".join(head) + "\n\n" + body


def _recorded_since(recorded: dict[str, Any]) -> list[str]:
    """The header's lines for what runs record beyond precision and the first versions: each
    only where the run recorded it (a run from before has none of them)."""
    lines = []
    if "commit" in recorded:
        dirty = recorded.get("dirty")
        tree = "unknown" if dirty is None else "dirty" if dirty else "clean"
        lines.append(f"# commit {recorded['commit']} (working tree {tree})")
    versions = [f"{key} {recorded[key]}" for key in LIBRARIES if key in recorded]
    if versions:
        lines.append(f"# {', '.join(versions)}")
    if "os" in recorded:
        flags = " ".join(recorded.get("cpu_flags") or []) or "none"
        lines.append(f"# os {recorded['os']}; cpu {recorded.get('cpu')} (precision flags: {flags})")
    return lines

"""What a run resolved to on the machine that trained it, beyond its config.

``agent.matmul = "auto"`` means bfloat16 products on some CPUs and float32 on others, so one
config and seed give different runs on different machines. Each run records the precision
it actually used, whether the CPU multiplies bfloat16 natively, and the versions of the
libraries that shape its numbers (``provenance``, sent with RunStarted), and gets a config
with every machine-dependent choice written out (``reproducing_config``).
"""

from __future__ import annotations

import platform
from importlib import metadata
from typing import Any

from ddpg.config import AgentConfig, RunConfig
from ddpg.device import bf16_products_available, resolve_bf16

PRECISIONS = ("float32", "bfloat16")


def resolved_precision(agent: AgentConfig) -> str:
    """The hidden layers' product precision this machine trains ``agent`` with: only the
    fused path on a CPU has a choice (``ddpg.device.resolve_bf16``)."""
    if agent.resolved_implementation != "fused":
        return "float32"
    return "bfloat16" if resolve_bf16([agent]) else "float32"


def provenance(config: RunConfig) -> dict[str, Any]:
    return {
        "precision": resolved_precision(config.agent),
        "cpu_bf16": bf16_products_available(),
        "device": config.agent.device,
        "torch": _version("torch"),
        "gymnasium": _version("gymnasium"),
        "numpy": _version("numpy"),
        "python": platform.python_version(),
    }


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def reproducing_config(config: RunConfig, recorded: dict[str, Any]) -> RunConfig:
    """``config`` with the choices this machine made written out: the update path, and the
    product precision it resolved ``agent.matmul`` to."""
    out = config.model_copy(deep=True)
    out.agent.implementation = config.agent.resolved_implementation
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
    ]
    body = tomli_w.dumps(reproducing_config(config, recorded).model_dump(mode="json", exclude_none=True))
    return "\n".join(head) + "\n\n" + body

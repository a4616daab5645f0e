"""What this machine can train on: the device and matrix-precision rules, written once.

A config's own consistency (cuda only on the fused path) is validated by ``AgentConfig``;
what depends on the machine is here: ``check_machine`` before a run starts, and the fused
networks resolve their device and precision by the same rules. torch is imported only
where an answer needs it, so checking a CPU run's config stays light.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

    from ddpg.configuration.models import AgentConfig


def bf16_products_available() -> bool:
    """True where oneDNN runs float32 matrix products in bfloat16 natively (AMX, AVX512-BF16)."""
    import torch

    matmul = getattr(torch.backends.mkldnn, "matmul", None)
    try:
        return (matmul is not None and hasattr(matmul, "fp32_precision") and torch.backends.mkldnn.is_available()
                and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported()))
    except (AttributeError, RuntimeError):
        return False


def check_machine(config: AgentConfig) -> None:
    """Raises ValueError, naming the field, where this machine cannot train ``config``."""
    _check_device(config.device)
    if config.resolved_implementation == "fused":  # agent.matmul means nothing to autograd
        _check_matmul(config.device, config.matmul)


@dataclass(frozen=True)
class Placement:
    """Where agents' networks live, and whether their hidden layers multiply in bfloat16."""

    device: torch.device
    bf16_hidden: bool


def placement(configs: list[AgentConfig]) -> Placement:
    """The one device and product precision of all ``configs``' networks."""
    return Placement(resolve_device(configs), resolve_bf16(configs))


def resolve_device(configs: list[AgentConfig]) -> torch.device:
    """The one device of all ``configs``' networks."""
    import torch

    device = _shared(configs, "device")
    _check_device(device)
    return torch.device(device)


def resolve_bf16(configs: list[AgentConfig]) -> bool:
    """Whether the hidden layers multiply in bfloat16 (``agent.matmul``, one value for all):
    a CPU-only setting, so on a GPU the products stay float32."""
    setting, device = _shared(configs, "matmul"), _shared(configs, "device")
    _check_matmul(device, setting)
    return device == "cpu" and (setting == "bfloat16" or (setting == "auto" and bf16_products_available()))


def _shared(configs: list[AgentConfig], field: str):
    values = {getattr(c, field) for c in configs}
    if len(values) > 1:
        raise ValueError(f"fused agents need one agent.{field} for all members")
    return values.pop()


def _check_device(device: str) -> None:
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise ValueError("agent.device 'cuda': torch sees no CUDA GPU on this machine")


def _check_matmul(device: str, setting: str) -> None:
    if setting != "bfloat16":
        return
    if device != "cpu":
        raise ValueError("agent.matmul 'bfloat16' is for CPUs; use 'auto' or 'float32' with agent.device 'cuda'")
    if not bf16_products_available():
        raise ValueError("agent.matmul 'bfloat16' needs a CPU with native bfloat16 products "
                         "(AMX or AVX512-BF16); use 'auto' or 'float32'")

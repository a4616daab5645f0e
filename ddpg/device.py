"""What this machine can train on: the device and matrix-precision rules, written once.

A config's own consistency (cuda only on the fused path) is validated by ``AgentConfig``;
what depends on the machine is here: ``check_machine`` before a run starts, and the
fused networks resolve their device and precision with the same rules.
"""

from __future__ import annotations

import torch

from ddpg.config import AgentConfig

_MKLDNN_MATMUL = getattr(torch.backends.mkldnn, "matmul", None)


def bf16_products_available() -> bool:
    """True where oneDNN runs float32 matrix products in bfloat16 natively (AMX, AVX512-BF16)."""
    try:
        return (_MKLDNN_MATMUL is not None and hasattr(_MKLDNN_MATMUL, "fp32_precision")
                and torch.backends.mkldnn.is_available() and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported()))
    except (AttributeError, RuntimeError):
        return False


def check_machine(config: AgentConfig) -> None:
    """Raises ValueError, naming the field, where this machine cannot train ``config``."""
    resolve_device([config])
    if config.resolved_implementation == "fused":  # agent.matmul means nothing to autograd
        resolve_bf16([config])


def _shared(configs: list[AgentConfig], field: str):
    values = {getattr(c, field) for c in configs}
    if len(values) > 1:
        raise ValueError(f"fused agents need one agent.{field} for all members")
    return values.pop()


def resolve_device(configs: list[AgentConfig]) -> torch.device:
    """The one device of all ``configs``' networks; cuda only where torch sees a GPU."""
    device = _shared(configs, "device")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("agent.device 'cuda': torch sees no CUDA GPU on this machine")
    return torch.device(device)


def resolve_bf16(configs: list[AgentConfig]) -> bool:
    """Whether the hidden layers multiply in bfloat16 (``agent.matmul``; one value for all);
    a CPU-only setting: on a GPU the products stay float32."""
    setting = _shared(configs, "matmul")
    if _shared(configs, "device") != "cpu":
        if setting == "bfloat16":
            raise ValueError("agent.matmul 'bfloat16' is for CPUs; use 'auto' or 'float32' with agent.device 'cuda'")
        return False
    if setting == "bfloat16" and not bf16_products_available():
        raise ValueError("agent.matmul 'bfloat16' needs a CPU with native bfloat16 products "
                         "(AMX or AVX512-BF16); use 'auto' or 'float32'")
    return setting == "bfloat16" or (setting == "auto" and bf16_products_available())

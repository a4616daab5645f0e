"""A run's policy exported for use outside the project: its actor with the action scaling
inside, as TorchScript (needs only torch to run) or ONNX (the ``onnx`` extra).

The exported module takes raw observations, one (``obs_dim``,) or a batch (N, ``obs_dim``),
and returns actions within the env's bounds, computed as the project's own evaluation
computes them: the actor in float32, its [-1, 1] output scaled onto the bounds in float64.
What the file is (run, commit, env, spaces, step, score) is JSON in its metadata:
``torch.jit.load(FILE).metadata`` or the ``metadata.json`` extra file for TorchScript, the
model's ``metadata_props["ddpg_tui"]`` for ONNX.
"""

from __future__ import annotations

import json
import logging
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ddpg.checkpoints.atomic import atomic_write
from ddpg.checkpoints.names import EXPORT_FORMATS
from ddpg.checkpoints.policy_files import PolicyInfo, actor_from

EXPORT_FORMAT = "ddpg-tui-exported-policy/1"
METADATA_FILE = "metadata.json"  # the TorchScript archive's extra file
ONNX_METADATA_KEY = "ddpg_tui"


class ScaledActor(nn.Module):
    """An actor and its env's action bounds: raw observations in, actions in the bounds out."""

    def __init__(self, actor: nn.Module, low: list[float], high: list[float], metadata: str = "{}"):
        super().__init__()
        self.actor = actor
        self.register_buffer("low", torch.tensor(low, dtype=torch.float64))
        self.register_buffer("high", torch.tensor(high, dtype=torch.float64))
        self.metadata = metadata

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        single = obs.dim() == 1
        x = obs.to(torch.float32)
        if single:
            x = x.unsqueeze(0)
        unit = self.actor(x).to(torch.float64)
        action = self.low + (unit + 1.0) * 0.5 * (self.high - self.low)
        return action.squeeze(0) if single else action


def scaled_actor(state: dict[str, torch.Tensor], info: PolicyInfo, metadata: dict[str, Any] | None = None) -> ScaledActor:
    """The policy file's actor (eval mode) inside its scaling."""
    module = ScaledActor(actor_from(state, info), info.action_low, info.action_high,
                         json.dumps(metadata or {}, sort_keys=True))
    module.requires_grad_(False)  # a policy to act with: its outputs carry no graph
    return module.eval()


def export_metadata(info: PolicyInfo, policy: str, spaces: dict[str, Any], provenance: dict[str, Any]) -> dict[str, Any]:
    """What an exported file says of itself."""
    return {
        "format": EXPORT_FORMAT, "run_id": info.run_id, "policy": policy, "env_id": info.env_id,
        "commit": provenance.get("commit"), "dirty": provenance.get("dirty"), **spaces,
        "step": info.step, "episode": info.episode, "score": info.score, "hidden": info.hidden,
        "batch_norm": info.batch_norm, "torch": torch.__version__,
    }


def env_spaces(env_id: str) -> dict[str, Any]:
    """The env's observation and action spaces as JSON: shape, dtype, bounds."""
    from ddpg.envs.make import create_env

    env = create_env(env_id)
    try:
        return {name: {"shape": list(space.shape), "dtype": str(space.dtype),
                       "low": space.low.tolist(), "high": space.high.tolist()}
                for name, space in (("observation_space", env.observation_space), ("action_space", env.action_space))}
    finally:
        env.close()


def export_policy(module: ScaledActor, obs_dim: int, out: Path, fmt: str = "torchscript") -> None:
    """Write ``module`` to ``out`` atomically, as TorchScript or ONNX."""
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format {fmt!r}: one of {', '.join(EXPORT_FORMATS)}")
    if fmt == "torchscript":
        with quiet_torch(), atomic_write(Path(out)) as f:
            torch.jit.save(torch.jit.script(module), f, _extra_files={METADATA_FILE: module.metadata})
    else:
        _write_onnx(module, obs_dim, Path(out))


def onnx_available() -> bool:
    try:
        import onnx  # noqa: F401
        import onnxscript  # noqa: F401
    except ImportError:
        return False
    return True


def _write_onnx(module: ScaledActor, obs_dim: int, out: Path) -> None:
    import onnx

    example = torch.zeros(2, obs_dim)
    with tempfile.TemporaryDirectory() as folder, quiet_torch():
        raw = Path(folder) / "policy.onnx"
        torch.onnx.export(module, (example,), str(raw), dynamo=True, verbose=False, input_names=["obs"],
                          output_names=["action"], dynamic_shapes={"obs": {0: torch.export.Dim("batch")}})
        model = onnx.load(str(raw))
    entry = model.metadata_props.add()
    entry.key, entry.value = ONNX_METADATA_KEY, module.metadata
    with atomic_write(out) as f:
        f.write(model.SerializeToString())


@contextmanager
def quiet_torch() -> Iterator[None]:
    """Torch's warnings silenced: TorchScript's deprecation (torch 2.13 still writes and reads
    it, and plain torch users load it with ``torch.jit.load``), and the ONNX exporter's notes
    on an absent torchvision."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)

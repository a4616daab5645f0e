"""``load_policy``: any policy the project writes, as a function of observations.

It reads a run's ``best_policy.pt`` or ``final_policy.pt`` (``torch.load`` with
``weights_only=True``), an exported TorchScript file, or an exported ONNX file (through
onnxruntime, when installed). Each gives the same thing: a :class:`Policy` that maps raw
observations to actions within the env's bounds.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ddpg.checkpoints.export import METADATA_FILE, ONNX_METADATA_KEY, quiet_torch, scaled_actor
from ddpg.checkpoints.names import CheckpointError
from ddpg.checkpoints.policy_files import read_policy


class Policy:
    """A trained policy: ``policy(obs)`` takes one observation or a batch (N, obs_dim) and
    returns the action(s), float64, within the env's bounds. ``metadata`` says what it is."""

    def __init__(self, act: Callable[[np.ndarray], np.ndarray], metadata: dict[str, Any], module=None):
        self._act = act
        self.metadata = metadata
        self.module = module  # the torch module behind it (None for ONNX)

    def __call__(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim == 1:
            return self._act(x[None])[0]
        return self._act(x)

    def __repr__(self) -> str:
        what = ", ".join(f"{k}={self.metadata[k]!r}" for k in ("run_id", "policy", "env_id", "step")
                         if self.metadata.get(k) is not None)
        return f"Policy({what})"


def load_policy(path: str | Path) -> Policy:
    """The policy in ``path``: a run's policy file, an exported TorchScript file or an ONNX
    file. CheckpointError names what is wrong with a file that is none of these."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    if path.suffix == ".onnx":
        return _onnx_policy(path)
    if _is_torchscript(path):
        return _torchscript_policy(path)
    state, info = read_policy(path)
    try:
        module = scaled_actor(state, info)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: the weights do not fit the recorded shape: {exc}".splitlines()[0]) from None
    return Policy(_torch_act(module), asdict(info), module)


def _torch_act(module: torch.nn.Module) -> Callable[[np.ndarray], np.ndarray]:
    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(obs)).numpy()

    return act


def _is_torchscript(path: Path) -> bool:
    """A TorchScript archive has its code beside its data; ``torch.save`` writes data alone."""
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        return any(name.endswith("/constants.pkl") for name in archive.namelist())


def _torchscript_policy(path: Path) -> Policy:
    extra = {METADATA_FILE: ""}
    try:
        with quiet_torch():
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception as exc:  # torch raises a variety of errors for a damaged archive
        raise CheckpointError(f"{path}: cannot read the TorchScript policy: {str(exc).splitlines()[0]}") from None
    return Policy(_torch_act(module.eval()), json.loads(extra[METADATA_FILE] or "{}"), module)


def _onnx_policy(path: Path) -> Policy:
    try:
        import onnxruntime
    except ImportError:
        raise CheckpointError(f"{path}: reading an ONNX policy needs onnxruntime (the onnx extra)") from None
    try:
        session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as exc:
        raise CheckpointError(f"{path}: cannot read the ONNX policy: {str(exc).splitlines()[0]}") from None
    props = session.get_modelmeta().custom_metadata_map
    name = session.get_inputs()[0].name
    return Policy(lambda obs: session.run(None, {name: obs})[0], json.loads(props.get(ONNX_METADATA_KEY, "{}")))

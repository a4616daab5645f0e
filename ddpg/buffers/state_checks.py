"""Reading buffer state dicts back. A checkpoint is untrusted input: every value is checked
for type, dtype, shape and range, and anything unexpected raises ValueError. Nothing in a
state is ever executed (no pickle, no eval): it holds tensors, numbers, strings and dicts.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def _describe(value) -> str:
    if isinstance(value, torch.Tensor):
        return f"a {value.dtype} tensor of shape {tuple(value.shape)}"
    text = repr(value)
    return text if len(text) <= 60 else f"a {type(value).__name__}"


def check_keys(state, keys, where: str) -> None:
    """``state`` is a dict with exactly ``keys``."""
    if not isinstance(state, dict):
        raise ValueError(f"{where}: expected a dict, got {_describe(state)}")
    missing, unexpected = set(keys) - set(state), set(state) - set(keys)
    if missing or unexpected:
        unexpected = sorted(map(repr, unexpected))
        raise ValueError(f"{where}: missing keys {sorted(missing)}, unexpected keys {unexpected}")


def integer(state: dict, key: str, where: str, lo: int, hi: int) -> int:
    value = state[key]
    if type(value) is not int or not lo <= value <= hi:
        raise ValueError(f"{where}: {key} must be an int in [{lo}, {hi}], got {_describe(value)}")
    return value


def number(state: dict, key: str, where: str, finite: bool = True) -> float:
    """A float, never NaN; +-inf only when ``finite`` is False."""
    value = state[key]
    if type(value) is not float or math.isnan(value) or (finite and math.isinf(value)):
        kind = "finite float" if finite else "float (not NaN)"
        raise ValueError(f"{where}: {key} must be a {kind}, got {_describe(value)}")
    return value


def flag(state: dict, key: str, where: str) -> bool:
    value = state[key]
    if type(value) is not bool:
        raise ValueError(f"{where}: {key} must be a bool, got {_describe(value)}")
    return value


def array(state: dict, key: str, where: str, dtype: torch.dtype, shape: tuple) -> np.ndarray:
    """A dense tensor of ``dtype`` and ``shape`` (None: any length) as a numpy array."""
    value = state[key]
    if not (
        isinstance(value, torch.Tensor)
        and value.dtype == dtype
        and value.layout == torch.strided
        and value.dim() == len(shape)
        and all(want is None or want == got for want, got in zip(shape, value.shape))
    ):
        want = tuple("n" if n is None else n for n in shape)
        raise ValueError(f"{where}: {key} must be a {dtype} tensor of shape {want}, "
                         f"got {_describe(value)}")
    return value.numpy(force=True)


def same_params(state: dict, params: dict, where: str) -> None:
    """The hyperparameters a state was saved with are ``params``, this sampler's (the
    checkpoint's config built both): a state from another configuration does not load."""
    for key, mine in params.items():
        saved = number(state, key, where) if isinstance(mine, float) else integer(state, key, where, 0, 2**62)
        check(saved == mine, where, f"saved with {key}={saved!r}, this buffer has {mine!r}")


def check(ok: bool, where: str, message: str) -> None:
    if not ok:
        raise ValueError(f"{where}: {message}")

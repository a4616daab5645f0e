"""DDPG (Lillicrap et al. 2015) with pluggable replay-buffer sampling strategies.

The rooms, from the top (docs/library.md has the map): ``run`` (the training loop and what
surrounds it), ``checkpoints``, ``algorithm`` (the update, networks, noise, device),
``configuration``, ``strategies`` and ``envs``, then ``buffers``. The names most users need
are here, imported on first use so that ``import ddpg`` loads neither torch nor gymnasium.
"""

from __future__ import annotations

from importlib import import_module

__version__ = "0.1.0"

_PUBLIC = {
    "RunConfig": "ddpg.configuration.models",
    "load_preset": "ddpg.configuration.presets",
    "make_buffer": "ddpg.strategies.make_buffer",
    "train": "ddpg.run.trainer",
    "preflight": "ddpg.run.preflight",
    "load_policy": "ddpg.checkpoints.loading",
}
__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'ddpg' has no attribute {name!r}")

"""The replay sampling strategies: one module each, found here by discovery.

Each module names its ``StrategyModel`` subclass ``STRATEGY`` (see ``base``); the config's
strategy union, the kinds the CLI and the form offer, preset error messages, ``make_buffer``,
the memory check, run summaries and the benchmark's strategies all come from this registry,
and so do the parameters' CLI flags and form fields (``parameters_by_name``) and the buffer
parts' chart series and export columns (``part_names``).
A new strategy is a new module of this package and nothing else: every module here but
``base`` and ``make_buffer`` (which imports torch, and configs are read where torch need not
be loaded) is imported, and those that define ``STRATEGY`` are registered, in the order of
their ``listing_order``, then kind. One kept outside this package is named in the
``DDPG_TUI_STRATEGIES`` environment variable instead (comma-separated module names, registered
after the built-in ones, in that order; child processes inherit it), or passed to
``register()``.
"""

from __future__ import annotations

import os
import pkgutil
from collections.abc import Callable
from importlib import import_module
from typing import Annotated, Union

from pydantic import Field

from ddpg.strategies.base import StrategyModel, StrategyParameter

DEFAULT_KIND = "uniform"  # the strategy of a config that names none; the only place it is named
_NOT_STRATEGIES = frozenset({"base", "make_buffer"})  # this package's modules that declare none: not imported
PLUGINS_ENV = "DDPG_TUI_STRATEGIES"

_MODELS: dict[str, type[StrategyModel]] = {}
_LISTENERS: list[Callable[[], None]] = []


def register(model: type[StrategyModel]) -> None:
    """Add a strategy (after the ones already known); models built on the union are rebuilt."""
    kind = model.model_fields["kind"].default if "kind" in model.model_fields else None
    if not (isinstance(model, type) and issubclass(model, StrategyModel) and isinstance(kind, str)):
        raise TypeError(f"{model!r} is not a StrategyModel with a default kind")
    if _MODELS.get(kind, model) is not model:
        raise ValueError(f"a strategy {kind!r} is registered already")
    _MODELS[kind] = model
    _changed()


def unregister(kind: str) -> None:
    del _MODELS[kind]
    _changed()


def on_change(listener: Callable[[], None]) -> None:
    """Call ``listener`` whenever a strategy is registered or removed."""
    _LISTENERS.append(listener)


def _changed() -> None:
    for listener in _LISTENERS:
        listener()


def get(kind: str) -> type[StrategyModel]:
    """The model of ``kind``; KeyError if there is none."""
    return _MODELS[kind]


def kinds() -> tuple[str, ...]:
    return tuple(_MODELS)


def models() -> tuple[type[StrategyModel], ...]:
    return tuple(_MODELS.values())


def parameters_by_name() -> dict[str, list[tuple[str, StrategyParameter]]]:
    """Each parameter name of the registered strategies -> the (kind, parameter) pairs that
    declare it, in registry order (``StrategyModel.parameters``).

    One name is one setting, ``buffer.strategy.NAME``, whichever strategy declares it: the CLI
    gives each name one flag ``--NAME`` (underscores as dashes), which sets that field of the
    run's strategy; a strategy that does not declare it refuses it as an unknown field. The
    pairs give each flag its help (the parameters' help, rule and default, per kind)."""
    out: dict[str, list[tuple[str, StrategyParameter]]] = {}
    for kind, model in _MODELS.items():
        for parameter in model.parameters():
            out.setdefault(parameter.name, []).append((kind, parameter))
    return out


def part_names() -> tuple[str, ...]:
    """Every registered strategy's buffer part names (``StrategyModel.buffer_parts``), each
    once, in registry order: the keys a sampler's ``fill()`` may have."""
    return tuple(dict.fromkeys(part.name for model in _MODELS.values() for part in model.buffer_parts))


def union():
    """The registered models as a pydantic union discriminated by ``kind``."""
    found = models()
    return found[0] if len(found) == 1 else Annotated[Union[found], Field(discriminator="kind")]


def _plugin_modules() -> list[str]:
    return [name.strip() for name in os.environ.get(PLUGINS_ENV, "").split(",") if name.strip()]


def builtin_models() -> tuple[type[StrategyModel], ...]:
    """The ``STRATEGY`` of each module of this package, by ``listing_order``, then kind."""
    modules = (import_module(f"{__name__}.{info.name}") for info in pkgutil.iter_modules(__path__)
               if not info.ispkg and info.name not in _NOT_STRATEGIES)
    found = [module.STRATEGY for module in modules if hasattr(module, "STRATEGY")]
    return tuple(sorted(found, key=lambda model: (model.listing_order, model.model_fields["kind"].default)))


def _load() -> None:
    for model in builtin_models():
        register(model)
    for name in _plugin_modules():
        try:
            module = import_module(name)
        except ImportError as exc:
            raise ImportError(f"{PLUGINS_ENV}: cannot import strategy module {name!r}: {exc}") from exc
        register(module.STRATEGY)


_load()

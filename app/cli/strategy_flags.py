"""One flag per strategy parameter, from the strategies' own declarations.

``--NAME`` sets ``buffer.strategy.NAME`` (``ddpg.strategies.parameters_by_name``): a strategy
registered later, a plugin say, gets its flags without a line here. A value is read as
``--set`` reads one, so the model's rule, named by its field, judges it.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, Optional

import typer

from ddpg import strategies
from ddpg.configuration.presets import parse_value

_PREFIX = "strategy_param_"  # the command's keyword for a parameter's flag


def with_strategy_flags(command: Callable) -> Callable:
    """Give ``command`` (which takes ``**params``) a flag per parameter, after its
    ``--strategy``; kept up to date as strategies are registered."""
    declared = inspect.signature(command)

    def refresh() -> None:
        fixed = [p for p in declared.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        at = next(i for i, p in enumerate(fixed) if p.name == "strategy") + 1
        command.__signature__ = declared.replace(parameters=[*fixed[:at], *_flag_parameters(), *fixed[at:]])

    refresh()
    strategies.on_change(refresh)
    return command


def given_parameters(params: dict[str, Any]) -> dict[str, Any]:
    """The strategy parameters whose flags were given, by field name, values parsed."""
    return {key.removeprefix(_PREFIX): parse_value(value) for key, value in params.items()
            if key.startswith(_PREFIX) and value is not None}


def _flag_parameters() -> list[inspect.Parameter]:
    return [inspect.Parameter(_PREFIX + name, inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Optional[str],
                              default=typer.Option(None, "--" + name.replace("_", "-"), metavar=_metavar(declared),
                                                   help=_help(declared)))
            for name, declared in strategies.parameters_by_name().items()]


def _metavar(declared) -> str:
    return declared[0][1].annotation_text.split(" |")[0].upper()


def _help(declared) -> str:
    parts = []
    for kind, parameter in declared:
        rule = f" ({parameter.rule})" if parameter.rule else ""
        default = "" if parameter.default is None else f" [{parameter.default:g}]" if isinstance(
            parameter.default, float) else f" [{parameter.default}]"
        parts.append(f"{kind}: {parameter.help}{rule}{default}")
    return "; ".join(parts) + "."

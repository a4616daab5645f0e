"""The command line in its own words: an argument shows as ``RUN_ID...`` or ``[GRID]`` in the
usage line and without a Python type (``<list[str]>``) in the help; a choice that is not one
says which are, in the help's style, the nearest to what was typed, and the config field the
option sets (``app.cli.options.choice_enum``), as ``--set`` of that field would."""

from __future__ import annotations

import enum

import typer
from typer.core import TyperArgument, TyperOption

from ddpg.configuration.nearest import did_you_mean


def _suggesting(param, process_value, ctx, value):
    """``process_value``, a bad choice answered with the choices and the nearest of them."""
    try:
        return process_value(ctx, value)
    except typer.BadParameter:  # the Click that Typer carries raises its own
        if not param.type_descriptor.is_choice:
            raise
        names = [c.value if isinstance(c, enum.Enum) else str(c) for c in param.type_descriptor.choices or ()]
        given = [v for v in (value if isinstance(value, (list, tuple)) else [value]) if v not in names]
        typed = str(given[0]) if given else str(value)
        field = getattr(param.type_descriptor.annotation, "config_field", None)
        hint = f"{param.get_error_hint()} ({field})" if field else None
        raise typer.BadParameter(f"{typed!r} is not one of {'|'.join(names)}{did_you_mean(typed, names)}",
                                 ctx=ctx, param=param, param_hint=hint) from None


class WordsOption(TyperOption):
    def process_value(self, ctx, value):
        return _suggesting(self, super().process_value, ctx, value)


class WordsArgument(TyperArgument):
    def process_value(self, ctx, value):
        return _suggesting(self, super().process_value, ctx, value)

    def _usage_display_name(self) -> str:
        name = self.display_name_raw if self.required else f"[{self.display_name_raw}]"
        return name + ("..." if self.nargs != 1 else "")

    def display_type_rich(self, ctx) -> str | None:
        return None


def in_words(command):
    """``command`` and its subcommands with every parameter in words."""
    for param in command.params:
        if type(param) is TyperArgument:
            param.__class__ = WordsArgument
        elif type(param) is TyperOption:
            param.__class__ = WordsOption
    for sub in getattr(command, "commands", {}).values():
        in_words(sub)
    return command

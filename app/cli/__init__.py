"""The ``ddpg-tui`` command line: one module per command group, registered on one Typer app.

``root`` holds the app; ``training`` (run, resume), ``records`` (presets, runs), ``exports``
(export), ``sweeps`` (compare, sweep, sweeps), ``tuning`` (tune, studies), ``bench`` and
``policy`` (view, eval) add their commands as they are imported, in the order ``--help`` lists them.
"""

from __future__ import annotations

import inspect

import typer

# isort: off
from app.cli.root import app
from app.cli.words import in_words
from app.cli import training, records, exports, sweeps, tuning, bench, policy  # noqa: F401  (each registers; this order is --help's)
# isort: on

for _command in app.registered_commands:  # listed whole in `ddpg-tui --help`, not cut at 45 characters
    _command.short_help = inspect.getdoc(_command.callback).split("\n\n")[0]


def entry() -> None:
    in_words(typer.main.get_command(app))(prog_name="ddpg-tui")

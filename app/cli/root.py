"""The ``ddpg-tui`` Typer app: its help, ``--version``, and the dashboard when no command is given."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from app.cli.exits import fail
from app.cli.options import RUNS_DIR, interactive, runs_dir_option
from ddpg import __version__
from ddpg.configuration.models import RunConfig

app = typer.Typer(
    name="ddpg-tui",
    help="DDPG with replay-buffer sampling strategies: train, watch and compare runs.\n\n"
    "With no command, opens the dashboard; where stdin or stdout is not a terminal it prints "
    "this help instead, and `run` trains headless as with --no-ui.",
    no_args_is_help=False,  # no command opens the dashboard (help where stdout is no terminal)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # Click's plain help: "[default: ...]" in a help text is text, not Rich markup
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ddpg-tui {__version__}")
        raise typer.Exit()


def open_dashboard(runs_dir: Path, start: RunConfig | None = None, tensorboard: Path | bool = True) -> str | None:
    """Run the Textual app until it quits; returns the id of the run ``start`` began."""
    from app.store import StoreError
    from app.tui.app import make_app

    try:
        dashboard = make_app(runs_dir, start=start, tensorboard=tensorboard)
    except StoreError as exc:
        fail("cannot open the run store", [str(exc)])
    dashboard.run()
    return dashboard.first_run_id if start is not None else None


@app.callback(invoke_without_command=True)
def main(
    ctx: typer.Context,
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    runs_dir: Optional[Path] = RUNS_DIR,
) -> None:
    """With no command: the dashboard (see the app's help)."""
    if ctx.invoked_subcommand is not None:
        return
    if not interactive():
        typer.echo(ctx.get_help())
        raise typer.Exit()
    open_dashboard(runs_dir_option(runs_dir))

"""How a command ends: its exit codes, the error console and the one way to fail.

Exit codes scripts rely on: 0 finished, 1 training failed, 2 invalid input,
3 below ``--fail-below``, 130 interrupted.
"""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console

EXIT_FAILED, EXIT_INVALID, EXIT_BELOW, EXIT_INTERRUPTED = 1, 2, 3, 130
err = Console(stderr=True, highlight=False)


def fail(title: str, lines: list[str] = (), code: int = EXIT_INVALID) -> NoReturn:
    err.print(f"[bold red]ddpg-tui: {title}[/]", markup=True)
    for line in list(lines)[:20]:
        err.print(f"  {line}", markup=False, soft_wrap=True)
    raise typer.Exit(code)


def exit_for(status: str, final_eval: float | None, fail_below: float | None) -> None:
    if status == "failed":
        raise typer.Exit(EXIT_FAILED)
    if status == "interrupted":
        raise typer.Exit(EXIT_INTERRUPTED)
    if fail_below is not None and (final_eval is None or final_eval < fail_below):
        err.print(f"final evaluation {final_eval} is below --fail-below {fail_below}")
        raise typer.Exit(EXIT_BELOW)

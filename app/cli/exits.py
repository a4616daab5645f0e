"""How a command ends: its exit codes, the error console and the one way to fail.

Exit codes scripts rely on: 0 finished, 1 training failed, 2 invalid input,
3 below ``--fail-below``, 130 interrupted, 141 stopped because its output was closed.
"""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console

from app.signals import OUTPUT_CLOSED

EXIT_FAILED, EXIT_INVALID, EXIT_BELOW, EXIT_INTERRUPTED = 1, 2, 3, 130
EXIT_OUTPUT_CLOSED = 141  # 128 + SIGPIPE, as a shell reports a command a closed pipe ended
err = Console(stderr=True, highlight=False)


def fail(title: str, lines: list[str] = (), code: int = EXIT_INVALID) -> NoReturn:
    err.print(f"[bold red]ddpg-tui: {title}[/]", markup=True)
    for line in list(lines)[:20]:
        err.print(f"  {line}", markup=False, soft_wrap=True)
    raise typer.Exit(code)


def exit_for(status: str, final_eval: float | None, fail_below: float | None) -> None:
    if status == "failed":
        raise typer.Exit(EXIT_FAILED)
    if status == OUTPUT_CLOSED:
        raise typer.Exit(EXIT_OUTPUT_CLOSED)
    if status == "interrupted":
        raise typer.Exit(EXIT_INTERRUPTED)
    if fail_below is not None and (final_eval is None or final_eval < fail_below):
        shown = "none" if final_eval is None else f"{final_eval:,.1f}"
        err.print(f"final evaluation {shown} is below --fail-below {fail_below:,g}")
        raise typer.Exit(EXIT_BELOW)

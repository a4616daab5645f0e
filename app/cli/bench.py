"""``bench``: the benchmark harness of a source checkout, launched as its own process."""

from __future__ import annotations

import typer

from app.cli.exits import fail
from app.cli.root import app


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
             add_help_option=False)
def bench(ctx: typer.Context) -> None:
    """Benchmark steps/s against SB3 and a CleanRL-style loop; writes BENCHMARKS.md (`bench --help`)."""
    from app.bench_launcher import NoCheckout, launch

    try:
        code = launch(ctx.args)
    except NoCheckout as exc:
        fail("ddpg-tui bench needs a source checkout", exc.lines)
    raise typer.Exit(code)

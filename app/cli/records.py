"""``presets`` and ``runs``: what the shipped presets and the store hold."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from app.cli.exits import fail
from app.cli.options import JSON, RUNS_DIR, open_store, runs_dir_option
from app.cli.root import app
from ddpg.configuration.builder import list_presets
from ddpg.configuration.models import RunConfig


def _key_parameters(config: RunConfig) -> str:
    budget = f"{config.train.steps:,} steps" if config.train.steps else f"{config.train.episodes:,} episodes"
    return f"buffer {config.buffer.size:,}, {budget}, seed {config.train.seed}"


@app.command()
def presets(json_out: bool = JSON) -> None:
    """List the shipped presets."""
    infos = list_presets()
    if json_out:
        for info in infos:
            c = info.config
            record = {"name": info.name, "error": info.error}
            if c is not None:
                strategy = c.buffer.strategy.model_dump()
                record = {"name": info.name, "description": c.description, "env": c.env.id,
                          "strategy": strategy, "buffer_size": c.buffer.size,
                          "steps": c.train.steps, "episodes": c.train.episodes}
            typer.echo(json.dumps(record))
        return
    table = Table("name", "env", "strategy", "parameters", title="presets", title_justify="left")
    for info in infos:
        c = info.config
        if c is None:
            table.add_row(info.name, "[red]invalid[/]", info.error or "", "")
        else:
            table.add_row(info.name, c.env.id, c.strategy_summary(), _key_parameters(c))
    Console().print(table)


RUNS_LIMIT = 50  # runs the table lists unless --limit or --all says otherwise


@app.command()
def runs(
    runs_dir: Optional[Path] = RUNS_DIR,
    json_out: bool = typer.Option(False, "--json", help="Machine-readable output on stdout: every run "
                                          "(--limit N: the newest N), oldest first."),
    limit: Optional[int] = typer.Option(None, "--limit", "-n", min=1, metavar="N",
                                        help=f"List the newest N runs [{RUNS_LIMIT}; with --json, all]."),
    all_runs: bool = typer.Option(False, "--all", "-a", help="List every run."),
    wide: bool = typer.Option(False, "--wide", "-w", help="Every column, as plain text (as when piped)."),
) -> None:
    """List the runs in the store: the newest, oldest first (--limit N, --all)."""
    if limit is not None and all_runs:
        fail("invalid options", ["--limit N and --all: give one"])
    if limit is None and not (all_runs or json_out):
        limit = RUNS_LIMIT
    with open_store(runs_dir) as store:
        rows = store.newest_runs(limit)[::-1]
        total = store.count_runs() if limit is not None else len(rows)
        scored = store.final_eval_summaries([row.run_id for row in rows]) if json_out else {}
    if json_out:  # final_eval is last_eval's older name: the last periodic evaluation, not a final_eval event
        for row in rows:
            typer.echo(json.dumps({**row.to_dict(), "last_eval": row.final_eval,
                                   "final_evals": scored.get(row.run_id, {})}))
        return
    title = f"runs in {runs_dir_option(runs_dir)}"
    if len(rows) < total:
        title += f" · the newest {len(rows):,} of {total:,} (--all lists every run, --limit N the newest N)"
    console = Console()
    cells = [_run_cells(r) for r in rows]
    if wide or not console.is_terminal:  # for a pipe or a wide look: every column, whole, no box
        typer.echo(title)
        typer.echo(plain_table(RUN_COLUMNS, cells))
        return
    shown = _columns_that_fit(cells, console.width)
    if len(shown) < len(RUN_COLUMNS):
        title += f" · {len(RUN_COLUMNS) - len(shown)} columns left out at this width (--wide shows them)"
    table = Table(*(RUN_COLUMNS[i] for i in shown), title=title, title_justify="left")
    for row in cells:
        table.add_row(*(row[i] for i in shown))
    console.print(table)


# The runs table's columns, and the order they give way in on a narrow terminal (last first).
RUN_COLUMNS = ("run id", "status", "env", "strategy", "products", "episodes", "steps", "last return", "last eval",
               "best eval", "best step")
KEPT_FIRST = ("run id", "status", "best eval", "best step", "last eval", "env", "strategy", "steps", "episodes",
              "last return", "products")


def _run_cells(r) -> list[str]:
    fmt = lambda v: "" if v is None else f"{v:,.1f}"  # noqa: E731
    return [r.run_id, r.status, r.env_id, r.strategy, r.precision or "", f"{r.episodes:,}", f"{r.steps:,}",
            fmt(r.last_return), fmt(r.final_eval), fmt(r.best_eval), "" if r.best_step is None else f"{r.best_step:,}"]


def plain_table(header: tuple[str, ...], rows: list[list[str]]) -> str:
    """Columns of text aligned by spaces, none cut, "-" for an empty cell: what `grep` and
    `awk` read."""
    widths = [max([len(name), *(len(row[i]) for row in rows)]) for i, name in enumerate(header)]
    lines = [header, *rows]
    return "\n".join("  ".join((cell or "-").ljust(w) for cell, w in zip(line, widths)).rstrip() for line in lines)


def _columns_that_fit(cells: list[list[str]], width: int) -> list[int]:
    """The indices of the columns to show, in table order: the longest start of KEPT_FIRST
    that fits ``width`` whole, so that no cell is cut (a cut number misleads)."""
    needed = [max([len(name), *(len(row[i]) for row in cells)]) + 3 for i, name in enumerate(RUN_COLUMNS)]
    shown, used = [], 1
    for i in (RUN_COLUMNS.index(name) for name in KEPT_FIRST):
        if shown and used + needed[i] > width:
            break
        shown.append(i)
        used += needed[i]
    return sorted(shown)

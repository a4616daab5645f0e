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
) -> None:
    """List the runs in the store: the newest, oldest first (--limit N, --all)."""
    if limit is not None and all_runs:
        fail("invalid options", ["--limit N and --all: give one"])
    if limit is None and not (all_runs or json_out):
        limit = RUNS_LIMIT
    with open_store(runs_dir) as store:
        rows = store.newest_runs(limit)[::-1]
        total = store.count_runs() if limit is not None else len(rows)
    if json_out:
        for row in rows:
            typer.echo(json.dumps(row.to_dict()))
        return
    title = f"runs in {runs_dir_option(runs_dir)}"
    if len(rows) < total:
        title += f" · the newest {len(rows):,} of {total:,} (--all lists every run, --limit N the newest N)"
    table = Table("run id", "status", "env", "strategy", "products", "episodes", "steps", "last return",
                  "best eval", title=title, title_justify="left")
    for r in rows:
        fmt = lambda v: "" if v is None else f"{v:,.1f}"  # noqa: E731
        table.add_row(r.run_id, r.status, r.env_id, r.strategy, r.precision or "", f"{r.episodes:,}", f"{r.steps:,}",
                      fmt(r.last_return), fmt(r.best_eval))
    Console().print(table)

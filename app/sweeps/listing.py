"""``ddpg-tui sweeps``: the sweeps of a store, or one sweep's trials and curves, as Rich tables
or JSON lines; and the words both these tables and the dashboard use. Reads only."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.table import Table

from app.sweeps.feed import SweepFeed
from app.sweeps.read_only_store import ReadOnlyStore, SweepSummary
from app.sweeps.records import SweepRow

STATUS_ORDER = ("running", "pending", "interrupted", "failed")  # of the title's counts


def fmt_return(value: float | None) -> str:
    return "" if value is None else f"{value:,.1f}"


def fmt_progress(fraction: float) -> str:
    return f"{fraction:.0%}"


def grid_name(grid: str) -> str:
    """A grid given as a path is shown by its file name."""
    return Path(grid).name if "/" in grid else grid


def sweep_line(sweep: SweepRow, counts: dict[str, int]) -> str:
    """``sweep-… · grid · running · 3/6 finished · 1 running · 2 pending``"""
    total = sum(counts.values())
    order = {status: i for i, status in enumerate(STATUS_ORDER)}
    rest = [f"{counts[s]} {s}" for s in sorted(counts, key=lambda s: order.get(s, len(order))) if s != "finished"]
    return " · ".join([sweep.sweep_id, grid_name(sweep.grid), sweep.status,
                       f"{counts.get('finished', 0)}/{total} finished", *rest])


def _created(sweep: SweepRow) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(sweep.created_at))


def sweeps_table(summaries: list[SweepSummary], title: str) -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column("sweep id", no_wrap=True)  # the id to copy: never wrapped
    table.add_column("grid")
    table.add_column("status")
    table.add_column("finished", justify="right")
    table.add_column("created", no_wrap=True)
    for s in reversed(summaries):  # newest first, as `ddpg-tui runs`
        table.add_row(s.sweep.sweep_id, grid_name(s.sweep.grid), s.sweep.status,
                      f"{s.finished}/{s.total}", _created(s.sweep))
    return table


def trials_table(feed: SweepFeed) -> Table:
    table = Table(title=sweep_line(feed.sweep, feed.counts()), title_justify="left")
    for name in ("trial", "configuration", "seed", "status", "progress", "last return", "final eval"):
        table.add_column(name, no_wrap=name == "configuration",
                         justify="left" if name in ("configuration", "status") else "right")
    for i, t in feed.trials.items():
        s = feed.states[i]
        table.add_row(str(i), t.configuration, str(t.seed), s.status, fmt_progress(feed.progress(i)),
                      fmt_return(s.last_return), fmt_return(s.final_eval))
    return table


def bands_table(feed: SweepFeed) -> Table:
    """Each configuration's curve at its last episode: the dashboard's chart in numbers."""
    table = Table("configuration", "episode", "mean return", "95% low", "95% high", "seeds",
                  title="mean over seeds of the rolling mean (10), Student-t 95% interval", title_justify="left")
    for name, band in feed.bands.items():
        if not len(band):
            table.add_row(name, "", "", "", "", "0")
            continue
        low, high = (None if v != v else float(v) for v in (band.low[-1], band.high[-1]))
        table.add_row(name, str(int(band.episode[-1])), fmt_return(float(band.mean[-1])),
                      fmt_return(low), fmt_return(high), str(int(band.seeds[-1])))
    return table


def sweep_records(summaries: list[SweepSummary]) -> list[dict]:
    return [{"sweep_id": s.sweep.sweep_id, "grid": s.sweep.grid, "status": s.sweep.status,
             "created_at": s.sweep.created_at, "finished": s.finished, "trials": s.total,
             "message": s.sweep.message} for s in summaries]


def trial_records(feed: SweepFeed) -> list[dict]:
    out = []
    for i, t in feed.trials.items():
        s = feed.states[i]
        out.append({"sweep_id": feed.sweep_id, "trial": i, "configuration": t.configuration, "seed": t.seed,
                    "run_id": t.run_id, "status": s.status, "progress": feed.progress(i),
                    "episodes": s.episodes, "steps": s.steps, "last_return": s.last_return,
                    "final_eval": s.final_eval})
    return out


def print_sweeps(runs_dir: Path, *, json_out: bool) -> None:
    """Raises StoreError where there is no store."""
    with ReadOnlyStore(runs_dir) as reader:
        summaries = reader.sweeps()
    if json_out:
        for record in sweep_records(summaries):
            print(json.dumps(record))
        return
    Console().print(sweeps_table(summaries, f"sweeps in {runs_dir}"))


def print_feed(runs_dir: Path, open_feed: Callable, records: Callable, tables: tuple[Callable, ...], *,
               json_out: bool) -> None:
    """A feed read once (``open_feed(reader)``): its ``records`` as JSON lines, or its ``tables``."""
    with ReadOnlyStore(runs_dir) as reader:
        feed = open_feed(reader)
        feed.poll()
    if json_out:
        for record in records(feed):
            print(json.dumps(record))
        return
    console = Console()
    for table in tables:
        console.print(table(feed))


def print_sweep(runs_dir: Path, sweep_id: str, *, json_out: bool) -> None:
    """One sweep's trials (and, as tables, its curves' last points); StoreError for an unknown id."""
    print_feed(runs_dir, lambda reader: SweepFeed(reader, sweep_id), trial_records, (trials_table, bands_table),
               json_out=json_out)


def check_sweep(runs_dir: Path, sweep_id: str) -> None:
    """StoreError unless the store holds the sweep."""
    with ReadOnlyStore(runs_dir) as reader:
        reader.get(sweep_id)

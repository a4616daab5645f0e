"""``ddpg-tui studies``: the studies of a store, or one study's trials and best value so far, as
Rich tables or JSON lines; and the words both these tables and the dashboard use. Reads only,
through the store's read-only connection (``app.sweeps.read_only_store.ReadOnlyStore``), so it never
writes a store a study driver is filling."""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from app.sweeps.listing import fmt_progress, grid_name, print_feed
from app.sweeps.read_only_store import ReadOnlyStore
from app.tuning.feed import StudyFeed
from app.tuning.records import ENDED, StudyRow, StudyTrial, has_study_tables, read_study_trials, study_row
from app.tuning.report import best_trial, fmt_param, fmt_value, json_float

STATE_ORDER = ("complete", "pruned", "failed", "running")  # of a study's counts


@dataclass(frozen=True)
class StudySummary:
    study: StudyRow
    trials: list[StudyTrial]

    def count(self, state: str) -> int:
        return sum(t.state == state for t in self.trials)

    @property
    def done(self) -> int:
        return sum(t.state in ENDED for t in self.trials)

    @property
    def best(self) -> float | None:
        best = best_trial(self.trials)
        return None if best is None else best.value


def study_summaries(db: sqlite3.Connection) -> list[StudySummary]:
    """Every study of the store, oldest first (none in a store without studies)."""
    if not has_study_tables(db):
        return []
    rows = db.execute("SELECT * FROM studies ORDER BY created_at").fetchall()
    return [StudySummary(study_row(r), read_study_trials(db, r["study_id"])) for r in rows]


def read_studies(runs_dir: Path) -> list[StudySummary]:
    """``study_summaries`` of the store in ``runs_dir``; StoreError where there is no store."""
    with ReadOnlyStore(runs_dir) as reader:
        return study_summaries(reader.db)


def study_line(study: StudyRow, trials: list[StudyTrial]) -> str:
    """``study-… · space · running · 3/40 done · 2 complete · 1 pruned · 1 running · best -512.3 (trial 2)``"""
    counts = {state: sum(t.state == state for t in trials) for state in STATE_ORDER}
    done = sum(t.state in ENDED for t in trials)
    best = best_trial(trials)
    tail = "no complete trial yet" if best is None else f"best {fmt_value(best.value)} (trial {best.trial})"
    return " · ".join([study.study_id, grid_name(study.space), study.status, f"{done}/{study.target} done",
                       *(f"{n} {state}" for state, n in counts.items() if n), tail])


def study_records(summaries: list[StudySummary]) -> list[dict]:
    return [{"study_id": s.study.study_id, "space": s.study.space, "status": s.study.status,
             "created_at": s.study.created_at, "metric": s.study.metric, "trials": s.study.target,
             "done": s.done, "complete": s.count("complete"), "pruned": s.count("pruned"),
             "failed": s.count("failed"), "best_value": s.best, "message": s.study.message} for s in summaries]


def studies_table(summaries: list[StudySummary], title: str) -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column("study id", no_wrap=True)  # the id to copy: never wrapped
    for name in ("space", "status", "done", "complete", "pruned", "failed", "best value", "created"):
        table.add_column(name, justify="left" if name in ("space", "status", "created") else "right",
                         no_wrap=name == "created")
    for s in reversed(summaries):  # newest first, as `ddpg-tui runs`
        table.add_row(s.study.study_id, grid_name(s.study.space), s.study.status, f"{s.done}/{s.study.target}",
                      str(s.count("complete")), str(s.count("pruned")), str(s.count("failed")), fmt_value(s.best),
                      time.strftime("%Y-%m-%d %H:%M", time.localtime(s.study.created_at)))
    return table


def print_studies(runs_dir: Path, *, json_out: bool) -> None:
    """Raises StoreError where there is no store."""
    summaries = read_studies(runs_dir)
    if json_out:
        for record in study_records(summaries):
            print(json.dumps(record))
        return
    Console().print(studies_table(summaries, f"studies in {runs_dir}"))


def trial_columns(feed: StudyFeed) -> tuple[str, ...]:
    """The columns of a study's trials table: fixed ones, a column a searched parameter, the message."""
    return ("trial", "state", "value", "95% low", "95% high", "progress", *feed.params, "message")


LEFT = ("state", "message")  # the columns of words; numbers are right-aligned


def trial_cells(feed: StudyFeed, trial: int) -> tuple[str, ...]:
    """A trial's row, in ``trial_columns`` order."""
    t, progress = feed.trials[trial], feed.progress.get(trial)
    return (str(t.trial), t.state, fmt_value(t.value), fmt_value(t.ci_low), fmt_value(t.ci_high),
            "" if progress is None else fmt_progress(progress),
            *(fmt_param(t.params[p]) if p in t.params else "" for p in feed.params), t.message or "")


def study_trials_table(feed: StudyFeed) -> Table:
    table = Table(title=study_line(feed.study, list(feed.trials.values())), title_justify="left")
    for name in trial_columns(feed):
        table.add_column(name, justify="left" if name in LEFT else "right")
    for trial in feed.trials:
        table.add_row(*trial_cells(feed, trial))
    return table


def best_so_far_table(feed: StudyFeed) -> Table:
    """The best value so far at each ended trial: the dashboard's chart in numbers."""
    table = Table("trial", "best so far", title="the best value so far", title_justify="left")
    for trial, best in feed.best_so_far():
        table.add_row(str(trial), fmt_value(best))
    return table


def study_trial_records(feed: StudyFeed) -> list[dict]:
    best = dict(feed.best_so_far())
    return [{"study_id": feed.study_id, "trial": t.trial, "state": t.state, "params": t.params,
             "value": json_float(t.value), "ci_low": t.ci_low, "ci_high": t.ci_high,
             "progress": feed.progress.get(t.trial), "best_so_far": best.get(t.trial), "message": t.message,
             "run_ids": list(t.run_ids)} for t in feed.trials.values()]


def print_study(runs_dir: Path, study_id: str, *, json_out: bool) -> None:
    """One study's trials and its best value so far; StoreError for an unknown id."""
    print_feed(runs_dir, lambda reader: StudyFeed(reader, study_id), study_trial_records,
               (study_trials_table, best_so_far_table), json_out=json_out)


def check_study(runs_dir: Path, study_id: str) -> None:
    """StoreError unless the store holds the study."""
    with ReadOnlyStore(runs_dir) as reader:
        StudyFeed(reader, study_id)

"""``ddpg-tui studies``: the studies of a store, as a Rich table or JSON lines. Reads only,
through the store's read-only connection (``app.sweeps.reader.SweepReader``), so it never
writes a store a study driver is filling."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from app.sweeps.listing import grid_name
from app.sweeps.reader import SweepReader
from app.tuning.records import ENDED, StudyRow, StudyTrial, read_study_trials, study_row
from app.tuning.report import best_trial, fmt_value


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


def read_studies(runs_dir: Path) -> list[StudySummary]:
    """Every study of the store, oldest first (none in a store without studies); StoreError
    where there is no store."""
    with SweepReader(runs_dir) as reader:
        if reader.db.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name IN"
                             " ('studies', 'study_trials', 'study_runs')").fetchone()[0] < 3:
            return []
        rows = reader.db.execute("SELECT * FROM studies ORDER BY created_at").fetchall()
        return [StudySummary(study_row(r), read_study_trials(reader.db, r["study_id"])) for r in rows]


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

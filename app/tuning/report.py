"""A study's result: each trial as it ends (a line, or a JSON line), then the best configuration
with its interval over seeds, the top trials and each parameter's importance, and the best
configuration written as a preset that ``ddpg-tui run --preset`` trains."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from app.store import RunStore
from app.tuning.records import StudyRow, StudyTrial
from ddpg.checkpoints.atomic import atomic_write
from ddpg.configuration.models import stored_config
from ddpg.run.provenance import config_file_text

TOP = 5


def fmt_value(value: float | None) -> str:
    return "" if value is None else f"{value:,.1f}"


def fmt_param(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else json.dumps(value)


def fmt_params(params: dict[str, Any]) -> str:
    return ", ".join(f"{name}={fmt_param(value)}" for name, value in params.items())


def seeds(n: int) -> str:
    return f"{n} seed" + ("" if n == 1 else "s")


def json_float(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else value


def best_trial(trials: list[StudyTrial]) -> StudyTrial | None:
    complete = [t for t in trials if t.state == "complete" and t.value is not None]
    return max(complete, key=lambda t: t.value, default=None)


def trial_record(study_id: str, trial: StudyTrial) -> dict[str, Any]:
    return {"event": "trial", "study_id": study_id, "trial": trial.trial, "params": trial.params,
            "value": json_float(trial.value), "state": trial.state, "run_ids": list(trial.run_ids)}


def finished_record(study: StudyRow, best: StudyTrial | None) -> dict[str, Any]:
    """The last JSON line of a session; ``status`` says whether the study ended or was stopped."""
    about = None if best is None else {"params": best.params, "value": best.value,
                                        "ci_low": json_float(best.ci_low), "ci_high": json_float(best.ci_high)}
    return {"event": "study_finished", "study_id": study.study_id, "status": study.status, "best": about}


def trial_line(trial: StudyTrial) -> str:
    """``trial 3 complete: -512.3 [-600.1, -450.2] · buffer.strategy.beta=1.23``"""
    head = f"trial {trial.trial} {trial.state}"
    if trial.state == "complete":
        head += f": {fmt_value(trial.value)}" + (f" [{fmt_value(trial.ci_low)}, {fmt_value(trial.ci_high)}]"
                                                 if trial.ci_low is not None else "")
    tail = f" ({trial.message})" if trial.message and trial.state != "complete" else ""
    return f"{head} · {fmt_params(trial.params)}{tail}"


class TrialPrinter:
    """A session's news as it comes: the study's id at its start, then each trial as it ends,
    as a JSON line on stdout (``json_out``) or a line on ``err``."""

    def __init__(self, study_id: str | None, *, json_out: bool, err: Console):
        self.study_id, self.json_out, self.err = study_id, json_out, err
        self.out = sys.stdout  # kept: on Ray the driver sends whatever else is printed to stderr

    def started(self, study_id: str, trials: int, runs: int) -> None:
        self.study_id = study_id
        self.err.print(f"study {study_id} · {trials} trials of {seeds(runs)}", markup=False, highlight=False)

    def __call__(self, trial: StudyTrial) -> None:
        if self.json_out:
            print(json.dumps(trial_record(self.study_id, trial)), file=self.out, flush=True)
        else:
            self.err.print(trial_line(trial), markup=False, highlight=False)


def metric_words(study: StudyRow) -> str:
    return f"IQM over seeds of the {study.metric} return"


def result_lines(study: StudyRow, trials: list[StudyTrial]) -> list[str]:
    """The study's counts, and the best trial's value with its interval over seeds."""
    counts = {state: sum(t.state == state for t in trials) for state in ("complete", "pruned", "failed", "running")}
    lines = [f"{study.study_id} · {study.space} · " + " · ".join(f"{n} {s}" for s, n in counts.items() if n)]
    best = best_trial(trials)
    if best is None:
        return lines + ["no complete trial yet"]
    interval = ("no interval below 10 seeds" if best.ci_low is None else f"95% BCa bootstrap interval over its "
                f"{seeds(len(best.run_ids))} {fmt_value(best.ci_low)} .. {fmt_value(best.ci_high)}")
    return lines + [f"best: trial {best.trial}, {metric_words(study)} {fmt_value(best.value)} ({interval})"]


def result_tables(trials: list[StudyTrial], importances: dict[str, float] | None) -> list[Table]:
    """The best trial's parameters, the top trials, and each parameter's importance."""
    best = best_trial(trials)
    if best is None:
        return []
    head = Table("parameter", "value", title="the best configuration", title_justify="left")
    for name, value in best.params.items():
        head.add_row(name, fmt_param(value))
    ranked = sorted((t for t in trials if t.state == "complete"), key=lambda t: t.value, reverse=True)[:TOP]
    names = list(best.params)
    top = Table("trial", "value", "95% low", "95% high", *names, title=f"top {len(ranked)} trials",
                title_justify="left")
    for t in ranked:
        top.add_row(str(t.trial), fmt_value(t.value), fmt_value(t.ci_low), fmt_value(t.ci_high),
                    *(fmt_param(t.params.get(n)) for n in names))
    tables = [head, top]
    if importances:
        weights = Table("parameter", "importance", title="importance (Optuna, PED-ANOVA)", title_justify="left")
        for name, weight in importances.items():
            weights.add_row(name, f"{weight:.2f}")
        tables.append(weights)
    return tables


def print_result(console: Console, study: StudyRow, trials: list[StudyTrial],
                 importances: dict[str, float] | None) -> None:
    for line in result_lines(study, trials):
        console.print(line, markup=False, highlight=False)
    for table in result_tables(trials, importances):
        console.print(table)
    if importances is None and best_trial(trials) is not None:
        console.print("importance: needs at least 2 complete trials that Optuna can tell apart", markup=False,
                      highlight=False)


def best_preset_text(store: RunStore, study: StudyRow, best: StudyTrial, trials: int) -> str:
    """The best trial's first run (seed 0) as a preset: its config as the run resolved it
    (``ddpg.run.provenance.config_file_text``), under a head naming the study and the value."""
    run = store.get_run(best.run_ids[0])
    recorded = json.loads(run.provenance_json) if run.provenance_json else {}
    interval = "" if best.ci_low is None else f" (95% interval {fmt_value(best.ci_low)} .. {fmt_value(best.ci_high)})"
    head = [
        f"# The best configuration of study {study.study_id} ({study.space}): trial {best.trial},",
        f"# {metric_words(study)} {fmt_value(best.value)} over {seeds(len(best.run_ids))}{interval}.",
        *(f"#   {name} = {fmt_param(value)}" for name, value in best.params.items()),
        f"# The best of {trials} trials is an optimistic estimate: confirm it on fresh seeds.",
    ]
    return "\n".join(head) + "\n" + config_file_text(run.run_id, stored_config(run.config_json), recorded)


def write_best_preset(store: RunStore, study: StudyRow, trials: list[StudyTrial], path: Path) -> Path | None:
    best = best_trial(trials)
    if best is None:
        return None
    text = best_preset_text(store, study, best, sum(t.state != "running" for t in trials))
    with atomic_write(path, "w", encoding="utf-8") as out:
        out.write(text)
    return path

"""``ddpg-tui compare``: configurations side by side, over their runs, with honest statistics.

Runs are grouped into configurations; every run's episode-return curve is cut to the
shortest length among all the runs compared, reduced to a final and an area-under-curve
return (app.stats), and each configuration is summarised (mean, IQM, bootstrap intervals)
and set against a baseline configuration (probability of improvement, Welch's test).
app.compare_report shows and writes the result.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from pydantic import ValidationError

from app import stats
from app.store import RunStore, StoreError, check_run_id
from ddpg.config import RunConfig, stored_config

FINAL_EPISODES = 10  # the final return is the mean of the last 10 episode returns
PLOTS_EXTRA = "pip install 'ddpg-tui[plots]'"

# Fields that cannot change an episode's return: runs differing only in these are repetitions
# of one configuration (the seed is what repetitions vary).
REPETITION_FIELDS = {"description", "train.seed", "train.threads", "train.log_every", "train.checkpoint_every"}


class CompareError(Exception):
    """Bad input for a comparison; ``lines`` name the argument or option and the rule."""

    def __init__(self, *lines: str):
        super().__init__("\n".join(lines))
        self.lines = list(lines)


@dataclass(frozen=True)
class Estimate:
    """One metric over a configuration's runs: mean and IQM, each with its 95% interval."""

    values: tuple[float, ...]  # one per run, in run order
    mean: float
    mean_ci: tuple[float, float]
    iqm: float
    iqm_ci: tuple[float, float]


@dataclass(frozen=True)
class VersusBaseline:
    p_improvement: float
    p_improvement_ci: tuple[float, float]
    welch: stats.WelchTest


@dataclass(frozen=True)
class ConfigurationRow:
    name: str
    run_ids: tuple[str, ...]
    episodes: int
    final: Estimate
    auc: Estimate
    final_vs_baseline: VersusBaseline | None  # None for the baseline itself
    auc_vs_baseline: VersusBaseline | None

    @property
    def n_runs(self) -> int:
        return len(self.run_ids)


@dataclass(frozen=True, eq=False)
class Comparison:
    rows: tuple[ConfigurationRow, ...]
    baseline: str
    episodes: int  # the common curve length every metric uses
    seed: int
    resamples: int
    env_ids: tuple[str, ...]
    curves: dict[str, np.ndarray]  # configuration -> runs x episodes, cut to ``episodes``
    notes: tuple[str, ...] = field(default=())


# -- which runs form which configuration -------------------------------------------------------
def _run_config(store: RunStore, run_id: str) -> RunConfig:
    try:
        return stored_config(store.get_run(check_run_id(run_id)).config_json)
    except StoreError as exc:
        raise CompareError(f"RUN_ID: {exc}") from None
    except ValidationError as exc:
        raise CompareError(f"RUN_ID {run_id}: its stored config does not validate here",
                           str(exc).splitlines()[0]) from None


def _flat(data: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _experiment_fields(config: RunConfig) -> dict[str, Any]:
    return {k: v for k, v in _flat(config.model_dump(mode="json")).items() if k not in REPETITION_FIELDS}


def _buffer_size(size: int) -> str:
    for unit, scale in (("M", 1_000_000), ("k", 1_000)):
        if size >= scale and size % scale == 0:
            return f"{size // scale}{unit}"
    return f"{size:,}"


def configuration_label(config: RunConfig) -> str:
    return f"{config.strategy_summary()} · buffer {_buffer_size(config.buffer.size)}"


def groups_from_runs(store: RunStore, run_ids: Iterable[str]) -> dict[str, list[str]]:
    """Group runs that share every field of their stored config but the seed and bookkeeping
    (``REPETITION_FIELDS``), in order of first appearance.

    A configuration is named by its strategy and buffer size (``uniform · buffer 1M``); where
    two configurations share that name, the fields that tell them apart are appended
    (``uniform · buffer 1M · agent.tau=0.01``). Descriptions are not used: they are free
    text, and a preset's description stays the same when a flag changes the strategy.
    """
    keyed: dict[str, tuple[str, dict[str, Any], list[str]]] = {}
    for run_id in run_ids:
        config = _run_config(store, run_id)
        fields = _experiment_fields(config)
        key = json.dumps(fields, sort_keys=True)
        keyed.setdefault(key, (configuration_label(config), fields, []))[2].append(run_id)
    by_label: dict[str, list[dict[str, Any]]] = {}
    for label, fields, _ in keyed.values():
        by_label.setdefault(label, []).append(fields)
    groups: dict[str, list[str]] = {}
    for label, fields, ids in keyed.values():
        name = label
        if len(by_label[label]) > 1:
            rivals = by_label[label]
            differing = sorted({k for f in rivals for k in f if any(r.get(k) != f.get(k) for r in rivals)})
            name = " · ".join([label, *(f"{k}={json.dumps(fields.get(k))}" for k in differing)])
        groups[name] = ids
    return groups


def resolve_targets(store: RunStore, targets: list[str]) -> tuple[dict[str, list[str]], list[str]]:
    """The CLI's arguments as configuration groups, every id checked first, and notes: a
    SWEEP_ID gives its configurations' finished trials (the others are noted); RUN_IDs are
    grouped by configuration."""
    twice = sorted({t for t in targets if targets.count(t) > 1})
    if twice:
        raise CompareError(f"RUN_ID: {', '.join(twice)} is given twice; each run counts once")
    if len(targets) == 1 and targets[0].startswith("sweep-"):
        from app.sweeps.records import SweepRecords

        records = SweepRecords(store)
        try:
            records.get(targets[0])
        except StoreError as exc:
            raise CompareError(f"SWEEP_ID: {exc}") from None
        groups, unfinished = records.finished_groups(targets[0])
        if not groups:
            raise CompareError(f"SWEEP_ID {targets[0]}: no trial has finished yet")
        notes = [f"{len(unfinished)} unfinished trials left out (`ddpg-tui sweep --resume {targets[0]}`)"]
        return groups, notes if unfinished else []
    return groups_from_runs(store, targets), []


def choose_baseline(names: list[str], uniform: list[str], requested: str | None) -> str:
    """``requested`` by its full name or a prefix only one name has; else the only uniform
    configuration; else the first."""
    if requested is None:
        return uniform[0] if len(uniform) == 1 else names[0]
    if requested in names:
        return requested
    matches = [n for n in names if n.lower().startswith(requested.lower())]
    if len(matches) == 1:
        return matches[0]
    why = "matches several configurations" if matches else "is not a configuration of this comparison"
    raise CompareError(f"--baseline: {requested!r} {why}; give one of:", *names)


# -- the comparison ----------------------------------------------------------------------------
def _curve(store: RunStore, run_id: str) -> np.ndarray:
    return np.array([row["return"] for row in store.episodes(run_id)], dtype=float)


def _estimate(values: np.ndarray, seed: int, resamples: int) -> Estimate:
    return Estimate(
        values=tuple(float(v) for v in values),
        mean=float(stats.mean(values)),
        mean_ci=stats.bootstrap_ci(values, stats.mean, resamples=resamples, seed=seed),
        iqm=float(stats.iqm(values)),
        iqm_ci=stats.bootstrap_ci(values, stats.iqm, resamples=resamples, seed=seed),
    )


def _versus(x: np.ndarray, y: np.ndarray, seed: int, resamples: int) -> VersusBaseline:
    return VersusBaseline(
        p_improvement=stats.probability_of_improvement(x, y),
        p_improvement_ci=stats.probability_of_improvement_ci(x, y, resamples=resamples, seed=seed),
        welch=stats.welch_test(x, y),
    )


def compare_groups(
    store: RunStore,
    groups: dict[str, list[str]],
    baseline: str | None = None,
    *,
    seed: int = 0,
    resamples: int = stats.DEFAULT_RESAMPLES,
    notes: Iterable[str] = (),
) -> Comparison:
    """Compare named groups of runs (configuration name -> run ids); ``baseline`` names one
    (see :func:`choose_baseline`). Raises CompareError for unknown runs, empty groups, a run
    shorter than FINAL_EPISODES episodes or an unknown baseline."""
    if not groups:
        raise CompareError("RUN_ID: give at least one run")
    configs: dict[str, list[RunConfig]] = {}
    raw: dict[str, list[np.ndarray]] = {}
    for name, run_ids in groups.items():
        if not run_ids:
            raise CompareError(f"configuration {name!r} has no runs")
        if len(set(run_ids)) < len(run_ids):
            raise CompareError(f"configuration {name!r} lists a run twice; each run counts once")
        configs[name] = [_run_config(store, r) for r in run_ids]
        raw[name] = [_curve(store, r) for r in run_ids]
        for run_id, curve in zip(run_ids, raw[name]):
            if len(curve) < FINAL_EPISODES:
                raise CompareError(f"RUN_ID {run_id}: {len(curve)} episodes; compare needs at least "
                                   f"{FINAL_EPISODES} per run (the final return is the mean of the last {FINAL_EPISODES})")
    names = list(groups)
    uniform = [n for n in names if all(c.buffer.strategy.kind == "uniform" for c in configs[n])]
    chosen = choose_baseline(names, uniform, baseline)

    episodes = min(len(c) for curves in raw.values() for c in curves)
    curves = {name: np.stack([c[:episodes] for c in raw[name]]) for name in names}
    final = {name: stats.final_return(c, FINAL_EPISODES) for name, c in curves.items()}
    auc = {name: stats.auc_return(c) for name, c in curves.items()}
    rows = []
    for name in names:
        versus = name != chosen
        rows.append(ConfigurationRow(
            name=name, run_ids=tuple(groups[name]), episodes=episodes,
            final=_estimate(final[name], seed, resamples), auc=_estimate(auc[name], seed, resamples),
            final_vs_baseline=_versus(final[name], final[chosen], seed, resamples) if versus else None,
            auc_vs_baseline=_versus(auc[name], auc[chosen], seed, resamples) if versus else None,
        ))
    return Comparison(
        rows=tuple(rows), baseline=chosen, episodes=episodes, seed=seed, resamples=resamples,
        env_ids=tuple(dict.fromkeys(c.env.id for cs in configs.values() for c in cs)),
        curves=curves, notes=(*notes, *_notes(store, groups, raw, episodes)),
    )


def _notes(store: RunStore, groups: dict[str, list[str]], raw: dict[str, list[np.ndarray]], episodes: int):
    lengths = {len(c) for curves in raw.values() for c in curves}
    if len(lengths) > 1:
        yield f"curves cut to {episodes} episodes, the shortest run's length (runs have {min(lengths)}-{max(lengths)})"
    unfinished = [r for ids in groups.values() for r in ids if store.get_run(r).status != "finished"]
    if unfinished:
        yield f"not finished: {', '.join(unfinished)}"
    single = [name for name, ids in groups.items() if len(ids) < 2]
    if single:
        yield f"one run only, so no interval or test: {', '.join(single)}"


# -- the command's checks, before anything is written -----------------------------------------
def require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise CompareError(f"--png: matplotlib is not installed; {PLOTS_EXTRA}") from None


def check_output_path(path: Path, option: str) -> None:
    """The file can be created: not a folder, and its nearest existing folder is writable."""
    path = Path(path)
    if path.is_dir():
        raise CompareError(f"{option}: {path} is a folder; give a file name")
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise CompareError(f"{option}: cannot create {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CompareError(f"{option}: cannot create {path}: {parent} is not writable")


def check_outputs(png: Path | None, csv_path: Path | None) -> None:
    if png is not None:
        require_matplotlib()
        check_output_path(png, "--png")
    if csv_path is not None:
        check_output_path(csv_path, "--csv")
    if png is not None and csv_path is not None and Path(png).absolute() == Path(csv_path).absolute():
        raise CompareError("--png and --csv: give two different files")

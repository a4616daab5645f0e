"""``ddpg-tui compare``: configurations side by side, over their runs, with honest statistics.

Runs are grouped into configurations; every run's episode-return curve is cut to the
shortest length among all the runs compared, reduced to a final and an area-under-curve
return (app.stats), and with ``metric="eval"`` the run's last evaluation is taken too, with
``metric="distance"`` the mean distance of its last episodes (the body's x progress). Those
numbers are judged by app.verdicts: each configuration against a baseline configuration,
paired by seed where both have the same seeds (a sweep's configurations share their seeds,
and so their warm-up, environment streams and noise), else as independent samples. Runs of
different product precision (bfloat16 or float32, see ddpg.run.provenance) are never pooled.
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
from app.verdicts import Estimate, Options, VersusBaseline, estimate, judge
from ddpg import strategies
from ddpg.configuration.grids import METRICS, Analysis, parse_margin
from ddpg.configuration.models import RunConfig, stored_config
from ddpg.configuration.presets import flat_fields
from ddpg.run.events import STOPPED_EARLY

FINAL_EPISODES = 10  # the final return is the mean of the last 10 episode returns
TRAINING_METRICS = ("final", "auc")  # from the episode-return curves, always reported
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
class ConfigurationRow:
    name: str
    run_ids: tuple[str, ...]
    episodes: int
    estimates: dict[str, Estimate]  # metric -> estimate, in the comparison's metric order
    against: dict[str, VersusBaseline | None]  # metric -> versus the baseline; None for the baseline itself
    precision: str = "unrecorded"  # the hidden-layer products every one of its runs trained with
    seeds: tuple[int, ...] = ()  # each run's seed, in run order

    @property
    def n_runs(self) -> int:
        return len(self.run_ids)

    @property
    def final(self) -> Estimate:
        return self.estimates["final"]

    @property
    def auc(self) -> Estimate:
        return self.estimates["auc"]

    @property
    def final_vs_baseline(self) -> VersusBaseline | None:
        return self.against["final"]

    @property
    def auc_vs_baseline(self) -> VersusBaseline | None:
        return self.against["auc"]


@dataclass(frozen=True, eq=False)
class Comparison:
    rows: tuple[ConfigurationRow, ...]
    baseline: str
    episodes: int  # the common curve length every metric uses
    seed: int
    resamples: int
    env_ids: tuple[str, ...]
    curves: dict[str, np.ndarray]  # configuration -> runs x episodes, cut to ``episodes``
    metrics: tuple[str, ...]  # the chosen metric first
    notes: tuple[str, ...] = field(default=())
    options: Options = field(default_factory=Options)
    families: dict[str, int] = field(default_factory=dict)  # Holm's families: name -> size

    @property
    def metric(self) -> str:
        return self.metrics[0]


# -- which runs form which configuration -------------------------------------------------------
def _run_config(store: RunStore, run_id: str) -> RunConfig:
    try:
        return stored_config(store.get_run(check_run_id(run_id)).config_json)
    except StoreError as exc:
        raise CompareError(f"RUN_ID: {exc}") from None
    except ValidationError as exc:
        raise CompareError(f"RUN_ID {run_id}: its stored config does not validate here",
                           str(exc).splitlines()[0]) from None


def _experiment_fields(config: RunConfig) -> dict[str, Any]:
    return {k: v for k, v in flat_fields(config.model_dump(mode="json")).items() if k not in REPETITION_FIELDS}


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


def run_precision(store: RunStore, run_id: str, config: RunConfig) -> str:
    """The product precision a run trained with: as recorded, else what its config fixes
    regardless of the machine, else "unrecorded" (an ``auto`` run from before the record)."""
    recorded = store.get_run(run_id).precision
    if recorded:
        return recorded
    agent = config.agent
    if agent.resolved_implementation != "fused" or agent.matmul == "float32" or agent.device != "cpu":
        return "float32"
    return "bfloat16" if agent.matmul == "bfloat16" else "unrecorded"


def split_by_precision(store: RunStore, groups: dict[str, list[str]],
                       baseline: str | None) -> tuple[dict[str, dict[str, list[str]]], list[str]]:
    """Each group's runs by product precision: bfloat16 and float32 runs of one config are
    different experiments, never pooled. A group whose runs differ becomes one group per
    precision, named ``NAME · PRECISION``; returns name -> {precision: run ids} and notes."""
    out: dict[str, dict[str, list[str]]] = {}
    notes = []
    for name, run_ids in groups.items():
        by_precision: dict[str, list[str]] = {}
        for run_id in run_ids:
            by_precision.setdefault(run_precision(store, run_id, _run_config(store, run_id)), []).append(run_id)
        if len(by_precision) == 1:
            out[name] = by_precision
            continue
        if name == baseline:
            raise CompareError(f"--baseline {baseline!r}: its runs trained with different product precisions "
                               f"({', '.join(by_precision)}); name one of "
                               + ", ".join(f"'{name} · {p}'" for p in by_precision))
        notes.append(f"{name}: runs with {' and '.join(by_precision)} products, compared as separate configurations")
        for precision, ids in by_precision.items():
            out[f"{name} · {precision}"] = {precision: ids}
    return out, notes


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


def declared_analysis(store: RunStore, targets: list[str]) -> tuple[Analysis, str | None]:
    """The analysis a single sweep's grid declared before its data (``[analysis]``), and the
    grid's name; the defaults, and no name, for runs given by id."""
    if len(targets) != 1 or not targets[0].startswith("sweep-"):
        return Analysis(), None
    from app.sweeps.records import SweepRecords

    try:
        row = SweepRecords(store).get(targets[0])
    except StoreError as exc:
        raise CompareError(f"SWEEP_ID: {exc}") from None
    declared = json.loads(row.grid_json).get("analysis") or {}
    try:
        return Analysis.model_validate(declared), row.grid
    except ValidationError as exc:
        raise CompareError(f"SWEEP_ID {targets[0]}: its grid's [analysis] does not validate here",
                           str(exc).splitlines()[0]) from None


def _share_or_amount(option: str, value: str | float, what: str = "margin") -> tuple[float, bool]:
    try:
        return parse_margin(value)
    except ValueError as exc:  # parse_margin's rule names a margin; --plan's value is an effect
        raise CompareError(f"{option}: {str(exc).replace('the margin', f'the {what}')}") from None


def resolve_options(analysis: Analysis, *, seed: int = 0, test: str | None = None, margin: str | None = None,
                    family: str | None = None, plan: str | None = None) -> tuple[Options, tuple[float, bool] | None]:
    """The comparison's options, a flag over the grid's declared analysis over the defaults, and
    ``--plan``'s effect (amount, relative) or None. CompareError naming the option and the rule."""
    declared_margin = None if analysis.margin is None else _share_or_amount("[analysis] margin", analysis.margin)
    options = Options(
        primary_test=test or analysis.primary_test,
        margin=_share_or_amount("--margin", margin) if margin is not None else declared_margin,
        family=family or analysis.family, seed=seed,
    )
    return options, None if plan is None else _share_or_amount("--plan", plan, "effect")


def choose_baseline(names: list[str], uniform: list[str], requested: str | None, option: str = "--baseline") -> str:
    """``requested`` by its full name or a prefix only one name has; else the only uniform
    configuration; else the first. ``option`` names where ``requested`` came from, for errors."""
    if requested is None:
        return uniform[0] if len(uniform) == 1 else names[0]
    if requested in names:
        return requested
    matches = [n for n in names if n.lower().startswith(requested.lower())]
    if len(matches) == 1:
        return matches[0]
    why = "matches several configurations" if matches else "is not a configuration of this comparison"
    raise CompareError(f"{option}: {requested!r} {why}; give one of:", *names)


# -- the comparison ----------------------------------------------------------------------------
def _curves(store: RunStore, groups: dict[str, list[str]]) -> dict[str, list[np.ndarray]]:
    """Each group's runs' episode-return curves, read for all the runs at once."""
    returns = store.episode_columns([r for run_ids in groups.values() for r in run_ids], "return")
    return {name: [np.array(returns[r], dtype=float) for r in run_ids] for name, run_ids in groups.items()}


def _last_eval(store: RunStore, run_id: str) -> float:
    evals = [row["mean_return"] for row in store.evals(run_id) if row["mean_return"] is not None]
    if not evals:
        raise CompareError(f"RUN_ID {run_id}: no evaluation recorded; --metric eval needs one per run "
                           "(train.eval_every)")
    return float(evals[-1])


POLICY_METRICS = {"final-eval": "final", "best-eval": "best"}  # metric -> the policy its final evaluation scored


def _final_evaluation(store: RunStore, run_id: str, metric: str) -> float:
    """The mean return of the run's final evaluation of its final or its best policy."""
    row = store.final_evals(run_id).get(POLICY_METRICS[metric])
    if row is None or row["mean_return"] is None:
        raise CompareError(f"RUN_ID {run_id}: no final evaluation of its {POLICY_METRICS[metric]} policy; --metric "
                           f"{metric} needs runs that finished with train.final_eval_episodes > 0")
    return float(row["mean_return"])


def _final_distance(run_id: str, distances: list[float | None], episodes: int) -> float:
    """The mean of the run's ``distances`` over its last FINAL_EPISODES episodes, its curve cut to ``episodes``."""
    distances = distances[:episodes]
    if any(d is None for d in distances):
        raise CompareError(f"RUN_ID {run_id}: no distance recorded; --metric distance needs an env that "
                           "reports its body's position (BipedalWalker, MuJoCo's locomotion envs)")
    return float(np.mean(distances[-FINAL_EPISODES:]))


def compare_groups(
    store: RunStore,
    groups: dict[str, list[str]],
    baseline: str | None = None,
    *,
    metric: str = "final",
    options: Options = Options(),
    notes: Iterable[str] = (),
    baseline_option: str = "--baseline",
) -> Comparison:
    """Compare named groups of runs (configuration name -> run ids); ``baseline`` names one
    (see :func:`choose_baseline`). ``metric`` (one of METRICS) comes first, beside the
    training metrics final and AUC; ``options`` say how the rows are judged (app.verdicts). Raises CompareError for unknown runs, empty groups, a run
    shorter than FINAL_EPISODES episodes, a run without an evaluation under ``metric="eval"``
    or an unknown baseline."""
    if metric not in METRICS:
        raise CompareError(f"--metric: {metric!r} is not one of {', '.join(METRICS)}")
    if not groups:
        raise CompareError("RUN_ID: give at least one run")
    empty = [name for name, run_ids in groups.items() if not run_ids]
    if empty:
        raise CompareError(f"configuration {empty[0]!r} has no runs")
    by_precision, precision_notes = split_by_precision(store, groups, baseline)
    groups = {name: next(iter(split.values())) for name, split in by_precision.items()}
    precisions = {name: next(iter(split)) for name, split in by_precision.items()}
    configs: dict[str, list[RunConfig]] = {}
    for name, run_ids in groups.items():
        if len(set(run_ids)) < len(run_ids):
            raise CompareError(f"configuration {name!r} lists a run twice; each run counts once")
        configs[name] = [_run_config(store, r) for r in run_ids]
    raw = _curves(store, groups)
    for name, run_ids in groups.items():
        for run_id, curve in zip(run_ids, raw[name]):
            if len(curve) < FINAL_EPISODES:
                raise CompareError(f"RUN_ID {run_id}: {len(curve)} episodes; compare needs at least "
                                   f"{FINAL_EPISODES} per run (the final return is the mean of the last {FINAL_EPISODES})")
    names = list(groups)
    uniform = [n for n in names if all(c.buffer.strategy.kind == strategies.DEFAULT_KIND for c in configs[n])]
    chosen = choose_baseline(names, uniform, baseline, baseline_option)

    episodes = min(len(c) for curves in raw.values() for c in curves)
    curves = {name: np.stack([c[:episodes] for c in raw[name]]) for name in names}
    metrics = (metric, *(m for m in TRAINING_METRICS if m != metric))
    values = {"final": {name: stats.final_return(c, FINAL_EPISODES) for name, c in curves.items()},
              "auc": {name: stats.auc_return(c) for name, c in curves.items()}}
    if metric == "eval":
        values["eval"] = {name: np.array([_last_eval(store, r) for r in groups[name]]) for name in names}
    if metric in POLICY_METRICS:
        values[metric] = {name: np.array([_final_evaluation(store, r, metric) for r in groups[name]]) for name in names}
    if metric == "distance":
        distances = store.episode_columns([r for name in names for r in groups[name]], "distance")
        values["distance"] = {name: np.array([_final_distance(r, distances[r], episodes) for r in groups[name]])
                              for name in names}
    seeds = {name: [c.train.seed for c in configs[name]] for name in names}
    judged = judge({m: values[m] for m in metrics}, seeds, chosen, options)
    rows = tuple(
        ConfigurationRow(
            name=name, run_ids=tuple(groups[name]), episodes=episodes,
            estimates={m: estimate(values[m][name], options.seed, options.resamples) for m in metrics},
            against={m: judged.against[m][name] for m in metrics}, precision=precisions[name],
            seeds=tuple(seeds[name]),
        )
        for name in names
    )
    return Comparison(
        rows=rows, baseline=chosen, episodes=episodes, seed=options.seed, resamples=options.resamples,
        env_ids=tuple(dict.fromkeys(c.env.id for cs in configs.values() for c in cs)),
        curves=curves, metrics=metrics, notes=(*notes, *precision_notes, *_notes(store, groups, raw, episodes)),
        options=options, families=judged.families,
    )


def _notes(store: RunStore, groups: dict[str, list[str]], raw: dict[str, list[np.ndarray]], episodes: int):
    lengths = {len(c) for curves in raw.values() for c in curves}
    if len(lengths) > 1:
        yield f"curves cut to {episodes} episodes, the shortest run's length (runs have {min(lengths)}-{max(lengths)})"
        stopped = [r for ids in groups.values() for r in ids if (store.get_run(r).message or "").startswith(STOPPED_EARLY)]
        if stopped:
            yield (f"{len(stopped)} runs stopped early (train.stop_at_return) and cut the curves: compare their "
                   "policies with --metric final-eval or best-eval")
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

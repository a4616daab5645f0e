"""``tune --confirm``: the best trial trained again on fresh seeds, beside the base and any
``--against`` presets, and compared with them paired by seed.

The best trial's value is the maximum over the study's trials, so it is biased upwards; a
second look on seeds the search never used is not. The confirmation is an ordinary sweep in
the store (``sweeps``, ``sweep --resume``, ``compare`` and the dashboard all see it): one
configuration per contender, the same fresh seeds for each, with the study's budget and
overrides. Asking for the same confirmation again continues that sweep, or only reports it
where it has finished.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from app.compare import CompareError, Comparison, VersusBaseline, compare_groups
from app.store import RunStore, StoreError
from app.sweeps.records import SweepRecords
from app.tuning.records import StudyRecords, StudyRow
from app.tuning.report import best_trial
from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import Configuration, GridError, Trial, base_data
from ddpg.configuration.models import RunConfig, stored_config
from ddpg.configuration.presets import describe_errors
from ddpg.configuration.spaces import space_from_json

DEFAULT_SEEDS = 10
BEST = "best"


@dataclass(frozen=True)
class Confirmation:
    study: StudyRow
    best_trial: int
    seeds: list[int]
    contenders: list[Configuration]  # the best first
    notes: list[str]

    @property
    def grid(self) -> str:
        return f"confirm {self.study.study_id}"

    def grid_json(self) -> str:
        """What identifies this confirmation among the store's sweeps."""
        return json.dumps({"confirm": self.study.study_id, "best_trial": self.best_trial, "seeds": self.seeds,
                           "contenders": [c.name for c in self.contenders]}, sort_keys=True)

    def trials(self) -> list[Trial]:
        """Contender-major, every contender on every seed."""
        out = []
        for contender in self.contenders:
            for seed in self.seeds:
                config = contender.config.model_copy(deep=True)
                config.train.seed = seed
                out.append(Trial(len(out), contender.name, seed, config))
        return out


def fresh_seeds(study: StudyRow, n: int) -> list[int]:
    """The first ``n`` seeds after those every trial trained (0 .. K-1)."""
    searched = space_from_json(study.space_json).seeds
    return list(range(searched, searched + n))


def _same_training(a: RunConfig, b: RunConfig) -> bool:
    """The same configuration, whatever the two descriptions and seeds."""
    dumps = [c.model_dump(exclude={"description"}) for c in (a, b)]
    for dump in dumps:
        dump["train"]["seed"] = 0
    return dumps[0] == dumps[1]


def plan_confirmation(store: RunStore, study_id: str, seeds: int, against: list[str]) -> Confirmation:
    """StoreError for an unknown study or one without a complete trial; CompareError naming
    ``--against`` for a preset that cannot be read or does not fit the study."""
    records = StudyRecords(store)
    study = records.get(study_id)
    best = best_trial(records.trials(study_id))
    if best is None:
        raise StoreError(f"study {study_id} has no complete trial to confirm")
    space = space_from_json(study.space_json)
    base, overrides = json.loads(study.base_json), json.loads(study.overrides_json)
    best_config = stored_config(store.get_run(best.run_ids[0]).config_json)
    best_config.description = f"study {study_id} trial {best.trial}, confirmed on fresh seeds"
    contenders = [Configuration(BEST, best_config)]
    notes = []
    base_name = Path(space.base).stem if space.base else "defaults"
    base_config = build_config(base, *overrides, description=f"study {study_id}'s base, {base_name}")
    if _same_training(base_config, best_config):
        notes.append(f"the best trial ({best.trial}) trains the base's own setting: no base to set against it")
    else:
        contenders.append(Configuration(base_name, base_config))
    for name in against:
        contenders.append(Configuration(name, _against_config(name, space.set, overrides, best_config)))
    if len({c.name for c in contenders}) < len(contenders):
        raise CompareError(f"--against: {BEST!r} and the base ({base_name}) are the study's own contenders, and "
                           "each preset counts once")
    if len(contenders) < 2:
        raise CompareError("--against: nothing to confirm the best trial against; name a preset "
                           "(say --against pendulum-uniform)")
    return Confirmation(study, best.trial, fresh_seeds(study, seeds), contenders, notes)


def _against_config(name: str, fixed: dict[str, Any], overrides: list[dict[str, Any]],
                    best: RunConfig) -> RunConfig:
    """The preset with the study's ``[set]`` and overrides, so it trains on the best's budget."""
    try:
        config = build_config(base_data(name, fixed, "--against"), *overrides, description=f"{name}, beside a study")
    except GridError as exc:
        raise CompareError(str(exc)) from None
    except ValidationError as exc:
        raise CompareError(*(f"--against {name}: {line}" for line in describe_errors(exc))) from None
    if config.env.id != best.env.id:
        raise CompareError(f"--against {name}: trains {config.env.id}, the study {best.env.id}; "
                           "a confirmation compares on one environment")
    return config


def confirmation_sweep(store: RunStore, confirmation: Confirmation) -> str:
    """The sweep of this confirmation: the one asked for before, or a new one."""
    records = SweepRecords(store)  # creates the sweep tables in a store that has none yet
    found = store.db.execute("SELECT sweep_id FROM sweeps WHERE grid = ? AND grid_json = ? ORDER BY created_at",
                             (confirmation.grid, confirmation.grid_json())).fetchone()
    if found is not None:
        return found[0]
    return records.create(confirmation.grid, confirmation.grid_json(), confirmation.trials())


def compare_confirmation(store: RunStore, sweep_id: str, metric: str) -> Comparison:
    """Every contender set against the best, paired by seed; Holm across the contenders.
    CompareError where a contender has no finished run."""
    groups, unfinished = SweepRecords(store).finished_groups(sweep_id)
    if BEST not in groups or len(groups) < 2:
        raise CompareError(f"sweep {sweep_id}: the best and at least one contender need finished runs; "
                           f"`ddpg-tui sweep --resume {sweep_id}` trains them")
    notes = [f"unfinished, left out: {', '.join(unfinished)}"] if unfinished else []
    return compare_groups(store, groups, BEST, metric=metric, notes=notes)


@dataclass(frozen=True)
class Verdict:
    """The best against one contender, turned to read best - contender."""

    contender: str
    design: str
    n_pairs: int
    diff: float
    ci: tuple[float, float]
    p: float
    p_holm: float
    p_best_better: float

    @classmethod
    def of(cls, contender: str, versus: VersusBaseline) -> "Verdict":
        low, high = versus.diff_ci
        return cls(contender, versus.design, versus.n_pairs, -versus.diff_mean, (-high, -low), versus.p,
                   versus.p_holm, 1.0 - versus.p_improvement)

    def record(self) -> dict[str, Any]:
        return {"contender": self.contender, "design": self.design, "n_pairs": self.n_pairs, "diff": self.diff,
                "ci_low": self.ci[0], "ci_high": self.ci[1], "p": self.p, "p_holm": self.p_holm,
                "p_best_better": self.p_best_better}

    def line(self, alpha: float = 0.05) -> str:
        """The numbers, then what they say at ``alpha`` by the Holm-adjusted test."""
        if self.p_holm < alpha:
            word = "better than" if self.diff > 0 else "worse than"
        else:
            word = f"no difference detected (Holm-adjusted p >= {alpha:g}) from"
        pairs = f"paired over {self.n_pairs} seeds" if self.design == "paired" else "independent samples"
        return (f"best - {self.contender}: {self.diff:+,.1f} (95% CI {self.ci[0]:+,.1f} .. {self.ci[1]:+,.1f}), "
                f"{pairs}, p = {self.p:.3g}, Holm-adjusted p = {self.p_holm:.3g}, P(best better) = "
                f"{self.p_best_better:.2f}: {word} {self.contender}")


def verdicts(comparison: Comparison) -> list[Verdict]:
    return [Verdict.of(row.name, row.against[comparison.metric]) for row in comparison.rows
            if row.name != comparison.baseline]

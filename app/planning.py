"""``compare --plan EFFECT``: how many seeds a study needs, read from a pilot.

For each paired comparison of the pilot, the paired t test's sample size to detect a true
difference of EFFECT (return units, or a share of the baseline's mean) with 80% power at
0.05 / k, k the size of the comparison's Holm family (Holm's strictest step, so the plan holds
whichever rank the comparison takes), from the pilot's observed spread of per-seed
differences; and the block of fresh seeds that would bring the study there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rich import box
from rich.table import Table

from app import inference
from app.compare import Comparison
from app.compare_report import METRIC_LABELS, decimals_for, format_return


@dataclass(frozen=True)
class PlanRow:
    configuration: str
    metric: str
    design: str
    n_pairs: int
    sd: float  # of the pilot's per-seed differences
    effect: float  # in the metric's units
    family_size: int
    alpha: float  # the level each test is planned at: 0.05 / family_size
    seeds_needed: int | None  # None where the pilot gives no spread to plan from, or is not paired
    seeds_to_add: int | None

    def record(self, first_fresh_seed: int) -> dict[str, Any]:
        block = (None if not self.seeds_to_add else [first_fresh_seed, first_fresh_seed + self.seeds_to_add - 1])
        return {"configuration": self.configuration, "metric": self.metric, "design": self.design,
                "n_pairs": self.n_pairs, "sd_differences": self.sd, "effect": self.effect,
                "family_size": self.family_size, "alpha": self.alpha, "power": inference.POWER,
                "test": "paired-t", "seeds_needed": self.seeds_needed, "seeds_to_add": self.seeds_to_add,
                "fresh_seed_block": block}


@dataclass(frozen=True)
class Plan:
    rows: tuple[PlanRow, ...]
    effect: tuple[float, bool]  # as given: (amount, relative to the baseline's mean)
    first_fresh_seed: int  # one past the largest seed the pilot used

    @property
    def seeds_to_add(self) -> int | None:
        """The block that brings every planned comparison to its size."""
        wanted = [r.seeds_to_add for r in self.rows if r.seeds_to_add is not None]
        return max(wanted) if wanted else None


def plan(comparison: Comparison, effect: tuple[float, bool]) -> Plan:
    amount, relative = effect
    rows = []
    for row in comparison.rows:
        for metric in comparison.metrics:
            v = row.against[metric]
            if v is None:
                continue
            baseline_mean = next(r for r in comparison.rows if r.name == comparison.baseline).estimates[metric].mean
            size = amount * abs(baseline_mean) if relative else amount
            sd = v.spread[0] if v.design == "paired" else math.nan
            needed = None
            if v.design == "paired" and v.n_pairs >= 2 and math.isfinite(sd) and sd > 0:
                needed = inference.seeds_needed(size, sd, family_size=v.family_size)
            rows.append(PlanRow(row.name, metric, v.design, v.n_pairs, sd, size, v.family_size,
                                inference.ALPHA / max(v.family_size, 1), needed,
                                None if needed is None else max(0, needed - v.n_pairs)))
    first_fresh = max((s for r in comparison.rows for s in r.seeds), default=-1) + 1
    return Plan(tuple(rows), effect, first_fresh)


def render_plan(p: Plan, comparison: Comparison, grid: str | None = None) -> Table:
    decimals = decimals_for(comparison)
    amount, relative = p.effect
    said = f"{amount * 100:g}% of the baseline's mean" if relative else f"{amount:g}"
    block = p.seeds_to_add
    if block:
        seeds = f"seeds {p.first_fresh_seed}-{p.first_fresh_seed + block - 1}"
        footer = (f"To reach every row's size, add {seeds}: ddpg-tui sweep {grid} --seeds {block} "
                  f"--seed-start {p.first_fresh_seed}" if grid else
                  f"To reach every row's size, add {seeds} for every configuration")
    elif block == 0:
        footer = "The pilot already has the seeds every row needs."
    else:
        footer = "No row could be planned: the pilot has no paired comparison with a spread."
    table = Table(
        title=f"Seeds to detect a difference of {said} · paired t test, 80% power, "
              f"two-sided at 0.05 / family size (Holm's strictest step)",
        caption=f"sd: of the pilot's per-seed differences. {footer}.",
        title_justify="left", caption_justify="left", box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
    )
    for header in ("configuration", "metric", "pilot pairs", "sd", "effect", "family", "α", "seeds needed", "to add"):
        table.add_column(header, justify="left" if header == "configuration" else "right")
    for r in p.rows:
        needed = "–" if r.seeds_needed is None else f"{r.seeds_needed:,}"
        add = "–" if r.seeds_to_add is None else f"{r.seeds_to_add:,}"
        pairs = str(r.n_pairs) if r.design == "paired" else "indep."
        table.add_row(r.configuration, METRIC_LABELS[r.metric], pairs, format_return(r.sd, decimals),
                      format_return(r.effect, decimals), str(r.family_size), f"{r.alpha:.3g}", needed, add)
    return table

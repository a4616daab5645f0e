"""What a trial is worth: its value once its runs have finished, and the curve it reports to
the pruner while they train.

The value is the IQM over the trial's runs (one per seed) of the metric, ``final``, ``auc`` or
``eval``, with its 95% BCa bootstrap interval (from 10 seeds on; none below), exactly as
``ddpg-tui compare`` computes them for a configuration of those runs
(``app.compare.compare_groups``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from app import stats
from app.compare import CompareError, Estimate, compare_groups
from app.store import RunStore
from app.verdicts import Options


def trial_value(store: RunStore, run_ids: Iterable[str], metric: str, seed: int = 0) -> Estimate:
    """The metric over the runs, as ``compare`` summarises one configuration: ``.iqm`` is the
    trial's value, ``.iqm_ci`` its interval (nan below 10 runs). CompareError where compare
    would refuse the runs (fewer than 10 episodes, no evaluation for ``eval``, runs of
    different product precision)."""
    comparison = compare_groups(store, {"trial": list(run_ids)}, metric=metric, options=Options(seed=seed))
    if len(comparison.rows) != 1:
        raise CompareError("the trial's runs trained with different product precisions; compare refuses to pool them")
    return comparison.rows[0].estimates[metric]


class SeedMeanCurve:
    """What a trial reports to its pruner: at episode e, the mean over its seeds of each run's
    rolling mean return (``stats.ROLLING_WINDOW`` episodes) at e, once every seed has reached
    e, so every trial's value at e stands for the same seeds. ``reported``: the last episode
    already reported (a resumed trial's)."""

    def __init__(self, seeds: int, reported: int = 0):
        self.returns: dict[int, list[float]] = {seed: [] for seed in range(seeds)}
        self.reported = reported

    def restart(self, seed: int, returns: Iterable[float]) -> None:
        """The seed's run (re)starts after these episodes (its stored ones, for a resumed run)."""
        self.returns[seed] = list(returns)

    def add(self, seed: int, episode_return: float) -> list[tuple[int, float]]:
        """Record the seed's next episode; returns the (episode, value) pairs now due."""
        self.returns[seed].append(episode_return)
        reached = min(len(r) for r in self.returns.values())
        due = [(e, float(np.mean([stats.rolling_mean(r[:e])[-1] for r in self.returns.values()])))
               for e in range(self.reported + 1, reached + 1)]
        self.reported = max(self.reported, reached)
        return due

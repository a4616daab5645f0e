"""A sweep followed while another process runs it: its trials' states, their episode returns
and each configuration's band, re-read only where the store changed.

A poll costs one ``PRAGMA data_version`` while nothing was written; otherwise one small query
for every trial's state, then the new episode rows of the trials that moved (a few indexed
rows each: the trials training now), so a 300-trial sweep stays cheap to follow every second.
"""

from __future__ import annotations

import math
import sqlite3
from dataclasses import dataclass, field

from app.sweeps.curves import SeedBand, seed_band
from app.sweeps.read_only_store import Budget, ReadOnlyStore, TrialState
from app.sweeps.records import SweepRow, TrialRow

BULK_READ = 16  # more trials moved than this (the first poll, say): read their returns in one query


@dataclass
class Changes:
    sweep: bool = False  # the sweep's own row (status, message)
    trials: set[int] = field(default_factory=set)  # trials whose state changed
    configurations: set[str] = field(default_factory=set)  # configurations whose curves changed

    def __bool__(self) -> bool:
        return self.sweep or bool(self.trials) or bool(self.configurations)


class SweepFeed:
    def __init__(self, reader: ReadOnlyStore, sweep_id: str):
        """Raises StoreError for an unknown sweep."""
        self.reader, self.sweep_id = reader, sweep_id
        self.sweep: SweepRow = reader.get(sweep_id)
        self.trials: dict[int, TrialRow] = {t.trial: t for t in reader.trials(sweep_id)}
        self.budgets = {i: Budget.of(t.config_json) for i, t in self.trials.items()}
        self.configurations: dict[str, list[int]] = {}
        for i, t in self.trials.items():
            self.configurations.setdefault(t.configuration, []).append(i)
        self.states: dict[int, TrialState] = {}
        self.returns: dict[int, list[float]] = {i: [] for i in self.trials}
        self.bands: dict[str, SeedBand] = {name: seed_band([]) for name in self.configurations}
        self.version = 0  # bumped whenever a band changes, so a chart redraws only then

    def progress(self, trial: int) -> float:
        state = self.states.get(trial)
        return self.budgets[trial].fraction(state.episodes, state.steps) if state else 0.0

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for state in self.states.values():
            out[state.status] = out.get(state.status, 0) + 1
        return out

    def poll(self) -> Changes:
        changes = Changes()
        if not self.reader.changed():
            return changes
        try:
            with self.reader.snapshot():
                sweep = self.reader.get(self.sweep_id)
                moved = [s for s in self.reader.states(self.sweep_id) if s != self.states.get(s.trial)]
                bulk = self.reader.all_returns(self.sweep_id) if len(moved) > BULK_READ else None
                fresh = {s.trial: self._read_returns(s, bulk) for s in moved}
        except sqlite3.Error:
            self.reader.forget()
            raise
        changes.sweep, self.sweep = sweep != self.sweep, sweep
        for state in moved:
            self.states[state.trial] = state
            changes.trials.add(state.trial)
            if fresh[state.trial] != self.returns[state.trial]:
                self.returns[state.trial] = fresh[state.trial]
                changes.configurations.add(self.trials[state.trial].configuration)
        for name in changes.configurations:
            self.bands[name] = seed_band([self.returns[i] for i in self.configurations[name]])
        self.version += bool(changes.configurations)
        return changes

    def _read_returns(self, state: TrialState, bulk: dict[str, list[float]] | None) -> list[float]:
        run_id = self.trials[state.trial].run_id
        if bulk is not None:
            return bulk.get(run_id, [])
        known = self.returns[state.trial][:state.episodes]  # fewer episodes: a resume rewound it
        # Read the last known episode again: if its return changed, the trial was rewound to a
        # checkpoint and replayed past it since the last poll, so read the trial afresh.
        overlap = 1 if known else 0
        rows = self.reader.returns(run_id, len(known) - overlap, state.episodes)
        if overlap and not (rows and _same(rows[0], known[-1])):
            return self.reader.returns(run_id, 0, state.episodes)
        return known + rows[overlap:]


def _same(a: float | None, b: float | None) -> bool:
    return a == b or (a is not None and b is not None and math.isnan(a) and math.isnan(b))

"""Experiment grids: a base preset, axes whose Cartesian product gives the configurations,
and a number of seeds. A grid is a TOML file, shipped ones in ``presets/grids/``::

    description = "..."
    base = "pendulum-uniform"          # a preset name or path
    seeds = 30                         # trials per configuration: seeds seed_start .. seed_start+seeds-1
    seed_start = 0                     # optional: the first seed (a fresh block for a replication)
    [set]                              # optional: applied to every configuration
    "train.episodes" = 100
    [[axes]]
    field = "buffer.size"              # a dotted RunConfig field; each value replaces it
    values = [10_000, 1_000_000]
    labels = ["sb", "lb"]              # optional; a configuration is named by its labels
    [analysis]                         # optional: how compare judges the sweep, fixed before the data
    baseline = "lb"                    # the configuration the others are set against
    primary_test = "paired-t"          # or "wilcoxon"
    margin = 10.0                      # equivalence margin: a return, or "5%" of the baseline's mean

A configuration's name joins its labels with "-" (``sb-uniform``); a trial is a
configuration and a seed.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ddpg.configuration.builder import assign, build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.nearest import did_you_mean
from ddpg.configuration.presets import PresetError, describe_errors, load_preset, presets_dir, read_toml

MAX_TRIALS = 100_000


class GridError(ValueError):
    """A grid that cannot be found, read or expanded; the message is for the user."""


FIELD_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"  # a dotted RunConfig field


class Axis(BaseModel):
    model_config = ConfigDict(extra="forbid")

    field: str = Field(min_length=1, pattern=FIELD_PATTERN)
    values: list[Any] = Field(min_length=1)
    labels: list[str] | None = None

    @model_validator(mode="after")
    def _labels_fit(self) -> "Axis":
        if self.labels is not None and len(self.labels) != len(self.values):
            raise ValueError(f"{len(self.labels)} labels for {len(self.values)} values")
        if len(set(self.value_labels)) != len(self.values):
            raise ValueError("labels must be distinct")
        return self

    @property
    def value_labels(self) -> list[str]:
        return self.labels if self.labels is not None else [_label(v) for v in self.values]


# The analysis a grid can declare, written once: compare, tune and the CLI's choices read these.
Metric = Literal["final", "auc", "eval", "distance", "final-eval", "best-eval"]
PrimaryTest = Literal["paired-t", "wilcoxon"]
Family = Literal["metric", "all"]
METRICS: tuple[str, ...] = get_args(Metric)
PRIMARY_TESTS: tuple[str, ...] = get_args(PrimaryTest)
FAMILIES: tuple[str, ...] = get_args(Family)
MARGIN_PATTERN = r"^\d+(\.\d+)?%$"  # a share of the baseline's mean, "5%"


def parse_margin(value: float | str) -> tuple[float, bool]:
    """An equivalence margin as (amount, relative): ``10`` is 10 return units, ``"5%"`` is 5%
    of the baseline's mean (relative=True, amount 0.05). ValueError naming the rule otherwise."""
    import re

    if isinstance(value, str):
        text = value.strip()
        if re.match(MARGIN_PATTERN, text):
            amount, relative = float(text[:-1]) / 100, True
        else:
            try:
                amount, relative = float(text), False
            except ValueError:
                raise ValueError(f"{value!r} is neither a number nor a percentage such as 5%") from None
    else:
        amount, relative = float(value), False
    if not amount > 0 or amount == float("inf"):
        raise ValueError(f"{value!r}: the margin must be positive and finite")
    return amount, relative


class Analysis(BaseModel):
    """How ``compare`` judges a sweep, declared with the grid and so fixed before the data."""

    model_config = ConfigDict(extra="forbid")

    baseline: str | None = Field(None, description="the configuration the others are set against")
    metric: Metric = Field("final", description="the primary metric")
    primary_test: PrimaryTest = Field("paired-t", description="the test of paired differences")
    margin: float | str | None = Field(None, description="equivalence margin: a return, or a share such as '5%'")
    family: Family = Field("metric", description="Holm's family: per metric, or every row")

    @field_validator("margin")
    @classmethod
    def _margin_parses(cls, value: float | str | None) -> float | str | None:
        if value is not None:
            parse_margin(value)
        return value


class Grid(BaseModel):
    model_config = ConfigDict(extra="forbid")

    description: str = Field("", max_length=2_000)
    base: str | None = Field(None, description="preset name or path the configurations start from")
    seeds: int = Field(1, ge=1, le=10_000)
    seed_start: int = Field(0, ge=0, le=2**31 - 10_001, description="the first seed; seeds seed_start .. seed_start+seeds-1")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted field = value, for every configuration")
    axes: list[Axis] = Field(default_factory=list)
    analysis: Analysis = Field(default_factory=Analysis)


@dataclass(frozen=True)
class Configuration:
    name: str
    config: RunConfig


@dataclass(frozen=True)
class Trial:
    index: int
    configuration: str
    seed: int
    config: RunConfig


def _label(value: Any) -> str:
    if isinstance(value, dict):
        return "-".join(f"{v}" if k == "kind" else f"{k}{v}" for k, v in value.items())
    return str(value)


def grids_dir() -> Path:
    return presets_dir() / "grids"


def toml_names(folder: Path) -> list[str]:
    """The names of the TOML files shipped in ``folder`` (grids, search spaces)."""
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def toml_path(name_or_path: str, folder: Path) -> Path | None:
    """A shipped file's name (a file in ``folder``) or a TOML path; None where there is no such file."""
    looks_like_path = name_or_path.endswith(".toml") or "/" in name_or_path
    path = Path(name_or_path) if looks_like_path else folder / f"{name_or_path}.toml"
    return path if path.is_file() else None


def grid_names() -> list[str]:
    return toml_names(grids_dir())


def load_shipped_or_path(name_or_path: str, folder: Path, what: str, shipped: str, parse, error: type[Exception]):
    """``parse`` of a TOML file named by a path or by its name in ``folder`` (the shipped
    ones); ``error`` where there is no such file or it cannot be read."""
    path = toml_path(name_or_path, folder)
    if path is None:
        names = toml_names(folder)
        hint = did_you_mean(name_or_path, names) or f" (shipped {shipped}: {', '.join(names) or 'none'})"
        raise error(f"no {what} {name_or_path!r}{hint}")
    try:
        return parse(read_toml(path), where=str(path))
    except PresetError as exc:
        raise error(str(exc)) from None


def load_grid(name_or_path: str) -> Grid:
    """A shipped grid's name or a TOML path -> a validated Grid (GridError otherwise)."""
    return load_shipped_or_path(name_or_path, grids_dir(), "grid", "grids", parse_grid, GridError)


def parse_grid(data: dict[str, Any], where: str = "grid") -> Grid:
    try:
        return Grid.model_validate(data)
    except ValidationError as exc:
        raise GridError(f"{where}: " + "; ".join(describe_errors(exc))) from None


def base_data(base: str | None, fixed: dict[str, Any], where: str = "grid base") -> dict[str, Any]:
    """The base preset's data (none: the defaults) with the ``[set]`` fields assigned; GridError
    naming ``where`` for a preset that cannot be read."""
    try:
        data = load_preset(base) if base else {}
    except PresetError as exc:
        raise GridError(f"{where}: {exc}") from None
    for dotted, value in fixed.items():
        data = assign(data, dotted, value)
    return data


def configurations(grid: Grid, overrides: list[dict[str, Any]] = ()) -> list[Configuration]:
    """Every configuration of the grid, validated; ``overrides`` (``--set``, ``--episodes``)
    come last. Raises GridError naming the configuration and the field."""
    base = base_data(grid.base, grid.set)
    combos = list(itertools.product(*(list(zip(a.value_labels, a.values)) for a in grid.axes)))
    if len(combos) * grid.seeds > MAX_TRIALS:
        raise GridError(f"{len(combos)} configurations x {grid.seeds} seeds is more than {MAX_TRIALS:,} trials")
    out = []
    for combo in combos:
        name = "-".join(label for label, _ in combo) or "base"
        assignments = [(axis.field, value) for axis, (_, value) in zip(grid.axes, combo)]
        try:
            config = build_config(base, *overrides, assignments=assignments,
                                  description=f"{name}: {grid.description}" if grid.description else name)
        except ValidationError as exc:
            raise GridError(f"configuration {name!r}: " + "; ".join(describe_errors(exc))) from None
        out.append(Configuration(name, config))
    return out


def trials(grid: Grid, overrides: list[dict[str, Any]] = (), seeds: int | None = None,
           seed_start: int | None = None) -> list[Trial]:
    """Configurations x seeds (seed_start .. seed_start+seeds-1), configuration-major; each
    trial's config carries its seed. ``seeds`` and ``seed_start`` override the grid's."""
    first = grid.seed_start if seed_start is None else seed_start
    out = []
    for configuration in configurations(grid, overrides):
        for seed in range(first, first + (seeds or grid.seeds)):
            config = configuration.config.model_copy(deep=True)
            config.train.seed = seed
            out.append(Trial(len(out), configuration.name, seed, config))
    return out


def grid_to_json(grid: Grid) -> str:
    return json.dumps(grid.model_dump(), sort_keys=True)

"""Search spaces for ``ddpg-tui tune``: a base preset, fields fixed for every trial, and the
parameters a study searches, each a range or a list of choices. A space is a TOML file,
shipped ones in ``presets/spaces/``::

    description = "softmax temperature on Pendulum"
    base = "pendulum-softmax"          # a preset name or path: every trial starts from it
    seeds = 3                          # runs per trial, seeds 0 .. seeds-1; its value aggregates them
    trials = 40                        # trials a study runs (``--trials``)
    seed = 0                           # seeds the sampler: the same space and seed, the same study
    base_first = true                  # trial 0 trains the base's own values of the searched fields
    [set]                              # optional: fixed for every trial
    "train.steps" = 10_000
    [pruner]                           # optional: the median pruner's patience
    startup_trials = 5                 # complete trials before any trial is pruned
    warmup_episodes = 10               # episodes a trial trains before it may be pruned
    [[params]]
    field = "buffer.strategy.beta"     # a dotted RunConfig field
    low = 0.1                          # a range, low < high (ints: an int range), optional log or step
    high = 100.0
    log = true
    [[params]]
    field = "buffer.strategy.window"
    choices = [25, 50, 100]            # or choices: numbers, strings or booleans

``check_space`` checks a space whole before a study starts: each parameter at both ends of
its range and inside it, and each of its choices, must validate in the base config.
"""

from __future__ import annotations

import json
from decimal import Decimal
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, field_validator, model_validator

from ddpg.configuration.builder import build_config
from ddpg.configuration.grids import FIELD_PATTERN, GridError, Trial, base_data, load_shipped_or_path, toml_names
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import describe_errors, flat_fields, presets_dir


class SpaceError(ValueError):
    """A search space that cannot be found, read or used; ``lines`` name the parameter or
    field and the rule."""

    def __init__(self, *lines: str):
        super().__init__(lines[0] if lines else "")
        self.lines = list(lines)


def overlaps(a: str, b: str) -> bool:
    """Whether setting dotted field ``a`` changes field ``b`` or the other way round."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


class Param(BaseModel):
    """One searched field: a range ``low`` .. ``high`` (both ends included) or ``choices``."""

    model_config = ConfigDict(extra="forbid")

    field: str = Field(min_length=1, pattern=FIELD_PATTERN)
    low: int | float | None = None
    high: int | float | None = None
    log: StrictBool = Field(False, description="sample the range on a log scale")
    step: int | float | None = Field(None, description="sample low, low + step, ... high")
    choices: list[bool | int | float | str] | None = Field(None, min_length=1, max_length=1_000)

    @field_validator("low", "high", "step", mode="before")
    @classmethod
    def _a_number(cls, value: Any) -> Any:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise ValueError(f"must be a number (got {value!r})")
        return value

    @field_validator("choices", mode="before")
    @classmethod
    def _scalars(cls, value: Any) -> Any:
        for choice in value if isinstance(value, list) else ():
            if not isinstance(choice, (bool, int, float, str)):
                raise ValueError(f"a choice is a number, a string or a boolean (got {choice!r})")
        return value

    @model_validator(mode="after")
    def _a_range_or_choices(self) -> "Param":
        ranged = [name for name in ("low", "high", "step") if getattr(self, name) is not None]
        if self.choices is not None:
            if ranged or self.log:
                raise ValueError(f"give either choices or a range, not both ({', '.join(ranged or ['log'])})")
            if len({json.dumps(c) for c in self.choices}) < len(self.choices):
                raise ValueError("choices must be distinct")
            return self
        if self.low is None or self.high is None:
            raise ValueError("give a range (low and high) or choices")
        if self.low >= self.high:
            raise ValueError(f"empty range: low ({self.low}) must be below high ({self.high})")
        if self.log and self.low <= 0:
            raise ValueError(f"log: low must be above 0 (got {self.low})")
        if self.step is not None:
            if self.log:
                raise ValueError("log and step: give one")
            if self.step <= 0:
                raise ValueError(f"step must be above 0 (got {self.step})")
            if not _on_grid(self.high, self.low, self.step):
                raise ValueError(f"high - low ({self.high} - {self.low}) must be a multiple of step ({self.step})")
        return self

    @property
    def kind(self) -> Literal["int", "float", "choice"]:
        if self.choices is not None:
            return "choice"
        ints = all(isinstance(v, int) for v in (self.low, self.high, self.step) if v is not None)
        return "int" if ints else "float"

    def sample_values(self) -> list[Any]:
        """Values a trial may get that together check the field: the choices, or both ends and,
        for a float range, a point inside (not a whole number, so an int field refuses it)."""
        if self.kind == "choice":
            return list(self.choices)
        ends = [self.low, self.high]
        if self.kind == "int":
            return ends
        if self.step is not None:
            return ends + [self.low + self.step]
        for share in (0.382, 0.618):
            span = self.high - self.low
            inside = self.low * (self.high / self.low) ** share if self.log else self.low + span * share
            if not float(inside).is_integer():
                break
        return ends + [inside]

    def contains(self, value: Any) -> bool:
        if self.kind == "choice":
            return json.dumps(value) in {json.dumps(c) for c in self.choices}
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not self.low <= value <= self.high:
            return False
        return self.step is None or _on_grid(value, self.low, self.step)

    def describe(self) -> str:
        """``0.1 .. 100 (log)``, ``10 .. 100 step 10`` or ``one of 0.5, 0.7``."""
        if self.kind == "choice":
            return "one of " + ", ".join(json.dumps(c) for c in self.choices)
        extra = " (log)" if self.log else f" step {self.step}" if self.step is not None else ""
        return f"{self.low} .. {self.high}{extra}"


def _on_grid(value: float, low: float, step: float) -> bool:
    return (Decimal(str(value)) - Decimal(str(low))) % Decimal(str(step)) == 0


PRUNERS = ("median", "none")  # how a study stops a poor trial early: the median rule, or never


class PrunerSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    startup_trials: int = Field(5, ge=0, le=100_000, description="complete trials before any is pruned")
    warmup_episodes: int = Field(10, ge=0, le=100_000_000, description="episodes before a trial may be pruned")


class Space(BaseModel):
    model_config = ConfigDict(extra="forbid")

    description: str = Field("", max_length=2_000)
    base: str | None = Field(None, description="preset name or path every trial starts from")
    seeds: int = Field(3, ge=1, le=1_000, description="runs per trial: seeds 0 .. seeds-1")
    trials: int = Field(20, ge=1, le=100_000, description="trials a study runs")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="seeds the sampler")
    base_first: StrictBool = Field(False, description="trial 0 trains the base's own values of the searched fields")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted field = value, for every trial")
    pruner: PrunerSettings = Field(default_factory=PrunerSettings)
    params: list[Param] = Field(min_length=1, max_length=64)

    @model_validator(mode="after")
    def _each_field_once(self) -> "Space":
        for i, p in enumerate(self.params):
            for j, q in enumerate(self.params[:i]):
                if overlaps(p.field, q.field):
                    raise ValueError(f"params[{i}] {p.field}: params[{j}] searches {q.field} already")
            fixed = next((k for k in self.set if overlaps(k, p.field)), None)
            if fixed is not None:
                raise ValueError(f"params[{i}] {p.field}: [set] fixes {fixed}; a field is searched or set, not both")
        return self


def spaces_dir() -> Path:
    return presets_dir() / "spaces"


def space_names() -> list[str]:
    return toml_names(spaces_dir())


def load_space(name_or_path: str) -> Space:
    """A shipped space's name or a TOML path -> a validated Space (SpaceError otherwise)."""
    return load_shipped_or_path(name_or_path, spaces_dir(), "search space", "spaces", parse_space, SpaceError)


def parse_space(data: dict[str, Any], where: str = "space") -> Space:
    try:
        return Space.model_validate(data)
    except ValidationError as exc:
        params = data.get("params") if isinstance(data.get("params"), list) else []
        raise SpaceError(*(f"{where}: {line}" for line in _named_errors(exc, params))) from None


def _named_errors(exc: ValidationError, params: list[Any]) -> list[str]:
    """``describe_errors``' lines, ``params.2.low: ...`` written ``params[2] buffer.strategy.beta: low: ...``."""
    lines = []
    for err, line in zip(exc.errors(include_url=False), describe_errors(exc)):
        loc = err["loc"]
        if len(loc) >= 2 and loc[0] == "params" and isinstance(loc[1], int):
            entry = params[loc[1]] if loc[1] < len(params) else None
            field = entry.get("field") if isinstance(entry, dict) else None
            rest = line[len(f"params.{loc[1]}"):].removeprefix(".")
            name = f"params[{loc[1]}]" + (f" {field}" if isinstance(field, str) else "")
            line = name + (": " if rest[:1] != ":" else "") + rest
        lines.append(line.removeprefix("(config): "))
    return lines


def space_to_json(space: Space) -> str:
    return json.dumps(space.model_dump(), sort_keys=True)


def space_from_json(text: str) -> Space:
    return Space.model_validate_json(text)


def space_base(space: Space) -> dict[str, Any]:
    """The base preset's data with the space's ``[set]`` fields: what every trial starts from
    (a study keeps it, so a preset edited later does not change a study's later trials)."""
    try:
        return base_data(space.base, space.set, "space base")
    except GridError as exc:
        raise SpaceError(str(exc)) from None


def trial_configs(space: Space, base: dict[str, Any], overrides: list[dict[str, Any]],
                  values: dict[str, Any], name: str) -> list[Trial]:
    """The runs of one trial: ``base`` with the trial's ``values`` of the searched fields, then
    ``overrides`` (``--set``, ``--steps``), once per seed 0 .. seeds-1; ValidationError where
    the config does not validate."""
    description = f"{name}: {space.description}" if space.description else name
    config = build_config(base, *overrides, assignments=values.items(), description=description)
    out = []
    for seed in range(space.seeds):
        run = config.model_copy(deep=True)
        run.train.seed = seed
        out.append(Trial(seed, name, seed, run))
    return out


def base_values(space: Space, base: dict[str, Any], overrides: list[dict[str, Any]]) -> dict[str, Any]:
    """The base config's own value of each searched field (what ``base_first`` trains first)."""
    fields = flat_fields(build_config(base, *overrides, description="base").model_dump(mode="json"))
    return {p.field: fields.get(p.field) for p in space.params}


def check_space(space: Space, base: dict[str, Any], overrides: list[dict[str, Any]]) -> list[RunConfig]:
    """Every trial the space can give must validate: raises SpaceError naming the parameter
    (or ``--set`` field) and the rule. ``overrides`` may not touch a searched field. Returns
    the configs it checked (each parameter at its ends), for the checks of this machine."""
    for key in (k for override in overrides for k in flat_fields(override)):
        for i, p in enumerate(space.params):
            if overlaps(key, p.field):
                raise SpaceError(f"--set {key}: params[{i}] {p.field} is searched; "
                                 "each trial's value comes from the study")
    try:
        build_config(base, *overrides, description="base")
    except ValidationError as exc:
        raise SpaceError(*(f"the base with [set] and --set: {line}" for line in describe_errors(exc))) from None
    first = {p.field: p.sample_values()[0] for p in space.params}
    checked = []
    for i, p in enumerate(space.params):
        for value in p.sample_values():
            try:
                checked.append(build_config(base, *overrides, assignments={**first, p.field: value}.items(), description="check"))
            except ValidationError as exc:
                raise SpaceError(f"params[{i}] {p.field} = {value!r}: " + "; ".join(describe_errors(exc))) from None
    if space.base_first:
        for i, (p, value) in enumerate(zip(space.params, base_values(space, base, overrides).values())):
            if not p.contains(value):
                raise SpaceError(f"base_first: the base's {p.field} = {value!r} is not in params[{i}] ({p.describe()})")
    return checked

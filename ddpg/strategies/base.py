"""StrategyModel: what a replay sampling strategy declares, for the rest of ddpg-tui to derive.

A strategy declares itself once, in its own module, and nothing else names it:

- its parameters, pydantic fields made with ``param`` (default, rule as pydantic bounds, help,
  and the dashboard form's label where the form shows it). ``StrategyModel.parameters()``
  reads them back as ``StrategyParameter``s, and the registry's ``parameters_by_name()``
  gathers them over every strategy: the CLI's ``--NAME`` flags, the form's fields, the
  configuration reference's rows and the grid and space keys ``buffer.strategy.NAME`` come
  from them;
- its buffer parts (``buffer_parts``: the keys of its sampler's ``fill()``, each with a label
  and a tone) and its level (``buffer_level``: what its sampler's ``threshold`` is, if it has
  one): the dashboard's buffer chart, the CSV export's ``fill_<part>`` columns and the
  TensorBoard tags come from them;
- what it asks of the agent (``critic_loss``: the loss its critic is trained with) and its
  place in the listings (``listing_order``: the CLI's and the form's kinds, the configuration
  reference, the benchmark).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, get_args

from pydantic import Field

from ddpg.strict_model import ConfigModel, rule_text, type_text

if TYPE_CHECKING:
    from ddpg.buffers.base import Sampler
    from ddpg.buffers.storage import RingStorage

FORM = "form"  # the json_schema_extra key of a parameter's form label
# What a buffer part is to a reader; the dashboard gives each tone its colour.
TONES = ("total", "positive", "negative", "neutral")


def param(default: Any, *, help: str, form: str | None = None, **rule: Any) -> Any:
    """A strategy parameter: its ``default`` (a config may give the kind alone), its ``rule``
    as pydantic's bounds (``gt``, ``ge``, ``lt``, ``le``, ``multiple_of``, ...), its ``help``,
    and ``form``: the dashboard form's label, when the form shows it (the others are set with
    ``--set buffer.strategy.NAME=...``, the CLI's ``--NAME``, a preset or a grid)."""
    return Field(default, description=help, json_schema_extra=None if form is None else {FORM: form}, **rule)


@dataclass(frozen=True)
class StrategyParameter:
    """One parameter as the CLI, the form and the configuration reference show it."""

    name: str  # the field: buffer.strategy.NAME, the flag --NAME (underscores as dashes)
    annotation_text: str  # "float", "int | none"
    default: Any
    rule: str  # "> 0", "≥ 0, ≤ 1"; "" for none (None's being allowed is the annotation's)
    help: str
    form_label: str | None  # the form's label; None: the form does not show it


@dataclass(frozen=True)
class BufferPart:
    """A part of the buffer the sampler's ``fill()`` counts, under the key ``name``."""

    name: str  # the fill key; the CSV column fill_<name>, the TensorBoard tag buffer/fill_<name>
    label: str  # what the chart's legend and title call it
    tone: str  # one of TONES: the chart's colour for it

    def __post_init__(self) -> None:
        if self.tone not in TONES:
            raise ValueError(f"buffer part {self.name!r}: tone {self.tone!r} is not one of {TONES}")


@dataclass(frozen=True)
class BufferLevel:
    """What the sampler's ``threshold`` is, drawn on the buffer chart's right axis."""

    name: str  # the legend's name, "threshold"
    label: str  # the chart title's short name, "t" in "t=-512.3"


DEFAULT_PARTS = (BufferPart("all", "stored", "total"),)
CriticLoss = Literal["mse", "huber"]  # squared TD error; Huber's with kappa = 1


class StrategyModel(ConfigModel):
    """A strategy's parameters are its model's fields, validated here once: samplers trust them.
    A subclass declares

    - ``kind``: ``Literal["name"] = Field("name", description="sampling strategy")``, the tag
      of the config's strategy union;
    - its parameters, each ``name: type = param(default, help=..., form=..., **rule)``;
    - ``bytes_per_slot``: at most what its sampler keeps per slot beside the stored transition
      (the memory check before a run);
    - ``buffer_parts``: the parts its sampler's ``fill()`` counts (default: one, ``all``),
      and ``buffer_level``: what its sampler's ``threshold`` is (default None: it has none);
    - ``make_sampler``: the sampler of a new buffer;
    - ``critic_loss`` if its critic is not trained on the squared TD error (default "mse"):
      "huber" (kappa = 1) where the sampling is derived for it (``lap``). It is the strategy's,
      not a setting: the agent reads ``config.buffer.strategy.critic_loss``;
    - ``listing_order``: its place among the built-in strategies, which the registry lists by
      it, then by kind (default 100: after the ones that give theirs);
    - ``summary()`` if the default (the kind, then each form parameter's value) does not fit,
      and ``short_summary()`` for a narrower one in the runs table (default: the summary).

    ``form_fields`` (form parameter name -> label) is derived from the parameters.
    """

    bytes_per_slot: ClassVar[int] = 0
    buffer_parts: ClassVar[tuple[BufferPart, ...]] = DEFAULT_PARTS
    buffer_level: ClassVar[BufferLevel | None] = None
    critic_loss: ClassVar[CriticLoss] = "mse"
    listing_order: ClassVar[int] = 100
    form_fields: ClassVar[dict[str, str]] = {}

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        if "form_fields" in cls.__dict__:
            raise TypeError(f"{cls.__name__}: give a parameter its form label with param(..., form=LABEL), "
                            "not form_fields")
        parts = cls.buffer_parts
        if not (isinstance(parts, tuple) and parts and all(isinstance(p, BufferPart) for p in parts)):
            raise TypeError(f"{cls.__name__}.buffer_parts must be a non-empty tuple of BufferPart")
        if len({p.name for p in parts}) < len(parts):
            raise TypeError(f"{cls.__name__}.buffer_parts: each part needs a name of its own")
        if not (cls.buffer_level is None or isinstance(cls.buffer_level, BufferLevel)):
            raise TypeError(f"{cls.__name__}.buffer_level must be a BufferLevel or None")
        if cls.critic_loss not in get_args(CriticLoss):
            raise TypeError(f"{cls.__name__}.critic_loss must be one of {get_args(CriticLoss)}, "
                            f"got {cls.critic_loss!r}")
        if type(cls.listing_order) is not int:
            raise TypeError(f"{cls.__name__}.listing_order must be an int")
        for name, field in cls.model_fields.items():
            if name != "kind" and field.is_required():
                raise TypeError(f"{cls.__name__}.{name} needs a default: a config may give the kind alone")
            if name != "kind" and not field.description:
                raise TypeError(f"{cls.__name__}.{name} needs its help: param(..., help=...)")
        cls.form_fields = {p.name: p.form_label for p in cls.parameters() if p.form_label is not None}

    @classmethod
    def parameters(cls) -> tuple[StrategyParameter, ...]:
        """Every field but ``kind``, in declaration order."""
        out = []
        for name, field in cls.model_fields.items():
            if name == "kind":
                continue
            extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
            label = extra.get(FORM)
            out.append(StrategyParameter(name, type_text(field.annotation), field.get_default(call_default_factory=True),
                                         rule_text(field), field.description or "",
                                         label if isinstance(label, str) else None))
        return tuple(out)

    def summary(self) -> str:
        """The one-line label of runs in tables and charts, e.g. ``softmax beta=1``."""
        return " ".join([self.kind, *(f"{name}={getattr(self, name):g}" for name in self.form_fields)])

    def short_summary(self) -> str:
        """The summary where columns are narrow (the runs table), e.g. ``softmax β=1``."""
        return self.summary()

    def make_sampler(self, storage: RingStorage, run_steps: int | None) -> Sampler:
        """The sampler of a new buffer over ``storage``. ``run_steps``: the run's length in env
        steps when known (``RunConfig.step_budget``). Import the sampler's module here, not at
        the top: configs are read where torch need not be loaded."""
        raise NotImplementedError

"""StrategyModel: what a replay sampling strategy declares, for the rest of ddpg-tui to derive."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from ddpg.strict_model import ConfigModel

if TYPE_CHECKING:
    from ddpg.buffers.base import Sampler
    from ddpg.buffers.storage import RingStorage


class StrategyModel(ConfigModel):
    """A strategy's parameters are its model's fields, validated here once: samplers trust them.
    A subclass declares

    - ``kind``: ``Literal["name"] = "name"``, the tag of the config's strategy union;
    - ``bytes_per_slot``: at most what its sampler keeps per slot beside the stored transition
      (the memory check before a run);
    - ``form_fields``: the parameters the dashboard's form shows, field name -> label; the
      field's description is the hint and its default the default shown (the rest go through
      ``--set``);
    - ``make_sampler``: the sampler of a new buffer;
    - ``summary()`` if the default (the kind, then each form field's value) does not fit.
    """

    bytes_per_slot: ClassVar[int] = 0
    form_fields: ClassVar[dict[str, str]] = {}

    def summary(self) -> str:
        """The one-line label of runs in tables and charts, e.g. ``softmax beta=1``."""
        return " ".join([self.kind, *(f"{name}={getattr(self, name):g}" for name in self.form_fields)])

    def make_sampler(self, storage: RingStorage, run_steps: int | None) -> Sampler:
        """The sampler of a new buffer over ``storage``. ``run_steps``: the run's length in env
        steps when known (``RunConfig.step_budget``). Import the sampler's module here, not at
        the top: configs are read where torch need not be loaded."""
        raise NotImplementedError

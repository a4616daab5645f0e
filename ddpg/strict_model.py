"""The base of every configuration model."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ConfigModel(BaseModel):
    """Forbids unknown keys, so a typo in a preset or a ``--set`` fails loudly instead of being
    ignored; NaN and infinities are refused; assignments are validated too."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

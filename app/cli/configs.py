"""Flags, a preset and ``--set`` made into a checked RunConfig, for the commands that train."""

from __future__ import annotations

from pydantic import ValidationError

from app.cli.exits import fail
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import PresetError, describe_errors, field_overrides, parse_set


def flag_overrides(env=None, strategy_params=None, buffer_size=None, episodes=None, steps=None, seed=None,
                   algorithm=None, device=None) -> dict:
    """The flags' layer; ``algorithm`` and ``device`` as their choices (``app.cli.options``) or None."""
    if episodes is not None and steps is not None:
        fail("invalid options", ["--episodes and --steps: give one budget, not both"])
    budget = ("episodes", episodes) if episodes is not None else ("steps", steps) if steps is not None else None
    flags = field_overrides(env=env, algorithm=algorithm.value if algorithm else None, strategy_params=strategy_params,
                            buffer_size=buffer_size, budget=budget, seed=seed)
    if device is not None:
        flags.setdefault("agent", {})["device"] = device.value
    return flags


def resolve_config(preset, strategy, flags: dict, sets: list[str]) -> RunConfig:
    """Preset, then flags, then ``--set``; exits 2 with the field and the rule on bad input."""
    try:
        overrides = [flags, *(parse_set(s) for s in sets)]
        return build_config(preset, *overrides, strategy_kind=strategy.value if strategy else None)
    except PresetError as exc:
        fail("invalid preset", [str(exc)])
    except ValidationError as exc:
        fail("invalid configuration", describe_errors(exc))


def check_preflight(config: RunConfig) -> None:
    """Device, env and memory, as the dashboard checks them before Start; exits 2."""
    from ddpg.run.preflight import PreflightError, preflight

    try:
        preflight(config)
    except PreflightError as exc:
        fail("invalid configuration", exc.lines)

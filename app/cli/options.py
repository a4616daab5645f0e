"""Options that several commands share, defined once, and the choices they offer."""

from __future__ import annotations

import enum
import os
import sys
from pathlib import Path
from typing import Optional, get_args

import typer

from app.cli.exits import fail
from ddpg import strategies
from ddpg.configuration.grids import FAMILIES, METRICS, PRIMARY_TESTS
from ddpg.configuration.models import AgentConfig
from ddpg.configuration.spaces import PRUNERS


def choice_enum(name: str, values, config_field: str | None = None) -> type[enum.Enum]:
    """A Click choice from the tuple of values its home declares; ``config_field``, the field
    it sets, is named when a value is not one of them (``app.cli.words``)."""
    kinds = enum.Enum(name, {value: value for value in values}, type=str)
    kinds.config_field = config_field
    return kinds


def _agent_choices(field: str) -> tuple[str, ...]:
    return get_args(AgentConfig.model_fields[field].annotation)


StrategyKind = choice_enum("StrategyKind", strategies.kinds(), "buffer.strategy.kind")

Algorithm = choice_enum("Algorithm", _agent_choices("algorithm"), "agent.algorithm")
Device = choice_enum("Device", _agent_choices("device"), "agent.device")
SweepBackend = choice_enum("SweepBackend", ("local", "ray"))
CompareMetric = choice_enum("CompareMetric", METRICS)
PrimaryTest = choice_enum("PrimaryTest", PRIMARY_TESTS)
HolmFamily = choice_enum("HolmFamily", FAMILIES)
Pruner = choice_enum("Pruner", PRUNERS)


def choices(kinds: type[enum.Enum]) -> str:
    """A choice option's metavar, as Click writes one: ``[cpu|cuda]``."""
    return "[" + "|".join(k.value for k in kinds) + "]"


def runs_dir_option(value: Optional[Path]) -> Path:
    return value or Path(os.environ.get("DDPG_TUI_RUNS_DIR") or "runs")


RUNS_DIR = typer.Option(None, "--runs-dir", metavar="DIR",
                        help="Run store folder [default: $DDPG_TUI_RUNS_DIR or ./runs].")

JSON = typer.Option(False, "--json", help="Machine-readable output on stdout.")

FAIL_BELOW = typer.Option(None, "--fail-below", metavar="RETURN", help="Exit 3 if the final eval mean is below.")

TENSORBOARD = typer.Option(None, "--tensorboard", metavar="DIR",
                           help="Write TensorBoard event files to DIR/RUN_ID/ instead of the run's own "
                                "folder, RUNS_DIR/RUN_ID/.")

NO_TENSORBOARD = typer.Option(False, "--no-tensorboard", help="Write no TensorBoard event files.")


RAY_ADDRESS = typer.Option(None, "--address", metavar="ADDRESS",
                           help="Ray cluster to join: auto or HOST:PORT [a local Ray].")


def episodes_option(of: str = ""):
    """``--episodes``: the budget of the run, or ``of`` every trial or run of a sweep or study."""
    return typer.Option(None, "--episodes", metavar="N", help=f"Budget of {of}, in episodes." if of else "Budget in episodes.")


def steps_option(of: str = ""):
    return typer.Option(None, "--steps", metavar="N", help=f"Budget of {of}, in env steps." if of else "Budget in env steps.")


def set_option(of: str = ""):
    """``--set``, repeatable: any field of the run, or ``of`` every trial or run."""
    target = f"a field of {of}" if of else "any field"
    return typer.Option([], "--set", metavar="FIELD=VALUE", help=f"Override {target}: dotted.field=value (repeatable).")


def given_options(**options) -> list[str]:
    """The names of the options given (not None, not empty), as ``--seeds, --set``."""
    return [f"--{name.replace('_', '-')}" for name, value in options.items() if value not in (None, [])]


def tensorboard_option(value: Optional[Path], off: bool) -> Path | bool:
    """Where runs write for TensorBoard: True (their folder in the store), DIR, or False.
    Checked before anything is written: exits 2 naming --tensorboard."""
    from app.tensorboard import check_log_dir

    if value is None:
        return not off
    if off:
        fail("invalid options", ["--tensorboard DIR and --no-tensorboard: give one"])
    try:
        check_log_dir(value)
    except ValueError as exc:
        fail("invalid options", [f"--tensorboard {value}: {exc}"])
    return value


def interactive() -> bool:
    """The dashboard needs a terminal on both ends; scripts and CI get the headless path."""
    return sys.stdin.isatty() and sys.stdout.isatty()


def open_store(runs_dir: Optional[Path]):
    from app.store import RunStore, StoreError

    try:
        return RunStore(runs_dir_option(runs_dir), create=False)
    except StoreError as exc:
        fail("no runs", [str(exc)])

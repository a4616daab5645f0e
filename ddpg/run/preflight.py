"""preflight(config): what must hold on this machine before a run starts, checked before anything
is allocated or spawned. The CLI and the dashboard both call it on the config they built."""

from __future__ import annotations

from ddpg.algorithm.device import check_machine
from ddpg.configuration.models import RunConfig
from ddpg.envs.make import check_continuous_env
from ddpg.run.resources import InsufficientMemory, check_buffer_fits


class PreflightError(ValueError):
    """The run cannot start here; ``lines`` say why, one problem a line, for the user."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines


def check_env(env_id: str) -> None:
    """The env is registered here, can be made (its package, box2d or mujoco say, is
    installed) and has bounded continuous actions; raises PreflightError naming env.id."""
    try:
        check_continuous_env(env_id)
    except ValueError as exc:
        raise PreflightError([f"env.id: {exc}"]) from None


def preflight(config: RunConfig) -> None:
    """This machine can train the agent as configured (``ddpg.algorithm.device``: the GPU asked for is there,
    bfloat16 products where asked for), the env can be made (``check_env``), and a full buffer
    fits in the memory free now; raises PreflightError otherwise."""
    try:
        check_machine(config.agent)
    except ValueError as exc:
        raise PreflightError([str(exc)]) from None
    check_env(config.env.id)
    try:
        check_buffer_fits(config)
    except InsufficientMemory as exc:
        raise PreflightError([str(exc)]) from None

"""preflight(config): what must hold on this machine before a run starts, checked before anything
is allocated or spawned. The CLI and the dashboard both call it on the config they built."""

from __future__ import annotations

from ddpg.config import RunConfig
from ddpg.device import check_machine
from ddpg.resources import InsufficientMemory, check_buffer_fits, env_dims


class PreflightError(ValueError):
    """The run cannot start here; ``lines`` say why, one problem a line, for the user."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines


def preflight(config: RunConfig) -> None:
    """This machine can train the agent as configured (``ddpg.device``: the GPU asked for is there,
    bfloat16 products where asked for), the env can be made, and a full buffer fits in the
    memory free now; raises PreflightError otherwise."""
    try:
        check_machine(config.agent)
    except ValueError as exc:
        raise PreflightError([str(exc)]) from None
    try:
        env_dims(config.env.id)
    except Exception as exc:  # missing extras such as box2d, or a broken env
        raise PreflightError([f"env.id: {config.env.id!r} cannot be created here: {exc}"]) from None
    try:
        check_buffer_fits(config)
    except InsufficientMemory as exc:
        raise PreflightError([str(exc)]) from None

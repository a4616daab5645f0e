"""App-wide messages."""

from __future__ import annotations

from textual.message import Message


class RunUpdated(Message):
    """New events of a run were recorded and applied to its history.

    It carries no data (the screen reads the shared ``RunHistory``), so a burst of them
    coalesces into one: a newer one replaces any still queued for the same run.
    """

    def __init__(self, run_id: str) -> None:
        super().__init__()
        self.run_id = run_id

    def can_replace(self, message: Message) -> bool:
        return isinstance(message, RunUpdated) and message.run_id == self.run_id


class RunEnded(Message):
    """A run's Finished event arrived (finished, interrupted, or failed with a message)."""

    def __init__(self, run_id: str, status: str, message: str | None) -> None:
        super().__init__()
        self.run_id = run_id
        self.status = status
        self.message = message

"""The one error a sweep's input checks raise, from the CLI down to the Ray backend."""

from __future__ import annotations


class SweepError(ValueError):
    """Bad sweep input; ``lines`` name the option or field and the rule."""

    def __init__(self, *lines: str):
        super().__init__(lines[0] if lines else "")
        self.lines = list(lines)

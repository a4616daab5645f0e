"""Output whose reader may go away (``| head``): a closed pipe stops the run as an interrupt
instead of failing it."""

from __future__ import annotations

import os
import sys

from app.signals import StopRequest

OUTPUT_CLOSED_NOTICE = "ddpg-tui: the output was closed: stopping after this episode, checkpointing…"


class GuardedOutput:
    """A stream whose reader may go away (``| head``): a closed pipe stops the run as an
    interrupt (``StopRequest.close_output``) instead of failing it, and what is written after
    goes to /dev/null, so neither the summary nor Python's flush at exit fails again."""

    def __init__(self, stream, stop: StopRequest):
        self.stream, self.stop = stream, stop

    def __getattr__(self, name):  # isatty, encoding, ... for Rich
        return getattr(self.stream, name)

    def write(self, text: str) -> None:
        self._guarded(self.stream.write, text)

    def flush(self) -> None:
        self._guarded(self.stream.flush)

    def _guarded(self, action, *args) -> None:
        try:
            action(*args)
        except BrokenPipeError:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self.stream.fileno())
            os.close(devnull)
            if not self.stop.output_closed:
                tell_now(OUTPUT_CLOSED_NOTICE)
            self.stop.close_output()


def tell_now(text: str) -> None:
    """A line on stderr from a signal handler: unbuffered, as the handler may interrupt a
    buffered write to stderr (which would raise a reentrant-call error)."""
    lead = "\n" if os.isatty(2) else ""  # below the progress bar's line on a terminal
    try:
        os.write(2, (lead + text + "\n").encode(sys.stderr.encoding or "utf-8", "replace"))
    except OSError:
        pass

"""Graceful stop on Ctrl-C or SIGTERM: the first asks training to stop at the end of the
running episode; the second aborts at once (KeyboardInterrupt). A reader of the output that
went away (a closed pipe) asks for the same graceful stop."""

from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Callable, Iterator

OUTPUT_CLOSED = "output closed"  # the status of a run stopped because its output's reader went away


class StopRequest:
    """Whether training should stop at the next episode's end. ``on_first`` and ``on_second``
    tell the user what a first and a second signal do; they run inside the signal handler."""

    def __init__(self, on_first: Callable[[], None] | None = None,
                 on_second: Callable[[], None] | None = None) -> None:
        self.requested = self.signalled = self.output_closed = False
        self.on_first, self.on_second = on_first, on_second

    def __call__(self) -> bool:
        return self.requested

    def close_output(self) -> None:
        self.requested = self.output_closed = True

    def _handle(self, signum, frame) -> None:
        if self.signalled:
            if self.on_second:
                self.on_second()
            raise KeyboardInterrupt
        self.requested = self.signalled = True
        if self.on_first:
            self.on_first()


@contextmanager
def graceful_stop(stop: StopRequest | None = None) -> Iterator[StopRequest]:
    stop = stop or StopRequest()
    previous = {s: signal.signal(s, stop._handle) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)

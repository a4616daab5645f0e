"""A study's progress: the best value so far against the trial number, as a step line (it
changes only where a trial beats the best), and each complete trial's value as a point."""

from __future__ import annotations

from app.tui.downsample import envelope
from app.tui.widgets.chart import Chart
from app.tuning.feed import StudyFeed

VALUE_MARKER = "•"


def unzip(points: list[tuple[int, float]]) -> tuple[list[int], list[float]]:
    return [x for x, _ in points], [y for _, y in points]


def steps(x: list[float], y: list[float]) -> tuple[list[float], list[float]]:
    """A step line through the points: level until the next x, then up (or down) to its y."""
    if not x:
        return [], []
    sx, sy = [x[0]], [y[0]]
    for xi, yi in zip(x[1:], y[1:]):
        sx += [xi, xi]
        sy += [sy[-1], yi]
    return sx, sy


def trial_ticks(first: int, last: int, most: int = 6) -> list[int]:
    """Whole trial numbers from first to last, at most ``most`` of them, evenly spread."""
    span = max(last - first, 1)
    every = max(1, -(-span // (most - 1)))  # ceiling
    return list(range(first, last + 1, every))


class StudyChart(Chart):
    def __init__(self, **kw):
        super().__init__("best value so far · • each complete trial's value", **kw)
        self.drawn: dict[str, tuple[list, list]] = {}  # role -> (x, y) as the feed gave them (tests read it)

    @property
    def feed(self) -> StudyFeed | None:
        return self.source

    def data_version(self):
        return None if self.feed is None else self.feed.version

    def draw(self, plt, buckets: int) -> None:
        self.drawn = {"value": unzip(self.feed.values()), "best": unzip(self.feed.best_so_far())}
        self.line(*steps(*self.drawn["best"]), "eval", "best so far")
        self.dots(*envelope(*self.drawn["value"], buckets), "raw", "trial's value", marker=VALUE_MARKER)
        if self.drawn["best"][0]:
            plt.xticks(trial_ticks(self.drawn["best"][0][0], self.drawn["best"][0][-1]))
        plt.xlabel("trial")

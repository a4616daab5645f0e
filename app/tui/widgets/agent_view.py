"""An env frame drawn with half-block cells: '▀' in the top pixel's colour on the bottom's."""

from __future__ import annotations

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

HALF_BLOCK = "▀"


def fit_pixels(rgb: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Nearest-neighbour resize into (2*rows, cols) pixels keeping the aspect ratio;
    half-block cells make pixels about square."""
    height, width = rgb.shape[:2]
    scale = min(cols / width, 2 * rows / height)
    out_w, out_h = max(1, int(width * scale)), max(2, int(height * scale) // 2 * 2)
    ys = (np.arange(out_h) * height / out_h).astype(int)
    xs = (np.arange(out_w) * width / out_w).astype(int)
    return rgb[ys][:, xs]


def halfblock_lines(pixels: np.ndarray) -> list[list[Segment]]:
    lines = []
    for top, bottom in zip(pixels[0::2], pixels[1::2]):
        lines.append([
            Segment(HALF_BLOCK, Style(color=Color.from_rgb(*t), bgcolor=Color.from_rgb(*b)))
            for t, b in zip(top.tolist(), bottom.tolist())
        ])
    return lines


class AgentView(Widget):
    DEFAULT_CSS = "AgentView { width: 1fr; height: 1fr; }"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._lines: list[list[Segment]] = []
        self.frames_shown = 0

    def show(self, rgb: np.ndarray) -> None:
        cols, rows = max(self.size.width, 1), max(self.size.height, 1)
        self._lines = halfblock_lines(fit_pixels(rgb, cols, rows))
        self.frames_shown += 1
        self.refresh()

    def render_line(self, y: int) -> Strip:
        if y >= len(self._lines):
            return Strip.blank(self.size.width)
        line = self._lines[y]
        pad = max(0, (self.size.width - len(line)) // 2)
        return Strip([Segment(" " * pad), *line]).crop(0, self.size.width)

"""The help screen (``?``): every key binding, in the sections the app gives it (read from
the screens themselves), and what the charts show."""

from __future__ import annotations

import textwrap

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import Screen
from textual.widgets import Static

from app.stats import ROLLING_WINDOW

# A section: its title and the bindings it lists (Bindings or Textual's tuples).
Sections = list[tuple[str, list]]

CHARTS = [
    ("return", f"every episode's return (dots), their rolling mean over {ROLLING_WINDOW} episodes (line) and the "
               "noise-free evaluations (◆), the best of them (★), whose policy best_policy.pt keeps"),
    ("buffer", "the transitions stored in each buffer part its strategy declares, and its level, if it declares "
               "one (a threshold t), on the right axis"),
    ("losses", "critic loss (left axis) and actor loss (right axis), means over each loss report"),
    ("Q", "mean Q of the training batches; at each evaluation the critic's estimate Q(s, μ(s)) (◆) against the "
          "discounted return actually observed from those states (+)"),
    ("sweep", f"per configuration, the mean over its seeds of each trial's rolling mean over {ROLLING_WINDOW} "
              "episodes (line) and the 95% Student-t interval of that mean (dotted); each episode averages the "
              "trials that have reached it (the legend says how many)"),
    ("study", "the best value so far against the trial number (line), and each complete trial's value, the IQM "
              "over its seeds of the study's metric (•)"),
]
CHARTS_NOTE = "Long runs are drawn with about one point per column (min and max of each column)."
# The help's lines fit an 80-column terminal whole: the screen's border, padding and scrollbar
# take 6 of them.
WIDTH = 74


def binding_rows(bindings) -> list[tuple[str, str]]:
    rows: dict[str, list[str]] = {}
    for item in bindings:
        binding = item if isinstance(item, Binding) else Binding(*item)
        if binding.system:
            continue
        what = binding.tooltip or binding.description or binding.action
        keys = ", ".join(k.strip().replace("question_mark", "?") for k in binding.key.split(","))
        rows.setdefault(what, []).append(keys)
    return [(" / ".join(keys), what) for what, keys in rows.items()]


def _hanging(what: str, indent: int) -> str:
    """``what`` wrapped to end by WIDTH after ``indent`` columns, its later lines indented."""
    return ("\n" + " " * indent).join(textwrap.wrap(what, WIDTH - indent))


def help_text(sections: Sections) -> Text:
    """Keys and charts as one Text, laid out by hand: a Rich table is measured and drawn
    several times per opening, which made the help the slowest key in the app."""
    text = Text()
    text.append("Keys\n", style="bold")
    for section, bindings in sections:
        for i, (key, what) in enumerate(binding_rows(bindings)):
            text.append(f"{section if i == 0 else '':<12}", style="bold")
            text.append(f"{key:<14}", style="bold")
            text.append(_hanging(what, 26) + "\n")
    text.append("\nWhat the charts show\n", style="bold")
    for label, what in CHARTS:
        text.append(f"{label:<9}" + _hanging(what, 9) + "\n")
    text.append("\n".join(textwrap.wrap(CHARTS_NOTE, WIDTH)) + "\n")
    text.append("\nescape closes this help", style="italic")
    return text


class HelpScreen(Screen[None]):
    """A full screen, not a modal: blending a modal's backdrop over four charts made each
    opening far too slow for a key press."""

    BINDINGS = [Binding("escape,q,question_mark,f1", "close", "Close")]

    def __init__(self, sections: Sections):
        super().__init__()
        self.sections = sections

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help"):
            yield Static(help_text(self.sections))

    def action_close(self) -> None:
        self.dismiss(None)

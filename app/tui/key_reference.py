"""The dashboard's keys as a Markdown table for docs/dashboard.md, read from the same bindings
the help screen lists, so the page cannot name a key the app does not bind."""

from __future__ import annotations

START = "<!-- keys: generated from the app's bindings by `python -m app.tui.key_reference`; do not edit -->"
END = "<!-- end of keys -->"
PAGE = "docs/dashboard.md"


def keys_markdown() -> str:
    from app.tui.app import help_sections
    from app.tui.screens.help import binding_rows

    lines = [START, "", "| where | key | what it does |", "| --- | --- | --- |"]
    for section, bindings in help_sections():
        for key, what in binding_rows(bindings):
            keys = ", ".join(f"`{k.strip()}`" for k in key.replace(" / ", ",").split(","))
            lines.append(f"| {section} | {keys} | {what} |")
    return "\n".join([*lines, "", END])


def page_with_keys(page: str) -> str:
    """``page`` with the text between START and END replaced by the current keys."""
    head, rest = page.split(START, 1)
    return head + keys_markdown() + rest.split(END, 1)[1]


if __name__ == "__main__":
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / PAGE
    path.write_text(page_with_keys(path.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"wrote the keys into {path}")

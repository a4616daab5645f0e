"""The docs stay true: the configuration page matches the models, and every link resolves."""

from __future__ import annotations

import re
from pathlib import Path

from ddpg.configuration.models import RunConfig
from ddpg.configuration.reference_page import COMMAND, configuration_markdown

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def test_configuration_page_is_up_to_date():
    page = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert page == configuration_markdown(), f"docs/configuration.md is stale: run `{COMMAND}`"


def _ratio_description() -> str:
    """The stratified ratio's description, as pydantic's JSON schema of the config gives it."""
    models = RunConfig.model_json_schema()["$defs"].values()
    return next(m["properties"]["ratio"]["description"] for m in models if "ratio" in m.get("properties", {}))


def test_generator_reflects_a_field():
    rows = [line for line in configuration_markdown().splitlines() if line.startswith("| `buffer.strategy.ratio` |")]
    assert len(rows) == 1
    assert "≥ 0" in rows[0] and "≤ 1" in rows[0]
    assert _ratio_description() in rows[0]


def _anchors(page: Path) -> set[str]:
    """GitHub's anchors for a page's headings: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    headings = re.findall(r"^#+\s+(.*)$", text, flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_relative_links_resolve():
    broken = []
    for page in PAGES:
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        for target in LINK.findall(text):
            if re.match(r"[a-z][a-z0-9+.-]*:", target):
                continue
            path, _, anchor = target.partition("#")
            linked = (page.parent / path) if path else page
            if not linked.exists() or (anchor and linked.suffix == ".md" and anchor not in _anchors(linked)):
                broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert not broken, broken


def test_the_dashboard_keys_table_is_generated_from_the_app_bindings():
    from app.tui.key_reference import page_with_keys

    page = (ROOT / "docs" / "dashboard.md").read_text(encoding="utf-8")
    assert page == page_with_keys(page), "docs/dashboard.md's keys are stale: run `python -m app.tui.key_reference`"


def test_every_key_the_dashboard_page_names_is_one_the_app_binds():
    """Docs out of step: a key named in the prose (say `r` where the form binds `ctrl+r`)
    must be bound on some screen."""
    from app.tui.app import help_sections

    bound = {key.strip().replace("question_mark", "?") for _, bindings in help_sections()
             for b in bindings for key in (b.key if hasattr(b, "key") else b[0]).split(",")}
    page = (ROOT / "docs" / "dashboard.md").read_text(encoding="utf-8")
    prose = re.sub(r"```.*?```", "", page.split("<!-- keys:")[0] + page.split("<!-- end of keys -->")[1], flags=re.S)
    named = set(re.findall(r"`((?:ctrl|shift)\+\w+|[a-zA-Z?]|f\d{1,2}|escape|enter|space|tab|home|end)`", prose))
    assert named and named <= bound, sorted(named - bound)


def test_the_readme_says_what_make_run_trains():
    from ddpg.configuration.builder import build_config

    run_args = re.search(r"^RUN_ARGS \?= (.*)$", (ROOT / "Makefile").read_text(), flags=re.M).group(1).split()
    preset = run_args[run_args.index("--preset") + 1]
    config = build_config(preset)
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert f"`make run` trains the {preset} preset headless: {config.train.steps:,} steps" in readme
    assert config.env.id in readme and "minutes" in readme

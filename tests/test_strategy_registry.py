"""A new strategy is one module plus one registry line: a test-only toy (tests/toy_strategy.py)
is picked up by the config, make_buffer, the memory check, presets, the form, the dashboard,
the CLI and the bench, with no other edits."""

from __future__ import annotations

import asyncio
import json
import math
import os
import time
from pathlib import Path

import pytest
from conftest import ROOT, TINY, run_cli
from pydantic import ValidationError
from toy_strategy import ToyStrategy

from ddpg import strategies
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import describe_errors
from ddpg.strategies.make_buffer import make_buffer

TESTS = Path(__file__).resolve().parent


@pytest.fixture
def toy():
    strategies.register(ToyStrategy)
    yield ToyStrategy
    strategies.unregister("toy")


@pytest.fixture
def toy_plugin(monkeypatch):
    """Child processes register the toy through the plugin hook."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv(strategies.PLUGINS_ENV, "toy_strategy")


def test_the_config_validates_and_summarizes_a_registered_strategy(toy):
    config = build_config(None, {"buffer": {"strategy": {"kind": "toy", "share": 0.25}}})
    assert isinstance(config.buffer.strategy, ToyStrategy)
    assert config.strategy_summary() == "toy share=0.25"
    assert RunConfig.model_validate_json(config.model_dump_json()) == config
    with pytest.raises(ValidationError) as info:
        build_config(None, {"buffer": {"strategy": {"kind": "toy", "shares": 2}}})
    (line,) = describe_errors(info.value)
    assert line.startswith("buffer.strategy.shares: unknown field for strategy 'toy'") and "'share'" in line


def test_unregistered_it_is_an_unknown_kind_again(toy):
    strategies.unregister("toy")
    try:
        with pytest.raises(ValidationError, match="does not match"):
            build_config(None, {"buffer": {"strategy": {"kind": "toy"}}})
    finally:
        strategies.register(ToyStrategy)


def test_make_buffer_and_the_memory_check_use_its_declaration(toy):
    buf = make_buffer({"kind": "toy", "share": 0.5}, 10, 3, 2, seed=0)
    for i in range(10):
        buf.add([0.0] * 3, [0.0] * 2, float(i), [0.0] * 3, False)
    assert set(buf.sample(64).indices.tolist()) <= set(range(5, 10))
    from ddpg.run.resources import buffer_bytes

    config = build_config(None, {"buffer": {"size": 100, "strategy": {"kind": "toy"}}})
    assert buffer_bytes(config) == 100 * 4 * (2 * 3 + 1 + 2)  # Pendulum, no sampler bytes


def test_a_preset_may_use_it(toy, tmp_path):
    path = tmp_path / "toy.toml"
    path.write_text('[buffer.strategy]\nkind = "toy"\nshare = 0.75\n')
    assert build_config(str(path)).buffer.strategy == ToyStrategy(share=0.75)


def test_the_form_shows_and_validates_its_fields(toy):
    from app.tui.form import strategy_fields, validate, values_from_config

    (field,) = strategy_fields("toy")
    assert (field.name, field.label, field.default) == ("share", "share", "0.5")
    values = values_from_config(RunConfig()).with_(strategy="toy", share="0.25")
    assert validate({}, values).config.buffer.strategy == ToyStrategy(share=0.25)
    result = validate({}, values.with_(share="2"))
    assert set(result.errors) == {"share"} and "buffer.strategy.share" in result.errors["share"][0]


def test_the_configure_screen_offers_it(toy, runs_dir):
    from textual.widgets import Input, Select

    from app.tui.app import make_app

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(100, 40)) as pilot:
            form = app.screen
            assert not form.query_one("#row-share").display
            form.query_one("#strategy", Select).value = "toy"
            await pilot.pause()
            assert form.query_one("#row-share").display
            assert str(form.query_one("#share-default").render()) == "default 0.5"
            form.query_one("#share", Input).value = "0.2"
            await pilot.pause()
            assert form.result.config.buffer.strategy == ToyStrategy(share=0.2)

    asyncio.run(scenario())


@pytest.mark.slow
def test_the_cli_trains_with_it(toy_plugin, runs_dir):
    proc = run_cli("run", "--no-ui", "--json", "--set", "buffer.strategy.kind=toy", "--set", "buffer.strategy.share=0.5",
                   "--steps", "300", *TINY, runs_dir=runs_dir)
    assert proc.returncode == 0, proc.stderr
    listed = run_cli("runs", "--json", runs_dir=runs_dir)
    (row,) = [json.loads(line) for line in listed.stdout.splitlines()]
    assert row["strategy"] == "toy share=0.5" and row["status"] == "finished"
    bad = run_cli("run", "--no-ui", "--strategy", "toy", "--set", "buffer.strategy.share=2", runs_dir=runs_dir)
    assert bad.returncode == 2 and "buffer.strategy.share" in bad.stderr


@pytest.mark.slow
def test_the_bench_measures_it(toy_plugin, tmp_path):
    started = time.perf_counter()
    proc = run_cli("bench", "--env", "Pendulum-v1", "--buffer", "1000", "--strategy", "toy", "--impl", "ddpg-tui",
                   "--warmup", "300", "--skip", "50", "--window", "50", "--prefill", "1000", "--repeats", "1",
                   "--memory-size", "0", "--population", "0", "--big-size", "0", "--runs", "0", "--json",
                   "--out", str(tmp_path / "BENCH.md"),
                   timeout=120)
    elapsed = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr
    (row,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert (row["env"], row["strategy"], row["buffer"], row["impl"]) == ("Pendulum-v1", "toy", 1000, "ddpg-tui")
    assert 50 / elapsed <= row["sps"] < math.inf  # 50 timed steps, within the command's wall time
    report = (tmp_path / "BENCH.md").read_text()
    assert f"| Pendulum-v1 | toy | 1,000 | ddpg-tui | {row['sps']:.1f} |" in report

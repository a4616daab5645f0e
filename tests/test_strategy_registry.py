"""A new strategy is one module: one in ddpg/strategies/ is found by the registry (in its
listing order), and a test-only toy kept outside it (tests/toy_strategy.py), once registered,
is picked up by the config, make_buffer, the memory check, presets, the form, the dashboard,
the CLI and the bench, with no other edits."""

from __future__ import annotations

import asyncio
import importlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Literal

import pytest
from conftest import ROOT, TINY, run_cli
from pydantic import Field, ValidationError
from toy_strategy import ToyStrategy

from ddpg import strategies
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.configuration.presets import describe_errors
from ddpg.strategies.base import StrategyModel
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


BUILT_IN = ("uniform", "softmax", "stratified", "per", "lap")


def test_the_built_in_strategies_are_found_and_listed_in_their_order():
    assert tuple(m.model_fields["kind"].default for m in strategies.builtin_models()) == BUILT_IN
    assert strategies.kinds()[: len(BUILT_IN)] == BUILT_IN
    assert not hasattr(strategies, "BUILTIN")  # no list to keep


NEW_MODULE = """
from typing import Literal

from pydantic import Field

from ddpg.strategies.base import StrategyModel


class ZetaStrategy(StrategyModel):
    kind: Literal["zeta"] = Field("zeta", description="sampling strategy")
    listing_order = 35


STRATEGY = ZetaStrategy
"""


def test_a_module_added_to_the_package_is_found_in_its_place(tmp_path, monkeypatch):
    """A module dropped into the package (here a folder added to its path) is found and put by
    its listing_order; one without STRATEGY is skipped; make_buffer is never imported."""
    (tmp_path / "zeta.py").write_text(NEW_MODULE)
    (tmp_path / "helpers.py").write_text("VALUE = 1\n")
    (tmp_path / "make_buffer.py").write_text("raise AssertionError('make_buffer was imported')\n")
    monkeypatch.setattr(strategies, "__path__", [str(tmp_path), *strategies.__path__])
    for name in ("zeta", "helpers", "make_buffer"):
        monkeypatch.delitem(sys.modules, f"ddpg.strategies.{name}", raising=False)
    importlib.invalidate_caches()
    found = [m.model_fields["kind"].default for m in strategies.builtin_models()]
    assert found == ["uniform", "softmax", "stratified", "per", "zeta", "lap"]
    assert "ddpg.strategies.helpers" in sys.modules and "ddpg.strategies.make_buffer" not in sys.modules


def test_reading_a_config_imports_neither_torch_nor_make_buffer():
    script = ("import sys\n"
              "from ddpg.configuration.models import RunConfig\n"
              "RunConfig.model_validate({'buffer': {'strategy': {'kind': 'lap'}}})\n"
              "print([m for m in ('torch', 'ddpg.strategies.make_buffer') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_strategy_declares_a_known_critic_loss_and_an_int_listing_order():
    with pytest.raises(TypeError, match="critic_loss must be one of"):
        class L1Strategy(StrategyModel):
            kind: Literal["l1"] = Field("l1", description="sampling strategy")
            critic_loss = "l1"
    with pytest.raises(TypeError, match="listing_order must be an int"):
        class LateStrategy(StrategyModel):
            kind: Literal["late"] = Field("late", description="sampling strategy")
            listing_order = 1.5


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

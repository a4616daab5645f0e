"""A strategy declared in one module gets everything else for free: a toy declared here, with a
parameter of its own (``share``), two buffer parts and a level, gets its form field, its
configuration-reference row, its chart series, its CSV columns, training and resuming, and its
CLI flag, with no edit outside this file.

In this process the toy is ``register``ed for the module's tests; a child process (the CLI)
imports this module through the registry's plugin hook: ``DDPG_TUI_STRATEGIES`` names it, with
tests/ on PYTHONPATH. Module-level imports stay light for that child.
"""

from __future__ import annotations

import asyncio
import csv
import io
import os
import re
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from pydantic import Field

from ddpg.strategies.base import BufferLevel, BufferPart, StrategyModel, StrategyParameter, param

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
KIND = "halves"
SHARE_HELP = "share of each batch drawn from the newer half of the buffer"


class HalvesSampler:
    """The stored transitions in two halves by age: each draw takes the newer half with
    probability ``share``, else the older one; its level is the stored rewards' mean."""

    kind = KIND

    def __init__(self, capacity: int, share: float) -> None:
        self._capacity, self._share = capacity, share
        self._count, self._last, self._reward_sum = 0, -1, 0.0

    @property
    def threshold(self) -> float | None:
        return self._reward_sum / self._count if self._count else None

    def on_write(self, slot: int, reward: float, evicted: float | None) -> None:
        self._count += evicted is None
        self._reward_sum += reward - (evicted or 0.0)
        self._last = slot

    def on_episode_end(self) -> None:
        pass

    def _halves(self) -> tuple[int, int]:
        newer = (self._count + 1) // 2
        return newer, self._count - newer

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        newer, older = self._halves()
        from_newer = (rng.random(n) < self._share) | (older == 0)
        ages = np.where(from_newer, rng.integers(0, newer, size=n), newer + rng.integers(0, max(older, 1), size=n))
        return (self._last - ages.astype(np.int64)) % self._capacity

    def size(self) -> int:
        return self._count

    def fill(self) -> dict[str, int]:
        newer, older = self._halves()
        return {"newer": newer, "older": older}

    def state_dict(self) -> dict:
        return {"count": self._count, "last": self._last, "reward_sum": self._reward_sum}

    def load_state_dict(self, state: dict, storage) -> None:
        from ddpg.buffers.state_checks import check_keys, integer, number  # torch: not for the CLI's start

        where = "buffer state['sampler']"
        check_keys(state, ("count", "last", "reward_sum"), where)
        count = integer(state, "count", where, storage.size, storage.size)
        last = integer(state, "last", where, -1, self._capacity - 1)
        self._count, self._last, self._reward_sum = count, last, number(state, "reward_sum", where)


class HalvesStrategy(StrategyModel):
    """Replays the newer half of the buffer more often than the older half."""

    kind: Literal["halves"] = Field(KIND, description="sampling strategy")
    share: float = param(0.75, gt=0, le=1, help=SHARE_HELP, form="share")

    buffer_parts = (BufferPart("newer", "newer", "positive"), BufferPart("older", "older", "negative"))
    buffer_level = BufferLevel("mean reward", "m")

    def make_sampler(self, storage, run_steps):
        return HalvesSampler(storage.capacity, self.share)


STRATEGY = HalvesStrategy
SHARE = StrategyParameter("share", "float", 0.75, "> 0, ≤ 1", SHARE_HELP, "share")


@pytest.fixture(scope="module")
def halves():
    from ddpg import strategies

    strategies.register(HalvesStrategy)
    yield HalvesStrategy
    strategies.unregister(KIND)


def plugin_env() -> dict[str, str]:
    """A child process's environment in which the registry imports this module as a plugin."""
    from ddpg import strategies

    path = os.pathsep.join(filter(None, [str(TESTS), str(ROOT), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path, strategies.PLUGINS_ENV: Path(__file__).stem}


def config(**strategy):
    from ddpg.configuration.models import RunConfig

    return RunConfig.model_validate({
        "agent": {"hidden": [16], "batch_size": 16},
        "buffer": {"size": 1000, "strategy": {"kind": KIND, **strategy}},
        "train": {"steps": 600, "warmup_steps": 50, "eval_every": 300, "eval_episodes": 1, "log_every": 50,
                  "checkpoint_every": 1, "seed": 3},
    })


def outcome(events) -> list[tuple]:
    from ddpg.run.events import Episode, Eval

    return [("episode", e.episode, e.step, e.return_, tuple(sorted(e.fill.items())), e.threshold)
            if isinstance(e, Episode) else ("eval", e.step, e.returns)
            for e in events if isinstance(e, (Episode, Eval))]


@pytest.fixture(scope="module")
def trained(halves, tmp_path_factory):
    """The toy trained uninterrupted, and stopped after two episodes and resumed from its
    checkpoint; the uninterrupted run recorded into a run store."""
    from app.store import RunStore
    from ddpg.checkpoints.files import LATEST
    from ddpg.run.trainer import resume, train

    cfg = config(share=0.5)
    reference = list(train(cfg))
    seen = []
    checkpoints = tmp_path_factory.mktemp("checkpoints")
    first = list(train(cfg, should_stop=lambda: seen.append(1) or len(seen) >= 2, checkpoint_dir=checkpoints))
    second = list(resume(checkpoints / LATEST, checkpoint_dir=checkpoints))
    runs_dir = tmp_path_factory.mktemp("runs")
    with RunStore(runs_dir) as store:
        run_id = store.create_run(cfg, run_id="halves-run")
        for event in reference:
            store.record(run_id, event)
    return {"reference": reference, "first": first, "second": second, "runs_dir": runs_dir, "run_id": run_id}


def test_it_declares_its_parameter_parts_and_level(halves):
    from ddpg import strategies

    assert HalvesStrategy.parameters() == (SHARE,)
    assert HalvesStrategy.form_fields == {"share": "share"}
    assert strategies.parameters_by_name()["share"] == [(KIND, SHARE)]
    assert strategies.part_names()[-2:] == ("newer", "older")
    assert HalvesStrategy().summary() == "halves share=0.75" == HalvesStrategy().short_summary()


def test_every_sampler_counts_the_parts_its_strategy_declares(halves):
    """For every registered strategy, the toy too: fill()'s keys are the declared parts, and a
    threshold comes only with a declared level."""
    from ddpg import strategies
    from ddpg.strategies.make_buffer import make_buffer

    for kind in strategies.kinds():
        model = strategies.get(kind)
        buf = make_buffer({"kind": kind}, capacity=50, obs_dim=2, act_dim=1, seed=0)
        for i in range(40):
            buf.add([float(i), 0.0], [0.0], float(i % 7), [float(i + 1), 0.0], False)
            if i % 10 == 9:
                buf.end_episode()
        assert list(buf.fill()) == [part.name for part in model.buffer_parts], kind
        assert sum(buf.fill().values()) == len(buf) == 40, kind
        assert len(buf.sample(8)) == 8
        if model.buffer_level is None:
            assert buf.threshold is None, kind
        else:
            assert isinstance(buf.threshold, float), kind


def test_its_parameter_gets_its_form_field(halves):
    from app.tui.form import ParamField, param_names, strategy_fields, validate, values_from_config
    from ddpg.configuration.models import RunConfig

    assert strategy_fields(KIND) == [ParamField("share", "share", SHARE_HELP, "0.75")]
    assert "share" in param_names()
    values = values_from_config(RunConfig()).with_(strategy=KIND, share="0.25")
    assert validate({}, values).config.buffer.strategy == HalvesStrategy(share=0.25)
    assert set(validate({}, values.with_(share="0")).errors) == {"share"}


def test_its_parameter_gets_its_configuration_reference_row(halves):
    from ddpg.configuration.reference_page import configuration_markdown

    page = configuration_markdown()
    assert '## `[buffer.strategy]` with kind = "halves"' in page
    assert f"| `buffer.strategy.share` | float | `0.75` | > 0, ≤ 1 | {SHARE_HELP} |" in page


def test_a_grid_and_a_search_space_may_set_it(halves):
    from ddpg.configuration.grids import GridError, configurations, parse_grid
    from ddpg.configuration.spaces import SpaceError, check_space, parse_space, space_base

    base = {"set": {"buffer.strategy.kind": KIND}}
    grid = parse_grid({**base, "axes": [{"field": "buffer.strategy.share", "values": [0.25, 1.0]}]})
    assert [c.config.buffer.strategy for c in configurations(grid)] == [HalvesStrategy(share=0.25),
                                                                       HalvesStrategy(share=1.0)]
    with pytest.raises(GridError, match="buffer.strategy.share"):
        configurations(parse_grid({**base, "axes": [{"field": "buffer.strategy.share", "values": [0.5, 2.0]}]}))
    space = parse_space({**base, "params": [{"field": "buffer.strategy.share", "low": 0.1, "high": 1.0}]})
    assert {c.buffer.strategy.share for c in check_space(space, space_base(space), [])} >= {0.1, 1.0}
    with pytest.raises(SpaceError, match="buffer.strategy.share"):
        bad = parse_space({**base, "params": [{"field": "buffer.strategy.share", "low": 0.0, "high": 1.0}]})
        check_space(bad, space_base(bad), [])


def test_it_trains_and_resumes_exactly(trained):
    from ddpg.run.events import Finished

    first, second = trained["first"], trained["second"]
    assert isinstance(first[-1], Finished) and (first[-1].status, first[-1].episode) == ("interrupted", 2)
    assert outcome(first) + outcome(second) == outcome(trained["reference"])
    episodes = [row for row in outcome(trained["reference"]) if row[0] == "episode"]
    assert [row[4] for row in episodes] == [(("newer", 100), ("older", 100)), (("newer", 200), ("older", 200)),
                                            (("newer", 300), ("older", 300))]
    assert all(isinstance(row[5], float) for row in episodes)


def test_its_parts_get_their_csv_columns(trained):
    from app.store import RunStore, export_csv

    out = io.StringIO()
    with RunStore(trained["runs_dir"]) as store:
        assert export_csv(store, [trained["run_id"]], out) == 3
    header, *rows = list(csv.reader(io.StringIO(out.getvalue())))
    fills = [name for name in header if name.startswith("fill_")]
    assert fills == ["fill_all", "fill_good", "fill_bad", "fill_newer", "fill_older"]
    for row in rows:
        cells = dict(zip(header, row))
        assert cells["fill_all"] == cells["fill_good"] == ""
        assert int(cells["fill_newer"]) + int(cells["fill_older"]) == int(cells["step"])
        assert float(cells["threshold"]) < 0  # Pendulum's rewards are negative: so is their mean


def test_its_parts_get_their_chart_series(trained):
    """The dashboard opens the stored run: a series per declared part and one for the level,
    drawn in the colours of their tones, titled with the parts' labels and the level's."""
    from app.tui.app import make_app
    from app.tui.widgets.buffer_chart import BufferChart

    async def scenario():
        app = make_app(trained["runs_dir"])
        async with app.run_test(size=(120, 36)) as pilot:
            app.open_run(trained["run_id"])
            await pilot.pause()
            chart = app.screen.query_one(BufferChart)
            history = chart.source
            assert list(history.fill) == ["newer", "older"] and history.level == HalvesStrategy.buffer_level
            assert [len(history.fill[p].y) for p in history.fill] == [3, 3] and len(history.threshold) == 3
            text = chart.render()
            assert chart.points_drawn == 9  # three episodes, three lines
            plain = text.plain
            assert re.search(r"newer 300 older 300 · m=-?[\d,]+\.\d", plain), plain
            assert "mean reward →" in plain
            colours = {span.style.color.triplet for span in text.spans
                       if not isinstance(span.style, str) and span.style.color and span.style.color.triplet}
            assert {tuple(chart.colours[tone]) for tone in ("positive", "negative", "level")} <= {
                tuple(c) for c in colours}

    asyncio.run(scenario())


def test_toy_parameter_gets_a_cli_flag():
    from conftest import run_cli

    proc = run_cli("run", "--help", env=plugin_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert KIND in proc.stdout  # the child registered the toy: --strategy offers it
    assert "--share" in proc.stdout


STRATEGIES_PAGE = ROOT / "docs" / "strategies.md"


def test_the_strategies_page_example_runs():
    """docs/strategies.md's example, run as written: registered, a buffer made, a batch drawn."""
    from ddpg import strategies
    from ddpg.strategies.make_buffer import make_buffer

    (code,) = re.findall(r"```python\n(.*?)```", STRATEGIES_PAGE.read_text(encoding="utf-8"), flags=re.S)
    namespace = {"__name__": "strategies_page_example"}
    exec(compile(code, str(STRATEGIES_PAGE), "exec", dont_inherit=True), namespace)
    model = namespace["STRATEGY"]
    kind = model.model_fields["kind"].default
    strategies.register(model)
    try:
        assert model.parameters() and all(p.help for p in model.parameters())
        buf = make_buffer({"kind": kind}, capacity=100, obs_dim=3, act_dim=1, seed=0)
        for i in range(30):
            buf.add([float(i)] * 3, [0.0], -float(i), [float(i + 1)] * 3, i % 10 == 9)
            if i % 10 == 9:
                buf.end_episode()
        batch = buf.sample(16)
        assert len(batch) == 16 and set(batch.indices.tolist()) <= set(range(30))
        assert list(buf.fill()) == [part.name for part in model.buffer_parts]
    finally:
        strategies.unregister(kind)

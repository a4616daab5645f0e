"""The best policy where people look in the dashboard: the runs list has the best evaluation,
the step it was at and the last evaluation; the return chart stars the best evaluation; the
policy view plays the best policy first and turns to the final one and the checkpoint's."""

from __future__ import annotations

from textual.widgets import DataTable, Static
from tui_helpers import run_async, store_run, tiny_config, wait_for

from app.store import RunStore
from app.tui.app import make_app
from app.tui.screens.agent import AgentScreen
from app.tui.screens.live import LiveScreen
from app.tui.screens.runs import COLUMNS, RunsScreen
from app.tui.widgets.agent_view import AgentView
from app.tui.widgets.return_chart import BEST_MARKER, ReturnChart
from ddpg.configuration.builder import build_config
from ddpg.run.events import PolicySaved
from ddpg.run.trainer import train


def _stored_with_best(runs_dir, run_id: str) -> tuple[float, int, float]:
    """A stored run whose best evaluation is not its last, with the best's policy_saved event."""
    store_run(runs_dir, run_id, build_config("pendulum-uniform"), episodes=40)
    with RunStore(runs_dir) as store:
        evals = store.evals(run_id)
        best = max(evals, key=lambda e: (e["mean_return"], -e["step"]))
        store.record(run_id, PolicySaved("best", best["step"], best["episode"], best["mean_return"], "best_policy.pt"))
    assert best["step"] != evals[-1]["step"]
    return best["mean_return"], best["step"], evals[-1]["mean_return"]


def test_the_runs_list_shows_the_best_evaluation_its_step_and_the_last(runs_dir):
    best, step, last = _stored_with_best(runs_dir, "kept")

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(160, 30)) as pilot:
            await pilot.press("ctrl+r")
            assert isinstance(app.screen, RunsScreen)
            row = dict(zip(COLUMNS, app.screen.query_one(DataTable).get_row("kept")))
            assert (str(row["best eval"]), str(row["at step"]), str(row["last eval"])) == (
                f"{best:,.1f}", f"{step:,}", f"{last:,.1f}")
            hint = str(app.screen.query_one("#runs-hint", Static).render())
            assert f"best eval {best:,.1f} at step {step:,}" in hint and f"last eval {last:,.1f}" in hint

    run_async(scenario())


def test_the_return_chart_stars_the_best_evaluation(runs_dir):
    best, step, _ = _stored_with_best(runs_dir, "kept")

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(160, 40)) as pilot:
            await pilot.press("ctrl+r")
            await pilot.press("enter")
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen)
            chart = app.screen.query_one(ReturnChart)
            text = "\n".join(chart.render_line(y).text for y in range(chart.size.height))
            assert f"{BEST_MARKER * 2} best, step {step:,}" in text  # the legend names its step
            assert text.count(BEST_MARKER) == 3  # and the best is drawn once, over its ◆

    run_async(scenario())


def test_the_policy_view_plays_the_best_policy_then_the_final_and_the_checkpoint(runs_dir):
    config = tiny_config("pendulum-uniform", steps=600)
    store_run(runs_dir, "trained", config, episodes=3)
    list(train(config, checkpoint_dir=runs_dir / "trained"))

    async def scenario():
        app = make_app(runs_dir, watch="trained")
        async with app.run_test(size=(100, 30)) as pilot:
            await wait_for(pilot, lambda: isinstance(app.screen, AgentScreen), what="the policy view")
            screen, played = app.screen, []
            for _ in range(3):
                shown = screen.query_one(AgentView).frames_shown
                await wait_for(pilot, lambda: screen.query_one(AgentView).frames_shown >= shown + 3, what="frames")
                played.append((screen.playing, str(screen.query_one("#agent-status", Static).render())))
                await pilot.press("p")
            assert [label for label, _ in played] == ["best policy", "final policy", "latest checkpoint"]
            assert all(label in status and "p: another policy" in status for label, status in played)

    run_async(scenario())

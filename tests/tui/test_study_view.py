"""The study view: a real study trained once by `tune` (3 trials of 1 seed, tiny networks), its
trials table and best-so-far chart against the stored rows, following trials another
connection records, reached from the runs list; `studies --watch` without a terminal, in a
terminal, and for an unknown id."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import uuid

import pytest
from conftest import CLI, run_cli
from sweep_helpers import SWEEP_ID, make_sweep, record_episodes
from test_tui_terminal import SOCKET, TMUX, keys, tmux, wait_screen
from test_tune import SHORT, STEPS, _runs, _trials
from textual.widgets import DataTable
from tui_helpers import open_sweeps_list, run_async, wait_for

from app.store import RunStore
from app.tui.app import help_sections, make_app
from app.tui.screens.help import help_text
from app.tui.screens.live import LiveScreen
from app.tui.screens.overlay import OverlayScreen
from app.tui.screens.study import StudyScreen
from app.tui.screens.sweep import SweepScreen
from app.tui.widgets.study_chart import StudyChart
from app.tui.widgets.study_table import StudyTable
from app.tuning.records import StudyRecords
from ddpg.configuration.spaces import space_from_json, trial_configs

pytestmark = pytest.mark.slow  # the study is trained through the CLI
BETA = "buffer.strategy.beta"


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple:
    """(runs dir, study id) of a finished study of 3 complete trials; read it, never write it."""
    runs_dir = tmp_path_factory.mktemp("study") / "runs"
    done = run_cli("tune", "pendulum-softmax-beta", "--trials", "3", "--seeds", "1", "--steps", str(STEPS), *SHORT,
                   "--no-tensorboard", "--json", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    return runs_dir, json.loads(done.stdout.splitlines()[-1])["study_id"]


@pytest.fixture
def own_study(study, tmp_path) -> tuple:
    """A copy of the module's study, for a test that writes to it."""
    runs_dir, study_id = study
    shutil.copytree(runs_dir, tmp_path / "runs")
    return tmp_path / "runs", study_id


def best_so_far(rows) -> list[tuple[int, float]]:
    """At each ended trial from the first complete one on, the highest value of the complete
    trials up to it, from the stored rows."""
    out, best = [], None
    for r in sorted(rows, key=lambda r: r["trial"]):
        if r["state"] == "complete":
            best = r["value"] if best is None else max(best, r["value"])
        if best is not None and r["state"] != "running":
            out.append((r["trial"], best))
    return out


def _database(runs_dir) -> str:
    """The store's bytes, with its WAL's: a write shows here before it is checkpointed."""
    wal = runs_dir / "runs.sqlite-wal"
    data = (runs_dir / "runs.sqlite").read_bytes() + (wal.read_bytes() if wal.exists() else b"")
    return hashlib.sha256(data).hexdigest()


def add_trial(store: RunStore, study_id: str, trial: int, beta: float, seeds: int = 1) -> StudyRecords:
    """A trial of the study, as its driver creates one: 'running', with its runs 'pending'."""
    records = StudyRecords(store)
    row = records.get(study_id)
    space = space_from_json(row.space_json).model_copy(update={"seeds": seeds})
    runs = trial_configs(space, json.loads(row.base_json), json.loads(row.overrides_json), {BETA: beta},
                         f"trial {trial}")
    records.add_trial(study_id, trial, {BETA: beta}, runs)
    return records


def cells(table: DataTable, key: str) -> dict[str, str]:
    return {str(c.key.value): str(v) for c, v in zip(table.ordered_columns, table.get_row(key))}


def assert_shows_the_store(screen: StudyScreen, runs_dir) -> None:
    """Every stored trial's row as stored, and the chart's series computed from the rows."""
    rows = _trials(runs_dir)
    table, chart = screen.query_one(StudyTable), screen.query_one(StudyChart)
    assert table.row_count == len(rows)
    for r in rows:
        shown = cells(table, str(r["trial"]))
        assert shown["state"] == r["state"]
        assert shown["value"] == ("" if r["value"] is None else f"{r['value']:,.1f}")
        assert (shown["95% low"], shown["95% high"]) == tuple(
            "" if v is None else f"{v:,.1f}" for v in (r["ci_low"], r["ci_high"]))
        assert float(shown[BETA]) == pytest.approx(json.loads(r["params_json"])[BETA], rel=1e-3)
        assert shown["message"] == (r["message"] or "")
    chart.render()
    best = best_so_far(rows)
    assert chart.drawn["best"] == ([t for t, _ in best], [v for _, v in best])
    complete = [r for r in rows if r["state"] == "complete"]
    assert chart.drawn["value"] == ([r["trial"] for r in complete], [r["value"] for r in complete])


def test_the_trials_table_and_the_chart_show_the_study_as_stored(study):
    runs_dir, study_id = study
    rows = _trials(runs_dir)
    assert [r["state"] for r in rows] == ["complete"] * 3
    before = _database(runs_dir)

    async def scenario():
        app = make_app(runs_dir, study=study_id)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = app.screen
            assert isinstance(screen, StudyScreen) and screen.study_id == study_id
            assert_shows_the_store(screen, runs_dir)
            table = screen.query_one(StudyTable)
            assert all(cells(table, str(r["trial"]))["progress"] == "100%" for r in rows)
            best = max(rows, key=lambda r: r["value"])
            title = str(screen.query_one("#study-title").render())
            assert f"3/3 done · 3 complete · best {best['value']:,.1f} (trial {best['trial']})" in title
            await pilot.press("down")
            assert str(screen.query_one("#study-hint").render()).startswith(f"trial {rows[1]['trial']} complete: ")

    run_async(scenario())
    assert _database(runs_dir) == before  # the view only reads


def test_the_view_follows_trials_another_connection_records(own_study):
    runs_dir, study_id = own_study
    values = [r["value"] for r in _trials(runs_dir)]

    async def scenario():
        app = make_app(runs_dir, study=study_id)
        async with app.run_test(size=(120, 40)) as pilot:
            screen = app.screen
            table = screen.query_one(StudyTable)
            with RunStore(runs_dir) as store:  # as the study's driver would, from another process
                records = StudyRecords(store)
                records.set_target(study_id, 6)  # as `tune --resume ID --trials 3` does
                records.set_status(study_id, "running")
                for trial, beta, seeds in ((3, 0.5, 1), (4, 50.0, 1), (5, 2.0, 2)):
                    add_trial(store, study_id, trial, beta, seeds)
                (run_id,) = records.trials(study_id)[3].run_ids
                store.set_status(run_id, "running")
                record_episodes(store, run_id, 3, 1, 5)  # 5 of the budget's 10 episodes
            await wait_for(pilot, lambda: table.row_count == 6, timeout=10, what="the new trials' rows")
            await wait_for(pilot, lambda: cells(table, "3")["progress"] == "50%", timeout=10,
                           what="trial 3 half-way")
            assert cells(table, "3")["state"] == "running" and cells(table, "4")["progress"] == "0%"
            assert "running · 3/6 done · 3 complete · 3 running" in str(screen.query_one("#study-title").render())

            with RunStore(runs_dir) as store:  # trial 3 below the best, 4 pruned, 5 above the best
                records = StudyRecords(store)
                records.end_trial(study_id, 3, "complete", min(values) - 100, (min(values) - 150, min(values) - 50))
                records.end_trial(study_id, 4, "pruned", message="pruned at episode 2 (test)")
            await wait_for(pilot, lambda: cells(table, "4")["state"] == "pruned", timeout=10,
                           what="the pruned trial in the table")
            assert_shows_the_store(screen, runs_dir)
            assert screen.query_one(StudyChart).drawn["best"][1][-2:] == [max(values)] * 2  # 3 and 4: no better

            with RunStore(runs_dir) as store:
                StudyRecords(store).end_trial(study_id, 5, "complete", max(values) + 10,
                                              (max(values), max(values) + 20))
            await wait_for(pilot, lambda: cells(table, "5")["state"] == "complete", timeout=10,
                           what="trial 5 complete")
            assert_shows_the_store(screen, runs_dir)
            assert screen.query_one(StudyChart).drawn["best"][1][-1] == max(values) + 10
            assert f"best {max(values) + 10:,.1f} (trial 5)" in str(screen.query_one("#study-title").render())

            table.move_cursor(row=table.get_row_index("5"))
            await pilot.press("enter")  # a trial of two seeds: its runs' returns overlaid
            await pilot.pause()
            assert isinstance(app.screen, OverlayScreen)
            assert [h.run_id for h in app.screen.histories] == [r["run_id"] for r in _runs(runs_dir, 5)]

    run_async(scenario())


def test_the_runs_screen_lists_the_study_beside_the_sweeps_and_opens_it(own_study):
    runs_dir, study_id = own_study
    make_sweep(runs_dir)
    rows = _trials(runs_dir)
    best = max(r["value"] for r in rows)

    async def scenario():
        app = make_app(runs_dir)
        async with app.run_test(size=(120, 40)) as pilot:
            sweeps = await open_sweeps_list(app, pilot)
            studies = sweeps.query_one("#studies", DataTable)
            assert [str(c) for c in studies.get_row(study_id)] == [
                study_id, "pendulum-softmax-beta", "finished", "3/3", f"{best:,.1f}"]
            assert sweeps.query_one("#sweeps", DataTable).row_count == 1
            await pilot.press("enter")  # the sweeps' table has the focus first
            assert isinstance(app.screen, SweepScreen) and app.screen.sweep_id == SWEEP_ID
            await pilot.press("escape", "tab", "enter")  # tab: to the studies
            await pilot.pause()
            assert isinstance(app.screen, StudyScreen) and app.screen.study_id == study_id
            trials = app.screen.query_one(StudyTable)
            trials.move_cursor(row=trials.get_row_index("2"))
            await pilot.press("enter")  # the trial's one run
            await pilot.pause()
            (run,) = _runs(runs_dir, 2)
            assert isinstance(app.screen, LiveScreen) and app.screen.run_id == run["run_id"]
            await pilot.press("escape")
            assert isinstance(app.screen, StudyScreen)
            await pilot.press("escape")
            assert app.screen is sweeps

    run_async(scenario())


def test_help_names_the_study_views_keys():
    text = " ".join(help_text(help_sections()).plain.split())  # its lines wrap to fit 80 columns
    assert "study enter open the trial's run, or overlay its runs' returns" in text
    assert "study the best value so far against the trial number" in text
    assert "w the sweeps in the store, and its studies" in text


def test_watch_without_a_terminal_prints_the_trials(own_study):
    runs_dir, study_id = own_study
    values = [r["value"] for r in _trials(runs_dir)]
    with RunStore(runs_dir) as store:  # a trial below the best, so the best so far is not each value
        StudyRecords(store).set_target(study_id, 5)
        add_trial(store, study_id, 3, 0.5).end_trial(study_id, 3, "complete", min(values) - 100)
        add_trial(store, study_id, 4, 50.0).end_trial(study_id, 4, "pruned", message="pruned at episode 2 (test)")
    rows = _trials(runs_dir)
    before = _database(runs_dir)
    done = run_cli("studies", "--watch", study_id, runs_dir=runs_dir)  # stdout is a pipe: no dashboard
    assert done.returncode == 0, done.stderr
    assert f"{study_id} · pendulum-softmax-beta · finished · 5/5 done" in done.stdout
    assert all(f"{r['value']:,.1f}" in done.stdout for r in rows if r["value"] is not None)
    assert "pruned at episode 2 (test)" in done.stdout
    best = done.stdout[done.stdout.index("the best value so far"):]
    assert all(re.search(rf"│ {trial} +│ {value:,.1f} +│", best) for trial, value in best_so_far(rows)), best

    done = run_cli("studies", "--watch", study_id, "--json", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert [(r["trial"], r["state"], r["value"], r["params"], r["message"], r["run_ids"]) for r in records] == [
        (r["trial"], r["state"], r["value"], json.loads(r["params_json"]), r["message"],
         [run["run_id"] for run in _runs(runs_dir, r["trial"])]) for r in rows]
    assert [(r["trial"], r["best_so_far"]) for r in records] == best_so_far(rows)
    assert _database(runs_dir) == before


@pytest.mark.parametrize("study_id", ["study-nope", "bad id!"])
def test_watching_an_unknown_study_exits_2_naming_it_and_writes_nothing(study, study_id):
    runs_dir, _ = study
    before, files = _database(runs_dir), {p.name for p in runs_dir.iterdir()}
    done = run_cli("studies", "--watch", study_id, runs_dir=runs_dir)
    assert done.returncode == 2
    assert "cannot watch the study" in done.stderr and repr(study_id) in done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    assert _database(runs_dir) == before
    assert {p.name for p in runs_dir.iterdir()} - files <= {"runs.sqlite-wal", "runs.sqlite-shm"}


@pytest.mark.skipif(TMUX is None, reason="tmux is not installed")
def test_watch_in_a_terminal_opens_the_study_view(study):
    runs_dir, study_id = study
    session = f"ddpg-tui-study-{uuid.uuid4().hex[:8]}"
    command = f"unset COLUMNS LINES; {CLI} studies --watch {study_id} --runs-dir {runs_dir}; echo exit=$?; sleep 30"
    tmux("new-session", "-d", "-s", session, "-x", "100", "-y", "30", "sh", "-c", command)
    try:
        shown = wait_screen(session, lambda s: "3/3 done" in s and "best value so far" in s, what="the study view")
        assert "buffer.strategy.beta" in shown and "trial" in shown
        keys(session, "q")
        assert "exit=0" in wait_screen(session, lambda s: "exit=" in s, timeout=15, what="the shell again")
    finally:
        subprocess.run([TMUX, "-L", SOCKET, "kill-server"], capture_output=True)

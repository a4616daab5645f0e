"""MuJoCo's envs: HalfCheetah-v5 through every path, each through its real entry point (a
headless run, stopped and resumed; a sweep; `tune`; a population; `view --gif` with the
renderer chosen here, and refused where none starts), Hopper-v5's real early terminations
kept apart from time-limit truncations, and MuJoCo's warnings kept off the terminal and out
of the working folder. The dashboard's MuJoCo tests are in tui/test_tui_mujoco.py."""

import json
import os
import signal
import sqlite3
import subprocess
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest
from conftest import CLI, TINY, needs_mujoco, require_renderer, run_cli
from PIL import Image
from test_faults import episode_rows, only_run, resume_and_check, wait_for_event
from test_sweep import _episode_numbers, _trials
from test_trainer import config
from test_tune import _lines, check_complete_trials

from ddpg.envs.gl_platform import choose_platform, why_not
from ddpg.envs.make import MujocoDeprecationWarning, create_env
from ddpg.run.events import Episode
from ddpg.run.trainer import Trainer

pytestmark = needs_mujoco

EPISODE = 1_000  # HalfCheetah-v5's time limit; it never ends an episode earlier
# Tiny networks; one evaluation episode, at the end (it steps ~1,460 times: its 1,000 and the
# tail past the time limit that the value check observes).
SMALL = [*TINY, "--set", "train.eval_every=100000", "--set", "buffer.size=5000", "--set", "train.checkpoint_every=1"]
RUN = ["run", "--preset", "halfcheetah-uniform", "--no-ui", "--json", "--steps", str(2 * EPISODE), "--seed", "3", *SMALL]


def _events(done: subprocess.CompletedProcess) -> list[dict]:
    assert done.returncode == 0, done.stderr
    return [json.loads(line) for line in done.stdout.splitlines()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """A headless HalfCheetah run of two episodes, checkpointed after each; its store."""
    runs_dir = tmp_path_factory.mktemp("halfcheetah") / "runs"
    events = _events(run_cli(*RUN, runs_dir=runs_dir))
    assert events[0]["event"] == "run_started" and events[0]["env_id"] == "HalfCheetah-v5"
    assert [(e["episode"], e["length"]) for e in events if e["event"] == "episode"] == [(1, EPISODE), (2, EPISODE)]
    assert all(np.isfinite(e["distance"]) for e in events if e["event"] == "episode")  # the torso's x progress
    (evaluation,) = [e for e in events if e["event"] == "eval"]
    assert np.isfinite(evaluation["mean_return"])
    assert events[-1]["event"] == "finished" and events[-1]["status"] == "finished"
    return runs_dir


@pytest.mark.slow
def test_a_stopped_run_resumes_to_the_uninterrupted_runs_episodes(reference, tmp_path):
    """Ctrl-C during the first episode: it is finished and checkpointed, and `resume` then
    trains the second exactly as the uninterrupted run did."""
    proc = subprocess.Popen([CLI, *RUN, "--runs-dir", str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        wait_for_event(proc, lambda e: e["event"] == "run_started")  # Ctrl-C is handled from here on
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=120) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    stopped = only_run(tmp_path)
    assert (stopped["status"], stopped["episodes"], stopped["checkpoint_step"]) == ("interrupted", 1, EPISODE)
    resume_and_check(tmp_path, episode_rows(reference))


def _hidden(tmp_path: Path, *libraries: str) -> dict[str, str]:
    """The CLI's environment with no display, no renderer chosen, and ``libraries`` (EGL,
    OSMesa) hidden: every name PyOpenGL and the probe load them by is an empty file first on
    the loader's path, which dlopen refuses ("file too short")."""
    folder = tmp_path / "hidden-libraries"
    folder.mkdir()
    for library in libraries:
        for suffix in ["", *(f".{n}" for n in range(10))]:
            (folder / f"lib{library}.so{suffix}").touch()
    env = {k: v for k, v in os.environ.items() if k not in {"MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"}}
    return {**env, "LD_LIBRARY_PATH": os.pathsep.join(filter(None, [str(folder), env.get("LD_LIBRARY_PATH")]))}


def _view_gif(runs_dir: Path, target: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    with closing(sqlite3.connect(runs_dir / "runs.sqlite")) as db:
        (run_id,) = db.execute("SELECT run_id FROM runs").fetchone()
    return run_cli("view", run_id, "--gif", str(target), "--max-steps", "6", runs_dir=runs_dir, env=env)


@pytest.mark.slow
@pytest.mark.parametrize("hide, renders_with", [((), None), (("EGL",), "OSMesa")], ids=["chosen", "egl-missing"])
def test_view_writes_a_gif_of_a_mujoco_run_without_a_display(reference, tmp_path, hide, renders_with):
    """The first renderer that starts here (EGL on this project's machines), or OSMesa where
    EGL's library is missing; the episode's frames, and no traceback at the renderer's
    teardown (OSMesa's ``__del__`` raises at interpreter exit for an env left open)."""
    expected = renders_with or require_renderer()
    if renders_with and why_not("osmesa") is not None:
        pytest.skip(f"OSMesa does not start here: {why_not('osmesa')}")
    target = tmp_path / "cheetah.gif"
    done = _view_gif(reference, target, _hidden(tmp_path, *hide))
    assert done.returncode == 0, done.stderr
    # The console wraps a long line at its width, inside the path too: compare without whitespace.
    said = f"wrote 7 frames to {target}, rendered with {expected}"
    assert "".join(said.split()) in "".join(done.stderr.split())
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr
    gif = Image.open(target)
    assert gif.n_frames == 7
    frames = []
    for index in (0, 6):
        gif.seek(index)
        frames.append(np.asarray(gif.convert("RGB")))
    first, last = frames
    assert first.std() > 10  # a scene, not a blank frame
    assert not np.array_equal(first, last)  # the cheetah moved


@pytest.mark.slow
def test_view_refuses_where_no_renderer_starts(reference, tmp_path):
    """Exit 2, the renderers tried and why each failed, their Debian packages; no traceback,
    no GIF."""
    target = tmp_path / "cheetah.gif"
    done = _view_gif(reference, target, _hidden(tmp_path, "EGL", "OSMesa"))
    assert done.returncode == 2, done.stderr
    assert "cannot view" in done.stderr and "there is no display, and no OpenGL renderer would start" in done.stderr
    assert "EGL: no libEGL.so loads" in done.stderr and "OSMesa: no libOSMesa.so loads" in done.stderr
    assert "libegl1, libegl-mesa0 and libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)" in done.stderr
    assert "Traceback" not in done.stderr
    assert not list(tmp_path.glob("*.gif*"))


def test_a_renderer_the_user_chose_is_kept():
    """MUJOCO_GL=osmesa is probed and kept though EGL comes first; any other value is the
    user's (with a display to show it on), as is a display without MUJOCO_GL (GLFW)."""
    require_renderer()
    if why_not("osmesa") is None:
        environ = {"MUJOCO_GL": "osmesa"}
        assert choose_platform(environ) == "OSMesa" and environ == {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    environ = {"MUJOCO_GL": "glfw", "DISPLAY": ":1"}
    assert choose_platform(environ) == "glfw" and environ == {"MUJOCO_GL": "glfw", "DISPLAY": ":1"}
    environ = {"DISPLAY": ":1"}
    assert choose_platform(environ) == "a display (GLFW)" and environ == {"DISPLAY": ":1"}
    environ = {}
    assert choose_platform(environ) == require_renderer() and environ["MUJOCO_GL"] == require_renderer().lower()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["Hopper-v5", "Walker2d-v5", "Ant-v5"])
def test_the_other_locomotion_envs_train_headless_and_report_their_distance(runs_dir, env_id):
    events = _events(run_cli("run", "--preset", "halfcheetah-uniform", "--no-ui", "--json", "--episodes", "2",
                             "--set", f"env.id={env_id}", *SMALL, runs_dir=runs_dir))
    assert events[0]["env_id"] == env_id and events[-1]["status"] == "finished"
    episodes = [e for e in events if e["event"] == "episode"]
    assert len(episodes) == 2 and all(np.isfinite(e["distance"]) for e in episodes)
    assert episodes[0]["distance"] != episodes[1]["distance"]


@pytest.mark.slow
def test_a_population_of_two_halfcheetahs_trains_in_one_process(runs_dir):
    events = _events(run_cli(*RUN[:5], "--steps", str(EPISODE), "--population", "2", *SMALL, runs_dir=runs_dir))
    assert sorted(e["seed"] for e in events if e["event"] == "run_started") == [0, 1]
    episodes = [e for e in events if e["event"] == "episode"]
    assert [e["length"] for e in episodes] == [EPISODE, EPISODE]
    assert episodes[0]["return"] != episodes[1]["return"]  # each member its own seed
    assert [e["status"] for e in events if e["event"] == "finished"] == ["finished", "finished"]


@pytest.mark.slow
def test_the_halfcheetah_grid_sweeps_its_three_strategies(runs_dir):
    """Its three trials packed into one process (--population 3): one start-up, not three."""
    events = _events(run_cli("sweep", "halfcheetah-strategies", "--seeds", "1", "--steps", str(EPISODE),
                             "--workers", "1", "--population", "3", "--json", *SMALL, runs_dir=runs_dir))
    assert sorted(e["configuration"] for e in events if e["event"] == "finished") == ["softmax", "stratified", "uniform"]
    rows = _trials(runs_dir)
    assert [r["status"] for r in rows] == ["finished"] * 3
    assert all(_episode_numbers(runs_dir, r["run_id"]) == [1] for r in rows)


@pytest.mark.slow
def test_tune_values_a_halfcheetah_trial(runs_dir, tmp_path):
    """One trial of softmax's beta, from the halfcheetah preset's own (base_first): ten
    episodes, the fewest a final return takes; random actions for 9,900 steps keep it cheap."""
    space = tmp_path / "space.toml"
    space.write_text('base = "halfcheetah-softmax"\nseeds = 1\ntrials = 1\nbase_first = true\n'
                     '[[params]]\nfield = "buffer.strategy.beta"\nlow = 0.1\nhigh = 10.0\nlog = true\n')
    done = run_cli("tune", str(space), "--steps", str(10 * EPISODE), "--json", *SMALL,
                   "--set", "train.warmup_steps=9900", runs_dir=runs_dir)
    assert done.returncode == 0, done.stderr
    lines = _lines(done)
    assert [line["event"] for line in lines] == ["trial", "study_finished"]
    (trial,) = check_complete_trials(runs_dir, lines[0]["study_id"], lines[:1])
    assert json.loads(trial["params_json"]) == {"buffer.strategy.beta": 1.10}


def test_hopper_falls_and_its_ends_are_terminations_halfcheetahs_time_limit_a_truncation():
    """A terminated transition is stored with done = 1 and its episode is shorter than the
    time limit; a truncated one with done = 0. Either way the stored next state is the
    episode's real last state, not the next episode's first."""
    hopper = Trainer(config(env="Hopper-v5", steps=400, eval_every=400, eval_episodes=1))
    lengths = [e.length for e in hopper.run() if isinstance(e, Episode)]
    assert len(lengths) >= 3 and max(lengths) < EPISODE  # it fell, every time, long before the limit
    ends = np.cumsum(lengths) - 1
    storage = hopper.buffer.storage
    assert np.array_equal(np.flatnonzero(storage.terminated[:400]), ends)
    assert not np.allclose(storage.next_obs[ends[0]], storage.obs[ends[0] + 1])

    cheetah = Trainer(config(env="HalfCheetah-v5", steps=EPISODE + 10, eval_every=10 * EPISODE, eval_episodes=1))
    assert [e.length for e in cheetah.run() if isinstance(e, Episode)] == [EPISODE]
    storage = cheetah.buffer.storage
    assert storage.terminated[:EPISODE + 10].sum() == 0
    assert not np.allclose(storage.next_obs[EPISODE - 1], storage.obs[EPISODE])


def test_mujocos_warnings_go_to_pythons_not_to_a_log_file(tmp_path, monkeypatch):
    """MuJoCo would print HalfCheetah-v5's model warning on the terminal (over a dashboard)
    and append it to MUJOCO_LOG.TXT in the working folder, at every load."""
    monkeypatch.chdir(tmp_path)
    with pytest.warns(MujocoDeprecationWarning, match="settotalmass"):
        create_env("HalfCheetah-v5").close()
    assert list(tmp_path.iterdir()) == []

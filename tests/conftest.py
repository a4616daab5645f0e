import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hypothesis import settings

from bench.faults import wait_until  # noqa: F401  (the tests' poll for an event, with a generous timeout)

# No time limit on a single example: the suite shares 2 cores with its own subprocesses, and a
# slow example is no failure (Hypothesis's default deadline is 200 ms).
settings.register_profile("ddpg-tui", deadline=None)
settings.load_profile("ddpg-tui")

# In-process training and updates use one torch thread, as a sweep's trial does: torch's one
# thread per core crawls beside the suite's subprocesses. OMP_NUM_THREADS caps what
# train.threads = "auto" takes (ddpg.run.threads), here and in every subprocess a test starts.
os.environ["OMP_NUM_THREADS"] = "1"
torch.set_num_threads(1)

# Ray runs its workers at nice 15 by default: behind the suite's other processes on 2 cores a
# Ray trial crawls (a 10-episode trial took minutes). The tests' Ray workers run at the
# priority of everything else; the CLI's subprocesses, and the Rays they start, inherit it.
os.environ.setdefault("RAY_worker_niceness", "0")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under `pytest -n N --dist loadgroup` (make test) the tests of a module with a
    module-scoped fixture (a reference run, a built wheel) stay on one worker, so that
    fixture is made once; every other test goes wherever a worker is free."""
    for item in items:
        fixtures = getattr(item, "_fixtureinfo", None)
        defs = fixtures.name2fixturedefs.values() if fixtures else ()
        if any(d.scope == "module" for chain in defs for d in chain):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


ROOT = Path(__file__).resolve().parents[1]
CLI = shutil.which("ddpg-tui", path=str(Path(sys.executable).parent)) or "ddpg-tui"

# A run small enough for CI: tiny networks, short warm-up, frequent evaluation.
TINY = [
    "--set", "agent.hidden=[32, 32]",
    "--set", "agent.batch_size=32",
    "--set", "train.warmup_steps=100",
    "--set", "train.eval_every=200",
    "--set", "train.eval_episodes=1",
    "--set", "train.log_every=50",
    "--set", "train.final_eval_episodes=2",
]


def run_cli(*args: str, runs_dir: Path | None = None, timeout: float = 300, env: dict[str, str] | None = None,
            **kwargs) -> subprocess.CompletedProcess:
    """Run the installed console script, as a user would (in ``env``, default this process's)."""
    env = {**(os.environ if env is None else env), "COLUMNS": "120"}
    env.pop("DDPG_TUI_RUNS_DIR", None)
    if runs_dir is not None:
        env["DDPG_TUI_RUNS_DIR"] = str(runs_dir)
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=timeout, env=env, **kwargs)



def checkpoint_growth(args: list[str], tmp_path: Path) -> tuple[int, int]:
    """(size of ``latest.pt`` after episode 1, what each 200-step episode adds to it) for a
    ``ddpg-tui`` command ``args`` that checkpoints every episode: two probe runs of 200 and 400
    steps. With a stratified buffer the header grows with its labels and pools (the buffer's
    rows go to far smaller chunk files), so a file-size limit picks the checkpoint that fails."""
    sizes = []
    for steps in (200, 400):
        probe = tmp_path / f"probe{steps}"
        assert run_cli(*args, "--steps", str(steps), runs_dir=probe).returncode == 0
        sizes += [p.stat().st_size for p in probe.glob("*/latest.pt")]
    first, growth = sizes[0], sizes[1] - sizes[0]
    assert growth > 1_000
    return first, growth


@pytest.fixture
def runs_dir(tmp_path: Path) -> Path:
    return tmp_path / "runs"


@pytest.fixture(autouse=True)
def _keep_subnormal_floats():
    """Training entry points flush denormals process-wide (ddpg.run.process.flush_denormals);
    in-process tests of them must not leave that on for the tests after them."""
    yield
    torch.set_flush_denormal(False)


TOY_ENVS_SITE = ROOT / "tests" / "toy_envs_site"


@pytest.fixture(params=["whole top", "4-node top"])
def tree_top(request, monkeypatch) -> int:
    """A sampler's sum trees as built (small test buffers fit in the top level, searched at
    once) and cut off at 4 top nodes, so the level-by-level descent below the top runs too."""
    from ddpg.buffers import level_tree

    if request.param == "4-node top":
        monkeypatch.setattr(level_tree, "TOP_NODES", 4)
    return level_tree.TOP_NODES


@pytest.fixture
def toy_envs(monkeypatch):
    """The CLI's subprocesses (and a sweep's trials) know the test-only envs of tests/toy_envs_site."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(TOY_ENVS_SITE), os.environ.get("PYTHONPATH")])))


# MuJoCo's envs (the [mujoco] extra, in [dev]): their tests skip, saying so, where it is missing.
needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                  reason="MuJoCo is not installed: pip install -e '.[mujoco]'")


def require_renderer() -> str:
    """The first of EGL and OSMesa that starts a context here (ddpg.envs.gl_platform's own probe);
    skips the calling test where neither does."""
    from ddpg.envs.gl_platform import PLATFORMS, why_not

    for platform in PLATFORMS:
        if why_not(platform.name) is None:
            return platform.label
    pytest.skip("neither EGL nor OSMesa starts here: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri (or libosmesa6)")

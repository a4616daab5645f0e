"""The ray backend through the CLI: a sweep on a real local Ray, a bad --address, no Ray."""

import json
from pathlib import Path

import pytest

from conftest import TINY, run_cli
from test_sweep import SMALL_GRID, check_small_sweep

pytestmark = pytest.mark.slow  # sweeps on Ray


@pytest.fixture
def grid_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL_GRID)
    return path


def test_ray_sweep_stores_every_trial(runs_dir, grid_file):
    pytest.importorskip("ray")
    done = run_cli("sweep", str(grid_file), "--backend", "ray", "--workers", "2", "--steps", "2000", "--json",
                   *TINY, runs_dir=runs_dir)
    check_small_sweep(runs_dir, done)  # also: Tune printed nothing else to stdout
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert {line["trial"] for line in lines if line["event"] == "episode"} == {0, 1, 2, 3}
    assert list((runs_dir / "ray").iterdir()), "Tune's experiment lives in the runs folder"


@pytest.mark.parametrize("address, message", [
    ("127.0.0.1:1", "--address 127.0.0.1:1: no Ray cluster answers there"),
    ("nonsense", "--address nonsense: give auto or HOST:PORT"),
])
def test_a_bad_address_exits_2_and_writes_nothing(runs_dir, address, message):
    pytest.importorskip("ray")
    done = run_cli("sweep", "seed-figure1", "--backend", "ray", "--address", address, runs_dir=runs_dir, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not runs_dir.exists()


def test_without_ray_the_message_says_how_to_install(runs_dir, tmp_path, monkeypatch):
    blocked = tmp_path / "no-ray" / "ray"  # found before site-packages: `import ray` fails as if absent
    blocked.mkdir(parents=True)
    (blocked / "__init__.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    monkeypatch.setenv("PYTHONPATH", str(blocked.parent))
    done = run_cli("sweep", "seed-figure1", "--backend", "ray", runs_dir=runs_dir)
    assert done.returncode == 2, done.stderr
    assert "pip install 'ddpg-tui[ray]'" in done.stderr
    assert not runs_dir.exists()

"""A regular install: the wheel, installed into a fresh venv and run from a folder outside the
checkout, carries the presets and grids and trains from them."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT, TINY

pytestmark = pytest.mark.slow  # builds a wheel into a fresh venv

# What never belongs in the copy the wheel is built from (pip builds in the tree it is given).
NOT_SOURCES = shutil.ignore_patterns(".git", ".venv", "runs", "build", "dist", "*.egg-info", "__pycache__",
                                     ".pytest_cache", ".hypothesis")
SHIPPED_PRESETS = sorted(p.stem for p in (ROOT / "presets").glob("*.toml"))


def outside_the_checkout() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DDPG_TUI_PRESETS_DIR")}


def check_call(*args, **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300, **kwargs)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    source = tmp_path_factory.mktemp("source") / "ddpg-tui"
    shutil.copytree(ROOT, source, ignore=NOT_SOURCES)
    out = tmp_path_factory.mktemp("wheel")
    check_call(sys.executable, "-m", "pip", "wheel", "--quiet", "--disable-pip-version-check", "--no-deps",
               "--no-build-isolation", "--wheel-dir", out, source)
    return next(out.glob("*.whl"))


@pytest.fixture(scope="module")
def fresh_venv(wheel, tmp_path_factory) -> Path:
    """A venv holding the wheel and nothing of the checkout. Its dependencies (pip among them)
    are this venv's, each linked into one folder on its path, leaving out this project's own
    install and the .pth files (the editable install's finder among them), so that pip
    installs the wheel and resolves its requirements offline."""
    home = tmp_path_factory.mktemp("venv")
    venv.create(home, with_pip=False)
    python = home / "bin" / "python"
    site = Path(check_call(python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))").stdout.strip())
    deps = home / "dependencies"
    deps.mkdir()
    for folder in {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}:
        for entry in Path(folder).iterdir():
            own = entry.name in ("ddpg", "app") or entry.name.startswith(("ddpg_tui", "__editable__"))
            if not own and entry.suffix != ".pth" and not (deps / entry.name).exists():
                (deps / entry.name).symlink_to(entry)
    (site / "dependencies.pth").write_text(f"{deps}\n")
    check_call(python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-index",
               "-c", ROOT / "constraints.txt", wheel)
    return home


@pytest.fixture
def cli(fresh_venv, tmp_path):
    """Run the fresh venv's ddpg-tui from an empty folder outside the checkout."""
    env = outside_the_checkout() | {"DDPG_TUI_RUNS_DIR": str(tmp_path / "runs"), "COLUMNS": "120"}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(fresh_venv / "bin" / "ddpg-tui"), *args], capture_output=True, text=True,
                              timeout=300, env=env, cwd=tmp_path)
    return run


def test_the_wheel_carries_every_module_the_presets_and_the_grids(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(ROOT).as_posix() for package in ("ddpg", "app") for pattern in ("*.py", "*.tcss")
               for p in (ROOT / package).rglob(pattern)}
    presets = {"ddpg/_presets/" + p.relative_to(ROOT / "presets").as_posix()
               for p in (ROOT / "presets").rglob("*.toml")}
    assert "ddpg/_presets/grids/seed-figure1.toml" in presets
    assert modules | presets <= names
    assert not any(name.startswith(("bench/", "tests/", "presets/")) for name in names)


def test_the_installed_package_is_the_wheel_not_the_checkout(fresh_venv):
    python = fresh_venv / "bin" / "python"
    where = check_call(python, "-c", "import ddpg, app; from ddpg.configuration.presets import presets_dir; "
                                     "print(ddpg.__file__, app.__file__, presets_dir(), sep='\\n')",
                       cwd=fresh_venv, env=outside_the_checkout())
    for path in where.stdout.split():
        assert Path(path).is_relative_to(fresh_venv), where.stdout


def test_presets_lists_every_shipped_preset(cli):
    out = cli("presets", "--json")
    assert out.returncode == 0, out.stderr
    assert sorted(json.loads(line)["name"] for line in out.stdout.splitlines()) == SHIPPED_PRESETS


def test_a_shipped_preset_trains_an_episode(cli):
    out = cli("run", "--preset", "pendulum-uniform", "--no-ui", "--episodes", "1", "--json", *TINY)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.splitlines()[-1])["status"] == "finished", out.stdout


def test_a_shipped_grid_sweeps_one_seed(cli):
    out = cli("sweep", "fig1-claims", "--seeds", "1", "--episodes", "1", "--no-ui", "--json", *TINY)
    assert out.returncode == 0, out.stderr
    finished = [line["configuration"] for line in map(json.loads, out.stdout.splitlines())
                if line["event"] == "finished" and line["status"] == "finished"]
    configurations = tomllib.loads((ROOT / "presets/grids/fig1-claims.toml").read_text())["axes"][0]["values"]
    assert len(finished) == len(set(finished)) == len(configurations), out.stdout


def test_bench_says_it_needs_a_checkout(cli):
    out = cli("bench")
    assert out.returncode == 2 and "needs a source checkout" in out.stderr, out.stderr

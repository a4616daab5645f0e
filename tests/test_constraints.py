"""constraints.txt pins the whole tested stack: every distribution installed beside the
project, at the version installed (``make constraints`` writes it; docs/cli.md#installing).
Reads package metadata only: no process, fast."""

import sysconfig
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from conftest import ROOT
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

CONSTRAINTS = ROOT / "constraints.txt"
PROJECT = canonicalize_name(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["name"])
NOT_PINNED = {PROJECT, "pip"}  # the editable project itself, and the venv's own installer


def _pins() -> dict[str, Requirement]:
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            requirement = Requirement(line)
            assert canonicalize_name(requirement.name) not in pins, f"{requirement.name} is pinned twice"
            pins[canonicalize_name(requirement.name)] = requirement
    return pins


SITE = {Path(sysconfig.get_paths()[key]).resolve() for key in ("purelib", "platlib")}


def _installed() -> dict[str, tuple[str, str]]:
    """(name, version) of each distribution pip installed in this environment's site-packages,
    the first of its name: not the copies a package vendors on sys.path once imported (Ray puts
    its own psutil and colorama there, so the test would depend on what ran before it)."""
    out: dict[str, tuple[str, str]] = {}
    for dist in metadata.distributions():
        if Path(dist.locate_file("")).resolve() in SITE:
            out.setdefault(canonicalize_name(dist.metadata["Name"]), (dist.metadata["Name"], dist.version))
    return out


@pytest.mark.skipif(not CONSTRAINTS.exists(), reason="no constraints.txt beside the tests (not a checkout)")
def test_constraints_pin_every_installed_distribution_at_its_installed_version():
    pins = _pins()
    for key, requirement in pins.items():
        (spec,) = requirement.specifier  # one exact pin a line, for a fresh install to resolve to it
        assert spec.operator == "==" and "+" not in spec.version, f"{requirement}: pin name==version, no local label"
    installed = {key: nv for key, nv in _installed().items() if key not in NOT_PINNED}
    unpinned = [f"{name}=={version}" for key, (name, version) in sorted(installed.items()) if key not in pins]
    # '==2.13.0' holds for the local build 2.13.0+cpu, as it does for pip.
    other = [f"{name} {version} installed, constraints.txt has {pins[key]}"
             for key, (name, version) in sorted(installed.items())
             if key in pins and not pins[key].specifier.contains(version, prereleases=True)]
    assert not unpinned and not other, (
        "constraints.txt is not the installed stack (`make constraints` writes it from .venv):\n"
        + "\n".join([*(f"not pinned: {pin}" for pin in unpinned), *other]))

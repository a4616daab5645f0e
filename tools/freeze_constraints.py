"""Write constraints.txt: every distribution the running Python holds, as ``name==version``.

Run by ``make constraints`` with .venv's Python, after an install of ``.[dev]`` that is to
become the tested stack (``.venv/bin/pip install -e '.[dev]'``, say, after a range in
pyproject.toml changed). Left out: the project itself and pip (the venv's own installer).
A local version label is dropped (torch ``2.13.0+cpu`` is pinned ``torch==2.13.0``): the pin
fixes the version, and any build of it satisfies it. The comment block at the top of the
file is kept as it is.
"""

from __future__ import annotations

import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
CONSTRAINTS = ROOT / "constraints.txt"
LEFT_OUT = {canonicalize_name(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["name"]), "pip"}


def pins() -> list[str]:
    """``name==version`` of each installed distribution but ``LEFT_OUT``, the first of each
    name on sys.path (the one imported), sorted by name."""
    found: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        key = canonicalize_name(name)
        if key not in LEFT_OUT and key not in found:
            found[key] = f"{name}=={Version(dist.version).public}"
    return [found[key] for key in sorted(found)]


def header(path: Path) -> list[str]:
    """The comment lines that open ``path`` (none where there is no such file)."""
    lines = path.read_text().splitlines() if path.exists() else []
    out = []
    for line in lines:
        if line and not line.startswith("#"):
            break
        out.append(line)
    return [line for line in out if line]


def main() -> int:
    pinned = pins()
    CONSTRAINTS.write_text("\n".join(header(CONSTRAINTS) + pinned) + "\n")
    print(f"{CONSTRAINTS.name}: {len(pinned)} pins, from {sys.prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

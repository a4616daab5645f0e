"""The source a run trains with, as its provenance records it: the git commit of the project's
checkout and whether its working tree had changes.

The checkout is the folder above the ``ddpg`` package, and only where it holds ``.git`` (a
folder, or a file in a worktree): an installed wheel has none, even in a venv inside some
checkout. One ``git status`` answers both, with a timeout; without a checkout or git the
commit is ``"unknown"`` and ``dirty`` None, never an error.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[2]
UNKNOWN = "unknown"
TIMEOUT_S = 10.0
# Where these are set (a git hook, say), git would read another repository than the one asked.
_REDIRECTS = ("GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE")


def checkout_state(root: Path = PROJECT_ROOT, exclude: Path | None = None) -> dict[str, object]:
    """``commit`` (HEAD's full sha) and ``dirty`` (whether ``git status --porcelain`` lists any
    tracked change or untracked, unignored file) of the checkout at ``root``; a change under
    ``exclude`` (the run store's folder, where it lies in the tree) is not counted."""
    unknown = {"commit": UNKNOWN, "dirty": None}
    if not (root / ".git").exists():
        return unknown
    command = ["git", "--no-optional-locks", "-C", str(root), "status", "--porcelain=v2", "--branch"]
    inside = _inside(exclude, root)
    if inside:
        command += ["--", ".", f":(exclude,literal){inside}"]
    env = {k: v for k, v in os.environ.items() if k not in _REDIRECTS}
    try:
        out = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, env=env,
                             stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):  # no git, or it hung
        return unknown
    lines = out.stdout.splitlines()
    commit = next((line.split()[2] for line in lines if line.startswith("# branch.oid ")), None)
    if out.returncode != 0 or commit is None or commit == "(initial)":  # not a repository, or no commit yet
        return unknown
    return {"commit": commit, "dirty": any(not line.startswith("#") for line in lines)}


def _inside(path: Path | None, root: Path) -> str | None:
    """``path`` relative to ``root`` where it lies strictly inside it, in git's spelling."""
    if path is None:
        return None
    try:
        relative = Path(path).resolve().relative_to(root.resolve())
    except (OSError, ValueError):
        return None
    return relative.as_posix() if relative.parts else None

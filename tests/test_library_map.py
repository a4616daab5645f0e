"""The shape of ddpg/: a few rooms, each on the map of docs/library.md, and `import ddpg` giving
its public names without loading torch or gymnasium."""

import re
import subprocess
import sys
from pathlib import Path

import ddpg

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ddpg"


def _rooms() -> set[str]:
    return {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file() and not p.name.startswith("_")}


def test_ddpg_has_a_few_rooms_at_its_top_level():
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert len(modules | _rooms()) <= 8, sorted(modules | _rooms())


def test_every_room_has_a_docstring_and_a_row_on_the_map():
    page = (ROOT / "docs" / "library.md").read_text()
    mapped = set(re.findall(r"^\| `(\w+)/` \|", page, flags=re.M))
    assert mapped == _rooms()
    for room in _rooms():
        doc = (PACKAGE / room / "__init__.py").read_text()
        assert doc.startswith('"""') and len(doc.strip().strip('"')) > 20, room


def test_import_ddpg_names_the_public_api_lazily():
    script = ("import sys, ddpg\n"
              "assert not {'torch', 'gymnasium'} & set(sys.modules), 'imported eagerly'\n"
              "from ddpg.configuration.models import RunConfig\n"
              "from ddpg.run.trainer import train\n"
              "assert ddpg.RunConfig is RunConfig and ddpg.train is train\n"
              "print(sorted(ddpg.__all__))")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "make_buffer" in out.stdout and "load_preset" in out.stdout
    try:
        ddpg.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("an unknown name must raise AttributeError")

"""docs/results regenerates from its frozen numbers: every study folder holds what made its
result, and every table (each folder's tables.md, the blocks of README.md) is what
docs/results/regenerate.py computes from the folder's runs.csv, byte for byte."""

import importlib.util
import shutil
import sys
from pathlib import Path


RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
FROZEN = ("analysis.toml", "runs.csv", "constraints.txt", "provenance.toml")


def _regenerate():
    spec = importlib.util.spec_from_file_location("regenerate", RESULTS / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["regenerate"] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _studies() -> list[Path]:
    return sorted(p for p in RESULTS.iterdir() if p.is_dir())


def test_every_study_folder_holds_what_made_its_result():
    assert len(_studies()) >= 7
    for study in _studies():
        missing = [name for name in FROZEN if not (study / name).is_file()]
        assert not missing, f"{study.name}: {missing}"
        assert any(study.glob("configs/*.toml")) or (study / "preset.toml").is_file(), study.name
        assert (study / "tables.md").is_file(), study.name


def test_every_table_regenerates_byte_for_byte_from_the_frozen_numbers():
    regenerate = _regenerate()
    assert regenerate.stale_files() == []
    readme = (RESULTS / "README.md").read_text(encoding="utf-8")
    assert readme.count("<!-- table: ") >= 6  # the write-up quotes the generated tables, not copies


def test_a_changed_number_makes_its_tables_stale(tmp_path):
    regenerate = _regenerate()
    root = tmp_path / "results"
    shutil.copytree(RESULTS, root)
    runs = root / "fig1-claims" / "runs.csv"
    lines = runs.read_text(encoding="utf-8").splitlines(keepends=True)
    cells = lines[41].split(",")  # a stratified run: its AUC one return lower
    cells[4] = repr(float(cells[4]) - 1.0)
    lines[41] = ",".join(cells)
    runs.write_text("".join(lines), encoding="utf-8")
    assert {str(p) for p in regenerate.stale_files(root)} >= {"fig1-claims/tables.md", "README.md"}

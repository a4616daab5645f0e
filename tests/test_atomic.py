"""atomic_write: all or nothing, with the permissions a plain open() would give."""

import os
import stat

import pytest

from ddpg.checkpoints.atomic import atomic_write


def test_a_written_file_has_the_umask_permissions_and_no_temp_file_stays(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "out.csv", "w") as f:
            f.write("a,b\n")
    finally:
        os.umask(old)
    assert (tmp_path / "out.csv").read_text() == "a,b\n"
    assert stat.S_IMODE((tmp_path / "out.csv").stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_an_error_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target, "w") as f:
            f.write("new")
            raise RuntimeError("boom")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.csv"]

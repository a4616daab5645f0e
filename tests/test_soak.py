"""The fault soak's short mode through its entry point, `python -m bench.soak --short`:
a local sweep's driver and a training child killed with kill -9, a dashboard killed, each
resumed, then nothing lost. Outside `make test`: `make soak-short` runs it (CI does), the
full mode (`make soak`) runs by hand; its report is in docs/reliability.md."""

import re
import subprocess
import sys

import pytest
from conftest import ROOT

from bench.soak import SHORT
from bench.soak_checks import EPISODE_LENGTH


@pytest.mark.slow
@pytest.mark.soak
def test_the_short_soak_survives_its_kills_and_loses_nothing(tmp_path):
    done = subprocess.run([sys.executable, "-m", "bench.soak", "--short", "--seed", "1", "--dir", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=540)
    assert done.returncode == 0, done.stdout + done.stderr
    report = done.stdout.splitlines()
    assert sum(line.startswith("  kill ") for line in report) == SHORT.kills
    assert sum(line.startswith("  dashboard kill ") for line in report) == SHORT.dashboard_kills
    assert f"kills survived: {SHORT.kills + SHORT.dashboard_kills}" in report
    runs = 2 * SHORT.seeds + SHORT.dashboard_kills  # the sweep's trials, and a dashboard run per kill
    assert f"episodes checked: {runs * SHORT.steps // EPISODE_LENGTH}" in report
    restarts = next(re.fullmatch(r"restarts after a kill: (\d+), (\d+) from a checkpoint.*", line) for line in report
                    if line.startswith("restarts after a kill"))
    assert int(restarts[2]) >= 1, "no resume continued from a checkpoint"

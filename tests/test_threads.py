"""train.threads = "auto": the cores a lone run may use, for networks wide enough to split;
the count a run resolved is recorded, kept by its checkpoint and written into its config file."""

import subprocess
import sys
import time

import pytest
import torch
from sweep_helpers import GRID

from app.sweeps.local import LocalPool
from app.sweeps.records import TrialRow
from ddpg.checkpoints.files import LATEST, load_checkpoint
from ddpg.configuration.builder import build_config
from ddpg.configuration.models import RunConfig
from ddpg.run.provenance import reproducing_config
from ddpg.run import threads as run_threads
from ddpg.run.threads import AUTO_CAP, AUTO_MIN_WIDTH, busy_cores, resolve_threads, usable_cores
from ddpg.run.trainer import Trainer


@pytest.fixture
def cores(monkeypatch):
    """Set how many cores the process may use, through OMP_NUM_THREADS, on a machine whose
    other processes leave every core idle (the suite's own workers would not)."""
    def set_to(n: int | str) -> None:
        monkeypatch.setenv("OMP_NUM_THREADS", str(n))
    monkeypatch.setattr(run_threads, "busy_cores", lambda: 0)
    yield set_to
    torch.set_num_threads(1)  # as conftest leaves it


def test_auto_takes_the_usable_cores_up_to_the_cap_for_wide_networks_and_one_for_narrow(cores):
    cores(3)
    assert resolve_threads("auto", [256, 256]) == 3
    assert resolve_threads("auto", [64, AUTO_MIN_WIDTH]) == 3
    assert resolve_threads("auto", [AUTO_MIN_WIDTH - 1]) == 1
    cores(64)
    assert resolve_threads("auto", [256, 256]) == AUTO_CAP
    assert resolve_threads(7, [16]) == 7  # a count is used as it is
    cores("not a number")  # ignored: the affinity mask counts
    assert usable_cores() >= 1 and resolve_threads("auto", [256]) == min(AUTO_CAP, usable_cores())


def test_auto_leaves_the_busy_cores_to_the_processes_that_use_them(cores):
    cores(4)
    assert resolve_threads("auto", [256], busy=1) == 3
    assert resolve_threads("auto", [256], busy=3) == 1
    assert resolve_threads("auto", [256], busy=9) == 1
    assert resolve_threads(2, [256], busy=9) == 2  # a count is used as it is


def test_busy_cores_sees_other_processes_that_spin():
    spin = [sys.executable, "-c", "import time\nend = time.time() + 30\nwhile time.time() < end: pass"]
    hogs = [subprocess.Popen(spin) for _ in range(2)]
    try:
        time.sleep(0.5)
        assert busy_cores() >= 2
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def _config(threads="auto") -> RunConfig:
    return RunConfig.model_validate({
        "agent": {"hidden": [AUTO_MIN_WIDTH], "batch_size": 32},
        "buffer": {"size": 1000},
        "train": {"steps": 400, "warmup_steps": 100, "eval_every": 400, "eval_episodes": 1,
                  "final_eval_episodes": 1, "checkpoint_every": 1, "threads": threads},
    })


def test_a_run_keeps_the_count_it_resolved_through_its_checkpoint_on_any_machine(cores, tmp_path):
    cores(2)
    events = list(Trainer(_config(), tmp_path).run())
    assert events[0].provenance["threads"] == 2
    config, meta, tensors = load_checkpoint(tmp_path / LATEST)
    assert meta["threads"] == 2
    cores(1)  # resumed where "auto" would give one thread
    resumed = Trainer.restored(config, meta, tensors, tmp_path)
    assert resumed.threads == 2 and torch.get_num_threads() == 2
    assert resumed.run_started().provenance["threads"] == 2
    assert reproducing_config(config, events[0].provenance).train.threads == 2  # runs/RUN_ID/config.toml


def test_a_sweep_trial_trains_on_one_thread_whatever_its_config_says(tmp_path):
    config = build_config(GRID["base"], {"train": {"threads": "auto"}})
    trial = TrialRow(0, "uniform", 0, "run-0", "pending", 0, 0, None, None, config.model_dump_json())
    assert LocalPool(None, [trial], workers=1)._config(trial).train.threads == 1

"""Process-wide settings of a training process: freed memory stays in the heap."""

import platform
import subprocess
import sys

import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow  # a training process of its own

# Fused updates in a fresh process; prints page faults per update. Without keep_freed_memory
# glibc hands the temporaries' pages back to the kernel and faults them in again: 30-400 per
# update for one agent measured here.
_FAULTS = """
import resource, sys, torch
from ddpg.configuration.models import AgentConfig
from ddpg.algorithm.build import make_fused
from ddpg.run.process import keep_freed_memory
k = int(sys.argv[2])
if sys.argv[1] == "keep":
    assert keep_freed_memory(k)
torch.set_num_threads(1)
agent = make_fused(3, 1, [AgentConfig(hidden=[256, 256], batch_size=256)] * k)
batch = (torch.randn(k, 256, 3), torch.rand(k, 256, 1) * 2 - 1, torch.randn(k, 256), torch.randn(k, 256, 3),
         torch.zeros(k, 256))
for _ in range(20):
    agent.update(*batch)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(200):
    agent.update(*batch)
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 200)
"""


def _faults_per_update(mode: str, members: int) -> float:
    proc = subprocess.run([sys.executable, "-c", _FAULTS, mode, str(members)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return float(proc.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
@pytest.mark.parametrize("members", [1, 4])
def test_updates_stop_faulting_pages_in_once_freed_memory_is_kept(members):
    assert _faults_per_update("keep", members) < 2 * members

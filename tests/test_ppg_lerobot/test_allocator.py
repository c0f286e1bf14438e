"""Freed memory kept for reuse: with it, a training step's large activations stop being faulted in afresh
every step (counted in page faults, which do not depend on the machine's load)."""

import json
import os
import subprocess
import sys

import pytest

STEPS = """
import json, resource, sys, torch
from ppg_lerobot.allocator import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else False
torch.set_num_threads(1)
conv = torch.nn.Conv2d(16, 16, 3, padding=1)
x = torch.randn(8, 16, 256, 256, requires_grad=True)  # 32 MiB: above glibc's largest default mmap threshold
for _ in range(2):  # warm up
    conv(x).relu().sum().backward()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(4):
    conv(x).relu().sum().backward()
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 4
print(json.dumps({"kept": kept, "faults_per_step": faults, "pages_of_x": x.numel() * 4 / 4096}))
"""


def steps(mode: str, **env: str) -> dict:
    environment = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}
    done = subprocess.run(
        [sys.executable, "-c", STEPS, mode], capture_output=True, text=True, env={**environment, **env}, check=True
    )
    return json.loads(done.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_step_reuses_its_freed_activations_instead_of_faulting_them_in_again():
    default, kept = steps("default"), steps("keep")
    assert kept["kept"] and not default["kept"]
    # by default every step maps its activations afresh: several times x's pages faulted in a step
    assert default["faults_per_step"] > 4 * default["pages_of_x"]
    assert kept["faults_per_step"] < default["pages_of_x"]  # reused: under one tensor's worth


def test_the_users_own_malloc_settings_are_left_as_they_are():
    assert not steps("keep", MALLOC_TRIM_THRESHOLD_="0")["kept"]
    assert not steps("keep", GLIBC_TUNABLES="glibc.malloc.hugetlb=1")["kept"]

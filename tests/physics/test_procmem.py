"""clutch_rig.procmem.keep_freed_memory: a process that allocates, fills and frees
simulation-sized blocks again and again touches new pages only the first time (glibc's mallopt,
run in a fresh interpreter so that this test process keeps its own settings)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import clutch_rig

_CHILD = """
import json, resource, sys
import numpy as np
from clutch_rig.procmem import keep_freed_memory
on = keep_freed_memory() if sys.argv[1] == "keep" else None
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
def point():  # three 8 MiB blocks filled, then freed: a recorded shift's buffer and result
    blocks = [np.ones(2**20) for _ in range(3)]
    del blocks
point()
f0 = faults()
for _ in range(5):
    point()
print(json.dumps({"on": on, "faults_per_point": (faults() - f0) / 5}))
"""


def _child(mode: str) -> dict[str, float | bool | None]:
    # the package this test imports (the source tree under pytest), for the child too
    src = str(Path(clutch_rig.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [src, *filter(None, [os.environ.get("PYTHONPATH")])])}
    out = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True,
                         timeout=120, check=True, env=env)
    doc: dict[str, float | bool | None] = json.loads(out.stdout)
    return doc


def test_freed_blocks_are_reused_without_new_pages() -> None:
    keep = _child("keep")
    if keep["on"] is False:
        pytest.skip("this C library has no mallopt thresholds (not glibc)")
    # a point touches 3 x 8 MiB = 6144 pages of 4 KiB; with the thresholds the freed blocks are
    # reused from the heap, so (nearly) none of them is new. glibc's defaults give part of the
    # 24 MiB back when they are freed (its trim threshold follows its dynamic mmap threshold:
    # twice the largest block freed so far, 16 MiB here): ~1100 new pages a point with Debian
    # 12's glibc 2.36, measured; > 500 is asked, so that the setting is seen to matter
    default = _child("default")
    assert keep["faults_per_point"] < 200, keep
    assert default["faults_per_point"] > 500, default
    assert _child("keep")["on"] is True

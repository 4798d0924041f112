"""Taichi starts once per test process, on the CPU; kernels compile once and are reused."""
import os

import pytest

from taichi_sph import runtime

# The suite runs as two processes on the cores (pytest-xdist). Their CPU workers are left to the
# scheduler: held to cores, each process's workers shared both cores with the other's, and the suite
# took 373 s instead of 352. test_runtime.py checks the pinning in a process of its own.
os.environ.setdefault(runtime.PIN_ENV, "0")
runtime.init("cpu")

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def skip_or_fail(reason: str):
    """Skip locally; in CI a missing capability is a failure, never a silent skip."""
    if IN_CI:
        pytest.fail(f"{reason} (CI=true: this test must run here)")
    pytest.skip(reason)

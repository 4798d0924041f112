"""Taichi starts once per test process, on the CPU; kernels compile once and are reused."""
import os

import pytest

from taichi_sph import runtime

runtime.init("cpu")

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def skip_or_fail(reason: str):
    """Skip locally; in CI a missing capability is a failure, never a silent skip."""
    if IN_CI:
        pytest.fail(f"{reason} (CI=true: this test must run here)")
    pytest.skip(reason)

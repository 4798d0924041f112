"""The core on a GPU backend: Vulkan, which Mesa's lavapipe provides without a GPU.

No kernel may rely on CPU-only behaviour. CI has lavapipe, so there a missing Vulkan fails.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import skip_or_fail

HERE = Path(__file__).resolve().parent


def run_check(arch):
    env = {**os.environ, "XDG_RUNTIME_DIR": os.environ.get("XDG_RUNTIME_DIR", "/tmp")}
    out = subprocess.run([sys.executable, str(HERE / "backend_check.py"), arch], capture_output=True,
                         text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def vulkan():
    result = run_check("vulkan")
    if result["arch"] != "vulkan":
        skip_or_fail("no Vulkan driver here (install mesa-vulkan-drivers libvulkan1)")
    return result


def test_scan_and_grid_on_vulkan(vulkan):
    assert vulkan["scan_ok"], "prefix sum differs from numpy.cumsum on Vulkan"
    assert vulkan["grid_ok"], "neighbour search differs from brute force on Vulkan"


def test_vulkan_steps_like_cpu(vulkan):
    # Same scene, 100 steps: the backends round differently, but only in the last bits.
    cpu = run_check("cpu")
    x_cpu, x_gpu = np.array(cpu["x"]), np.array(vulkan["x"])
    assert x_cpu.shape == x_gpu.shape
    assert np.abs(x_cpu - x_gpu).max() < 1e-3 * 0.01  # a thousandth of the spacing
    # The statistics come back from the reduction kernel as a vector: the same on both.
    assert cpu["stats"].keys() == vulkan["stats"].keys()
    for key, value in cpu["stats"].items():
        assert vulkan["stats"][key] == pytest.approx(value, rel=1e-3, abs=1e-6), key


def test_vulkan_runs_flip_like_cpu(vulkan):
    # 20 steps of flip: parallel sweeps and atomic scatter on Vulkan, serial ones on the CPU, so the
    # sums are added in another order, and the flow amplifies that round-off (measured: 0.17% of a
    # spacing after 20 steps with the PBF separation, 1.1% with the push and the swell band, growing
    # about 2x a step at the front); a wrong kernel on one backend would be off by whole spacings.
    x_cpu, x_gpu = np.array(run_check("cpu")["x_flip"]), np.array(vulkan["x_flip"])
    assert x_cpu.shape == x_gpu.shape
    assert np.abs(x_cpu - x_gpu).max() < 0.05 * 0.01

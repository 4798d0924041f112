"""Runs that end early keep their outputs valid: a divergence (exit 3) and Ctrl-C (exit 130)."""
import csv
import json
import signal
import time

import numpy as np
import pytest

from cli_helpers import popen, taichi_sph, tiny_2d, video_info


def rows(path):
    try:
        with open(path) as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        return []


@pytest.mark.parametrize("fault,what", [("nan", "non-finite"), ("outside", "outside the domain")])
def test_divergence_stops_with_exit_3_and_valid_outputs(tmp_path, fault, what):
    # debug.fault breaks the state on purpose at the first frame from step 150 (frame 4 here): every
    # scene that passes validation is stable, so a real blow-up cannot be ordered from the config.
    scene = tmp_path / "scene.toml"
    scene.write_text(tiny_2d(debug__fault=fault, debug__fault_step=150))
    out = tmp_path / "out"
    result = taichi_sph("run", scene, "--out", out, "--quiet")
    assert result.returncode == 3, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    step = summary["steps"]
    assert f"at step {step} " in errors[0] and f"t = {summary['sim_time']:.6g} s" in errors[0]
    assert what in errors[0]
    # Everything before the fault is there and readable: stats rows, a playable video, the final state.
    frames = rows(out / "stats.csv")
    assert len(frames) == summary["frames"] >= 3 and int(frames[-1]["step"]) < step
    info = video_info(out / "video.mp4")
    assert info["frames"] == len(frames) and not info["decode_errors"]
    final = np.load(out / "final_state.npz")
    assert int(final["step"]) == step and final["x"].shape == (summary["particles"], 2)


def test_ctrl_c_stops_with_exit_130_and_a_playable_video(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(tiny_2d(simulation__duration=60.0))  # far longer than the test waits
    out = tmp_path / "out"
    proc = popen("run", scene, "--out", out)
    deadline = time.time() + 120
    while len(rows(out / "stats.csv")) < 4 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["steps"]
    frames = rows(out / "stats.csv")
    info = video_info(out / "video.mp4")
    assert info["codec"] == "h264" and info["frames"] == len(frames) >= 4
    assert not info["decode_errors"]
    assert np.load(out / "final_state.npz")["x"].shape[0] == summary["particles"]

"""`taichi-sph batch`: cartesian sweeps in worker processes, shards, resume, summary.csv."""
import csv
import json
import os
import signal
import time

import pytest

from cli_helpers import error_line, popen, taichi_sph, tiny_2d

VISCOSITIES = [2.0, 4.0, 8.0]
RESTITUTIONS = [0.0, 0.5]
NAMES = [f"viscosity={v:g}_restitution={r:g}" for v in VISCOSITIES for r in RESTITUTIONS]


def write_sweep(folder, duration=0.1, **extra):
    (folder / "scene.toml").write_text(tiny_2d(simulation__duration=duration, output__video=False))
    lines = ['base = "scene.toml"', "[sweep]", f'"fluid.viscosity" = {VISCOSITIES}',
             f'"boundary.restitution" = {RESTITUTIONS}']
    for key, value in extra.items():
        lines.append(f"{key} = {value}")
    (folder / "sweep.toml").write_text("\n".join(lines) + "\n")
    return folder / "sweep.toml"


def summary_rows(out):
    with open(out / "summary.csv") as f:
        return list(csv.DictReader(f))


def status(out, name):
    try:
        return json.loads((out / name / "summary.json").read_text())["status"]
    except FileNotFoundError:
        return None


def test_a_shard_runs_every_nth_run_and_the_rest_resumes(tmp_path):
    sweep = write_sweep(tmp_path)
    out = tmp_path / "out"
    first = taichi_sph("batch", sweep, "--out", out, "--shard", "1/4", "--quiet")
    assert first.returncode == 0, first.stderr
    # Runs 1 and 5 of the six (0-based), nothing else.
    assert [n for n in NAMES if status(out, n)] == [NAMES[1], NAMES[5]]
    table = summary_rows(out)
    assert [r["name"] for r in table] == NAMES  # a row per run of the sweep, shards or not
    assert [r["status"] for r in table] == ["not run", "ok", "not run", "not run", "not run", "ok"]
    assert table[1]["fluid.viscosity"] == "2.0" and table[1]["boundary.restitution"] == "0.5"
    assert int(table[1]["particles"]) == 240 and float(table[1]["particle_steps_per_second"]) > 0
    done_at = {n: os.path.getmtime(out / n / "summary.json") for n in (NAMES[1], NAMES[5])}
    # The whole sweep, two at a time: only the four missing runs run.
    second = taichi_sph("batch", sweep, "--out", out, "--jobs", "2")
    assert second.returncode == 0, second.stderr
    assert "2 already done, 4 to run" in second.stderr
    assert sum(f"] {n}: ok" in second.stderr for n in NAMES) == 4
    for name, mtime in done_at.items():
        assert os.path.getmtime(out / name / "summary.json") == mtime
    table = summary_rows(out)
    assert [r["status"] for r in table] == ["ok"] * 6
    # Each run is a full `run`: its config has the run's values.
    config = (out / NAMES[4] / "config.toml").read_text()
    assert "viscosity = 8.0" in config and "restitution = 0.0" in config


def test_an_interrupted_sweep_resumes_with_only_what_is_missing(tmp_path):
    sweep = write_sweep(tmp_path, duration=0.6)
    out = tmp_path / "out"
    proc = popen("batch", sweep, "--out", out, "--jobs", "1", start_new_session=True)
    deadline = time.time() + 180
    while status(out, NAMES[0]) != "ok" and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C at the terminal: the whole foreground group
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    done = [n for n in NAMES if status(out, n) == "ok"]
    assert NAMES[0] in done and len(done) < len(NAMES)
    statuses = [r["status"] for r in summary_rows(out)]
    assert statuses.count("ok") == len(done) and "running" not in statuses
    resumed = taichi_sph("batch", sweep, "--out", out, "--jobs", "2")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(done)} already done, {len(NAMES) - len(done)} to run" in resumed.stderr
    for name in done:
        assert f"] {name}:" not in resumed.stderr
    assert [r["status"] for r in summary_rows(out)] == ["ok"] * len(NAMES)


@pytest.mark.parametrize("sweep_text,args,fragments", [
    ('base = "nowhere.toml"\n[sweep]\n"fluid.viscosity" = [1.0]\n', [], ["base", "no such file"]),
    ('[sweep]\n"fluid.viscosity" = [1.0]\n', [], ["base", "expected the path of a scene TOML"]),
    ('base = "scene.toml"\nbasis = 1\n[sweep]\n"fluid.viscosity" = [1.0]\n', [], ["basis", "did you mean 'base'"]),
    ('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = []\n', [], ["sweep.fluid.viscosity", "non-empty list"]),
    ('base = "scene.toml"\n[sweep]\n"fluid.viscosty" = [1.0]\n', [], ["fluid.viscosty", "did you mean"]),
    ('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [1.0, -1.0]\n', [],
     ["sweep.toml", "fluid.viscosity", "≥ 0", "viscosity=-1"]),
    ('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [1.0]\n', ["--shard", "2/2"], ["--shard", "I/N"]),
    ('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [1.0]\n', ["--jobs", "0"], ["--jobs", "positive"]),
    ('base = "scene.toml"\n[sweep\n', [], ["invalid TOML", "line 2"]),
])
def test_bad_sweeps_are_one_error_line(tmp_path, sweep_text, args, fragments):
    (tmp_path / "scene.toml").write_text(tiny_2d())
    (tmp_path / "sweep.toml").write_text(sweep_text)
    line = error_line(taichi_sph("batch", tmp_path / "sweep.toml", "--out", tmp_path / "out", *args))
    for fragment in fragments:
        assert fragment in line, line
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())

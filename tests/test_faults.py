"""Fault injection: whatever the input, the disk or the signals do, no user file is lost, there is no
traceback and no hang. Bad input is exit 2 with one `error:` line; a disk or memory failure is exit 4
with one `error:` line naming the file, the outputs written so far left valid.

The sweep of every key with edge values runs in-process against config.resolve (no Taichi, no
subprocess per case); a handful of cases go through the command line too.
"""
import copy
import csv
import errno
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from taichi_sph import config
from taichi_sph.config import limits
from taichi_sph.config import tomllib  # tomli on Python 3.10
from taichi_sph.cli import main
from taichi_sph.errors import UserError
from taichi_sph.replay import FORMAT, VERSION, Replay, scene_fingerprint
from taichi_sph.io import files, outdir
from taichi_sph.config.keys import PARAMS, SOLVER_SECTIONS, TABLE_ARRAYS, format_value

from cli_helpers import error_line, popen, taichi_sph, tiny_2d, video_info


def rows(path):
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        return []


def whole_rows(path) -> list:
    """stats.csv's rows, asserting that the file ends with a whole row (no row cut off by a fault)."""
    text = path.read_bytes().decode()
    assert text == "" or text.endswith("\r\n"), text[-80:]
    table = rows(path)
    assert all(None not in r and all(v is not None for v in r.values()) for r in table), table[-1:]
    return table


def one_error(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    assert "Traceback" not in stderr
    return lines[0]


def wait_for_rows(path, count, proc, seconds=120):
    deadline = time.time() + seconds
    while len(rows(path)) < count and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()


def no_temporaries(folder):
    left = [p for p in folder.rglob("*") if ".tmp-" in p.name]
    assert not left, left


# --- the key table, every key, edge values (in-process) ---------------------------------------------
BASE = {
    "simulation": {"dim": 2, "duration": 0.5},
    "fluid": {"spacing": 0.02},
    "domain": {"lower": [0.0, 0.0], "upper": [1.0, 0.5]},
    "render": {"width": 160, "height": 80, "fps": 20.0},
    "block": [{"lower": [0.0, 0.0], "upper": [0.4, 0.24]}],
    "obstacle": [{"shape": "sphere", "center": [0.7, 0.1], "radius": 0.05}],
    "emitter": [{"position": [0.8, 0.4], "direction": [0.0, -1.0], "speed": 1.0, "size": 0.04}],
}
EDGE_VALUES = [0, -1, 1e-45, 1e30, 1e39, 10**20, 2**70, math.nan, math.inf, -math.inf, "text", True,
               [], [1.0, 2.0, 3.0, 4.0], [math.nan, 0.0], [1e39, 0.0], {"a": 1}]


def never_valid(value) -> bool:
    """Values no key may take: a float that f32 cannot hold, text, or a list or table of no key's
    shape. The outcome must be an error, never a scene. (A huge integer is a fine float.)"""
    if isinstance(value, float):
        return not limits.f32_number(value)
    return not isinstance(value, (bool, int))


# --set texts (TOML, as a shell passes them): the same edges, and shapes TOML alone can make.
SET_TEXTS = ["0", "-1", "1e39", "1e400", "-1e400", "nan", "inf", "99999999999999999999", '"text"',
             "true", "[]", "[[1]]", "[1e39, 0]", "{a = 1}", "", "3"]


def _raw_for(p):
    raw = copy.deepcopy(BASE)
    if p.section in SOLVER_SECTIONS:  # a solver's own keys, on a scene of that solver
        raw["simulation"]["solver"] = p.section
    return raw


def _set(raw, p, value):
    if p.section in TABLE_ARRAYS:
        raw[p.section][0][p.name] = value
        return f"{p.section}.0.{p.name}"
    raw.setdefault(p.section, {})[p.name] = value
    return p.key


def _outcome(resolve_it):
    """'ok' or the UserError; anything else (a traceback) fails the test."""
    try:
        cfg = resolve_it()
    except UserError as e:
        text = str(e)
        assert "\n" not in text and e.source and (e.key or e.source.startswith("--")), text
        return e
    # What check prints and run writes as config.toml resolves again, to the same scene.
    again = config.resolve(tomllib.loads(cfg.to_toml()), source=cfg.source)
    assert again.values == cfg.values
    return "ok"


def test_the_base_scene_is_valid():
    assert _outcome(lambda: config.resolve(copy.deepcopy(BASE), "base.toml")) == "ok"


def test_every_key_with_edge_values_is_a_scene_or_one_error_line(record_property):
    tried = errors = 0
    for p in PARAMS:
        for value in EDGE_VALUES:
            raw = _raw_for(p)
            key = _set(raw, p, copy.deepcopy(value))
            outcome = _outcome(lambda: config.resolve(raw, "scene.toml"))
            tried += 1
            if outcome != "ok":
                errors += 1
            elif never_valid(value):
                pytest.fail(f"{key} = {value!r} was accepted")
    record_property("cases", tried)
    print(f"\nkey sweep (file values): {tried} cases, {errors} refused with one error line, "
          f"{tried - errors} clean scenes")
    assert tried == len(PARAMS) * len(EDGE_VALUES)


def test_every_key_through_set_is_a_scene_or_one_error_line(tmp_path, record_property):
    tried = 0
    paths = {}
    for solver in ("muller03",) + SOLVER_SECTIONS:
        raw = copy.deepcopy(BASE)
        raw["simulation"]["solver"] = solver
        path = tmp_path / f"{solver}.toml"
        path.write_text(_toml(raw))
        paths[solver] = path
    for p in PARAMS:
        path = paths[p.section if p.section in SOLVER_SECTIONS else "muller03"]
        key = f"{p.section}.0.{p.name}" if p.section in TABLE_ARRAYS else p.key
        for text in SET_TEXTS:
            outcome = _outcome(lambda: config.load(path, [f"{key}={text}"]))
            tried += 1
            # (A bare nan is the word "nan", which debug.fault takes.)
            if text in ("1e39", "1e400", "-1e400", "[[1]]", "{a = 1}", "[1e39, 0]") and outcome == "ok":
                pytest.fail(f"--set {key}={text} was accepted")
    # Keys that are not keys, and shapes where a key goes: one line each, never a KeyError.
    for text in ["block=3", "block.0=3", "block.9.lower=[0, 0]", "block.x.lower=1", "simulation=3",
                 "simulation.gravity.x=1", "emitter.0.rate.x=1", "fluid=[1]", "=1", "noequals", "a.b=1",
                 "obstacle.0.radius={r = 1}", "simulation.steps=1e30"]:
        assert isinstance(_outcome(lambda: config.load(paths["muller03"], [text])), UserError), text
        tried += 1
    record_property("cases", tried)
    print(f"\nkey sweep (--set texts): {tried} cases, all a scene or one error line")


def test_a_table_where_a_table_array_goes_is_one_error_line(tmp_path):
    for text in ("[simulation]\ndim = 2\n[block]\nlower = [0, 0]\nupper = [0.5, 0.5]\n",
                 "block = 3\n[simulation]\ndim = 2\n"):
        path = tmp_path / "scene.toml"
        path.write_text(text)
        for overrides in ([], ["block.0.lower=[0, 0]"]):
            with pytest.raises(UserError, match="expected an array of tables"):
                config.load(path, overrides)


def _toml(raw: dict) -> str:
    lines = []
    for section, values in raw.items():
        if isinstance(values, list):
            for table in values:
                lines.append(f"[[{section}]]")
                lines += [f"{k} = {format_value(v)}" for k, v in table.items()]
        else:
            lines.append(f"[{section}]")
            lines += [f"{k} = {format_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


# --- absurd numbers: f32, bounded work, check and run agree ------------------------------------------
@pytest.mark.parametrize("overrides,key,fragment", [
    (["block.0.velocity=[1e39, 0]"], "block.0.velocity", "32-bit float range"),
    (["simulation.gravity=[0, -1e37]"], "fluid.stiffness", "32-bit float range"),
    (["simulation.duration=1e9"], "simulation.steps", "steps of"),
    (["simulation.steps=99999999999"], "simulation.steps", "99,999,999,999 steps"),
    (["simulation.steps=99999999999999999999"], "simulation.steps", "expected a 64-bit integer"),
    (["domain.lower=[1e6, 0]", "domain.upper=[1000001, 0.5]", "block.0.lower=[1e6, 0]",
      "block.0.upper=[1000000.4, 0.24]"], "fluid.spacing", "too fine for 32-bit positions"),
    (["fluid.rest_density=1e-30"], "fluid.spacing", "too small for 32-bit"),
])
def test_numbers_the_f32_fields_cannot_hold_are_refused_naming_the_key(overrides, key, fragment):
    scene = {k: v for k, v in BASE.items() if k not in ("emitter", "obstacle")}
    with pytest.raises(UserError) as e:
        raw = copy.deepcopy(scene)
        for text in overrides:
            config.apply_override(raw, *config.parse_override(text))
        config.resolve(raw, "scene.toml")
    assert e.value.key == key and fragment in str(e.value), str(e.value)


@pytest.mark.parametrize("solver,key,value", [
    ("muller03", "fluid.rest_density", 1e20), ("muller03", "fluid.smoothing_radius", 0.2),
    ("pbf", "pbf.relaxation", 1e30)])
def test_extreme_values_that_resolve_also_start(solver, key, value):
    """`check` ok means `run` starts: a few of the sweep's clean extremes, stepped. (All 57 were, once,
    by hand: a support of 1e30 m and pbf.scorr_k = 1e30 failed, and are refused now.)"""
    from taichi_sph.simulation import Scene

    raw = copy.deepcopy(BASE)
    raw["simulation"]["solver"] = solver
    section, name = key.split(".")
    raw.setdefault(section, {})[name] = value
    sim = Scene(config.resolve(raw, "scene.toml"))
    sim.advance(3)
    stats = sim.check()
    assert sim.step_count == 3 and math.isfinite(stats["max_speed"])


@pytest.mark.parametrize("key,value", [("fluid.smoothing_radius", 1e30), ("pbf.scorr_k", 1e30)])
def test_values_that_resolved_but_could_not_start_are_refused(key, value):
    raw = copy.deepcopy(BASE)
    raw["simulation"]["solver"] = "pbf"
    section, name = key.split(".")
    raw[section] = {**raw.get(section, {}), name: value}
    with pytest.raises(UserError) as e:
        config.resolve(raw, "scene.toml")
    assert e.value.key == key


def test_an_emitter_counts_in_the_memory_check():
    raw = copy.deepcopy(BASE)
    # Slots reserved beyond what the run emits (which must fit the container): memory still counts them.
    raw["emitter"][0].update(rate=100.0, capacity=3 * 10**9)
    with pytest.raises(UserError) as e:
        config.resolve(raw, "scene.toml")
    assert e.value.key == "emitter.0.capacity" and "emitters' slots included" in str(e.value)
    raw["emitter"][0]["rate"] = 1e15
    del raw["emitter"][0]["capacity"]  # derived: 1e15 × 0.5 s, more than the container holds
    with pytest.raises(UserError, match="the container holds about") as e:
        config.resolve(raw, "scene.toml")
    assert e.value.key == "emitter.0.rate"
    assert limits.particle_count(config.resolve(copy.deepcopy(BASE), "s.toml").values) > 240


def test_the_frame_schedule_is_computed_not_built():
    from taichi_sph.runner import FrameSchedule

    schedule = FrameSchedule(dt=1e-4, steps=10**10, fps=1000.0)  # a billion frames, no memory
    assert len(schedule) == 10**9 + 1
    assert schedule[0] == 0 and schedule[1] == 10 and schedule[-1] == 10**10
    assert list(schedule[:3]) == [0, 10, 20]


def test_a_config_file_larger_than_a_few_mb_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (limits.MAX_CONFIG_BYTES + 10) + "\n")
    for path in (big, "/dev/zero"):
        with pytest.raises(UserError, match="larger than 4 MiB"):
            config.read_toml(path)


def test_nesting_too_deep_for_the_parser_is_one_error_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("v = " + "[" * 100000 + "]" * 100000 + "\n")
    with pytest.raises(UserError, match="nested too deeply"):
        config.read_toml(deep)
    scene = tmp_path / "scene.toml"
    scene.write_text(_toml(BASE))
    with pytest.raises(UserError, match="nested too deeply"):
        config.load(scene, ["fluid.spacing=" + "[" * 50000 + "]" * 50000])


def test_an_error_quotes_a_long_value_in_one_short_line(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(_toml(BASE))
    with pytest.raises(UserError) as e:
        config.load(scene, ["simulation.gravity=[" + ", ".join(["1.0"] * 100000) + "]"])
    assert len(str(e.value)) < 300


def test_a_sweep_of_too_many_runs_is_refused_before_any_is_resolved(tmp_path):
    from taichi_sph.batch import load_sweep

    (tmp_path / "scene.toml").write_text(_toml(BASE))
    axes = "\n".join(f'"fluid.viscosity" = {list(range(1, 100))}'.replace("fluid.viscosity", k)
                     for k in ("fluid.viscosity", "boundary.restitution", "render.fps", "fluid.stiffness"))
    (tmp_path / "sweep.toml").write_text(f'base = "scene.toml"\n[sweep]\n{axes}\n')
    start = time.perf_counter()
    with pytest.raises(UserError, match="96,059,601 runs"):
        load_sweep(str(tmp_path / "sweep.toml"))
    assert time.perf_counter() - start < 5


def test_a_replay_log_without_end_is_refused(tmp_path):
    cfg = config.resolve(copy.deepcopy(BASE), "scene.toml")
    with pytest.raises(UserError, match="larger than 256 MiB"):
        Replay("/dev/zero", cfg)


def test_check_into_a_closed_pipe_ends_quietly(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(_toml(BASE))
    proc = subprocess.Popen([sys.executable, "-m", "taichi_sph", "check", str(scene)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first byte
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 128 + signal.SIGPIPE and stderr == "", stderr


CHECK_AND_RUN = [["--set", "block.0.velocity=[1e39, 0]"], ["--set", "simulation.duration=1e9"],
                 ["--set", "emitter.0.rate=1e15"], ["--set", "block=3"]]


@pytest.mark.parametrize("args", CHECK_AND_RUN, ids=lambda a: a[-1])
def test_check_and_run_refuse_the_same_with_one_line(tmp_path, args):
    scene = tmp_path / "scene.toml"
    scene.write_text(_toml(BASE))
    check = error_line(taichi_sph("check", scene, *args, timeout=60))
    run = error_line(taichi_sph("run", scene, "--out", tmp_path / "out", *args, timeout=60))
    assert check == run
    assert not (tmp_path / "out").exists()


def test_check_of_dev_zero_ends_with_one_line():
    assert "larger than 4 MiB" in error_line(taichi_sph("check", "/dev/zero", timeout=60))


# --- corrupt replays ---------------------------------------------------------------------------------
@pytest.mark.parametrize("frame", [
    {"steps": "3"}, {"steps": True}, {"steps": -1}, {"steps": 10**12}, {"steps": 1, "set": 5},
    {"steps": 1, "set": {"fluid.viscosity": "thick"}}, {"steps": 1, "set": {"fluid.viscosity": 1e39}},
    {"steps": 1, "reset": "yes"}, {"steps": 1, "mouse": "here"}, {"steps": 1, "mouse": {"origin": "x"}},
    {"steps": 1, "mouse": {"origin": [[0, 0], [0, "a"]], "velocity": [0, 0], "mode": 1, "radius": 0.1,
                           "strength": 1, "damping": 1}},
    {"steps": 1, "mouse": {"origin": [[0, 0], [0, 0]], "velocity": [0, 0], "mode": None, "radius": 0.1,
                           "strength": 1, "damping": 1}},
    {"steps": 1, "view": {"camera": [1, "a", 3]}}, {"steps": 1, "view": {"color_by": 3}},
    {"steps": 1, "view": {"particle_scale": -1}}, {"steps": 1, "view": []}, [1, 2],
], ids=lambda f: json.dumps(f)[:40])
def test_a_corrupt_replay_log_is_one_error_line(tmp_path, frame):
    cfg = config.resolve(copy.deepcopy(BASE), "scene.toml")
    log = tmp_path / "input.jsonl"
    header = {"format": FORMAT, "version": VERSION, "config": 5, "scene": scene_fingerprint(cfg)}
    log.write_text(json.dumps(header) + "\n" + json.dumps(frame) + "\n")
    with pytest.raises(UserError) as e:
        Replay(str(log), cfg)
    assert "\n" not in str(e.value) and "line 2" in str(e.value)


def test_a_replay_header_of_the_wrong_shape_is_one_error_line(tmp_path):
    cfg = config.resolve(copy.deepcopy(BASE), "scene.toml")
    log = tmp_path / "input.jsonl"
    log.write_text(json.dumps({"format": FORMAT, "version": VERSION, "config": [1], "scene": 3}) + "\n")
    with pytest.raises(UserError, match="recorded on another scene"):
        Replay(str(log), cfg)


# --- the output folder: owned, locked, no links, nothing of the user's touched -----------------------
def tiny_scene(tmp_path, **overrides):
    scene = tmp_path / "scene.toml"
    scene.write_text(tiny_2d(**{"simulation__duration": 0.1, **overrides}))
    return scene


def test_a_default_folder_outside_output_is_refused_and_the_users_files_stay(tmp_path):
    (tmp_path / "...toml").write_text(tiny_2d(simulation__duration=0.1))
    for name in ("video.mp4", "stats.csv", "frames/frame_00000.png"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("the user's")
    line = error_line(taichi_sph("run", "...toml", cwd=tmp_path, timeout=60))
    assert "outside output" in line
    for name in ("video.mp4", "stats.csv", "frames/frame_00000.png"):
        assert (tmp_path / name).read_text() == "the user's"


def test_a_rerun_removes_only_what_a_run_wrote(tmp_path):
    scene = tiny_scene(tmp_path, output__frames=True)
    out = tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    assert len(list((out / "frames").glob("frame_*.png"))) == 3
    (out / "notes.txt").write_text("mine")
    (out / "frames" / "mine.png").write_text("mine")
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--set", "output.frames=false",
                 "--set", "output.video=false"]) == 0
    assert not list((out / "frames").glob("frame_*.png")) and not (out / "video.mp4").exists()
    assert (out / "notes.txt").read_text() == "mine" and (out / "frames" / "mine.png").read_text() == "mine"
    written = (out / outdir.MANIFEST_NAME).read_text().split()
    assert sorted(written) == sorted(["config.toml", "stats.csv", "final_state.npz", "summary.json"])


def test_a_folder_holding_a_file_no_run_wrote_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "video.mp4").write_text("the user's")
    assert main(["run", str(tiny_scene(tmp_path)), "--out", str(out), "--quiet"]) == 2
    assert "video.mp4 is already there and no taichi-sph run wrote it" in one_error(capsys.readouterr().err)
    assert (out / "video.mp4").read_text() == "the user's"


def _snapshot(folder):
    """Every entry under `folder` (hidden ones included) with its bytes: what 'left as it was' means."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def _one_of_each(claims):
    """A concrete name for each claimed pattern (frames/frame_*.png -> frames/frame_00000.png)."""
    return [c.replace("*", "00000") for c in claims]


def _kinds():
    from taichi_sph.batch import RUN_FILES
    from taichi_sph.validation import FILES

    return {"run": RUN_FILES, "validate": FILES, "batch": ("summary.csv", "viscosity=2/run.log"),
            "record": ("take.mp4",)}


# What a user's file may look like: our own names and contents included (an older run's config.toml
# and summary.json, a sweep's summary.csv header). Only the manifest makes a folder ours.
DECOYS = {"text": b"the user's\n", "ours-looking": None, "empty": b""}


def _decoy(name: str, kind: str) -> bytes:
    if kind != "ours-looking":
        return DECOYS[kind]
    return {"summary.csv": b"name,status,viscosity,dir\n", "summary.json": b'{"status": "ok"}',
            "config.toml": b"[simulation]\ndim = 2\n"}.get(name, b"taichi-sph")


@pytest.mark.parametrize("kind", sorted(_kinds()))
def test_only_the_manifest_makes_a_folder_ours_for_every_name_we_write(tmp_path, kind):
    """Every name each kind of output folder writes × what the user's file holds × with no manifest,
    with one that does not list it, with --overwrite: refused and left exactly as it was (no lock, no
    manifest), or with --overwrite replaced."""
    claims = _kinds()[kind]
    cases = right = 0
    for i, name in enumerate(_one_of_each(claims)):
        for decoy in DECOYS:
            for manifest in (None, "other.txt\n"):
                folder = tmp_path / f"{i}-{decoy}-{manifest is None}"
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(_decoy(name.rsplit("/", 1)[-1], decoy))
                if name == "config.toml" or decoy == "ours-looking":  # the old marker pair too
                    (folder / "summary.json").write_text('{"status": "ok"}')
                    (folder / "config.toml").write_text("[simulation]\n")
                if manifest is not None:
                    (folder / outdir.MANIFEST_NAME).write_text(manifest)
                before = _snapshot(folder)
                cases += 1
                with pytest.raises(UserError, match="no taichi-sph run wrote it"):
                    with outdir.OutputDir(str(folder), claims, clear=kind in ("run", "validate")):
                        pass
                assert _snapshot(folder) == before, (kind, name, decoy, manifest)
                right += 1
                with outdir.OutputDir(str(folder), claims, clear=kind in ("run", "validate"),
                                      overwrite=True) as d:
                    d.claim(str(folder / name))
                assert name in (folder / outdir.MANIFEST_NAME).read_text().split()
    assert right == cases == len(claims) * len(DECOYS) * 2


def test_a_refused_run_leaves_nothing_behind_and_a_listed_folder_is_cleared(tmp_path, capsys):
    from taichi_sph.runner import RUN_FILES

    # The case: a folder that looks like a run's, with the user's video and frame in it.
    out = tmp_path / "u"
    (out / "frames").mkdir(parents=True)
    for name, text in (("config.toml", "s"), ("summary.json", "{}"), ("video.mp4", "v"),
                       ("frames/frame_00000.png", "p")):
        (out / name).write_text(text)
    before = _snapshot(out)
    scene = tiny_scene(tmp_path)
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    assert "--overwrite" in one_error(capsys.readouterr().err)
    assert _snapshot(out) == before
    # A UserError inside the block (a run refused later) takes back the lock, the manifest, its
    # files and the folders it made.
    fresh = tmp_path / "fresh" / "deeper"
    with pytest.raises(UserError):
        with outdir.OutputDir(str(fresh), RUN_FILES) as d:
            files.write_text(d.claim(str(fresh / "config.toml")), "x")
            raise UserError("refused later")
    assert not (tmp_path / "fresh").exists()
    # A folder whose manifest lists the files: those go, the user's stay.
    (out / outdir.MANIFEST_NAME).write_text("config.toml\nsummary.json\n")
    with outdir.OutputDir(str(out), ("config.toml", "summary.json")):
        pass
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["frames", "video.mp4"]


@pytest.mark.parametrize("before", [None, b"[Window][Panel]\nPos=1,1\n"], ids=["absent", "the user's"])
def test_the_windows_imgui_ini_in_the_working_folder_is_left_as_it_was(tmp_path, monkeypatch, before):
    from taichi_sph.display import IMGUI_INI, imgui_ini_kept

    monkeypatch.chdir(tmp_path)
    if before is not None:
        (tmp_path / IMGUI_INI).write_bytes(before)
    with imgui_ini_kept():
        (tmp_path / IMGUI_INI).write_bytes(b"[Window][Debug##Default]\n")  # what ImGui does
    assert sorted(os.listdir(tmp_path)) == ([] if before is None else [IMGUI_INI])
    if before is not None:
        assert (tmp_path / IMGUI_INI).read_bytes() == before


@pytest.mark.parametrize("link", ["summary.json", "stats.csv", "frames"])
def test_a_link_in_the_output_folder_is_never_written_through(tmp_path, capsys, link):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "file").write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / link).symlink_to(victim if link == "frames" else victim / "file")
    code = main(["run", str(tiny_scene(tmp_path, output__frames=True)), "--out", str(out), "--quiet"])
    assert code == 2 and "symbolic link" in one_error(capsys.readouterr().err)
    assert (victim / "file").read_text() == "precious" and os.listdir(victim) == ["file"]


def test_a_link_that_appears_mid_run_is_refused_by_the_writing_layer(tmp_path):
    out = tmp_path / "out"
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    with outdir.OutputDir(str(out), ("a.json",)):
        (out / "a.json").symlink_to(victim)
        with pytest.raises(UserError, match="symbolic link"):
            files.write_json(str(out / "a.json"), {"x": 1})
        with pytest.raises(UserError, match="symbolic link"):
            files.StatsWriter(str(out / "a.json"), ["x"])
    assert victim.read_text() == "precious"


def test_batch_never_writes_a_run_log_through_a_link(tmp_path):
    (tmp_path / "scene.toml").write_text(tiny_2d(simulation__duration=0.1, output__video=False))
    (tmp_path / "sweep.toml").write_text('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [2.0]\n')
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    run_dir = tmp_path / "out" / "viscosity=2"
    run_dir.mkdir(parents=True)
    (run_dir / "run.log").symlink_to(victim)
    result = taichi_sph("batch", tmp_path / "sweep.toml", "--out", tmp_path / "out", "--quiet", timeout=120)
    assert result.returncode == 2 and "symbolic link" in result.stderr and "Traceback" not in result.stderr
    assert victim.read_text() == "precious"


@pytest.mark.parametrize("flag", ["--record", "--save-state", "--record-input"])
@pytest.mark.parametrize("kind", ["foreign file", "link"])
def test_view_never_overwrites_a_file_it_did_not_write(tmp_path, kind, flag):
    victim = tmp_path / "victim.mp4"
    victim.write_text("precious")
    target = tmp_path / "take.mp4"
    if kind == "link":
        target.symlink_to(victim)
    else:
        target.write_text("precious")
    before = _snapshot(tmp_path)
    line = error_line(taichi_sph("view", tiny_scene(tmp_path), flag, target, timeout=60))
    assert flag in line and ("symbolic link" if kind == "link" else "no taichi-sph run wrote") in line
    assert victim.read_text() == "precious" and target.read_text() == "precious"
    assert _snapshot(tmp_path) == {**before, "scene.toml": (tmp_path / "scene.toml").read_bytes()}


def test_a_second_run_into_the_same_folder_is_refused_naming_the_first(tmp_path):
    scene = tiny_scene(tmp_path, simulation__duration=60.0)
    out = tmp_path / "out"
    first = popen("run", scene, "--out", out, "--quiet")
    try:
        wait_for_rows(out / "stats.csv", 1, first)
        second = taichi_sph("run", scene, "--out", out, "--quiet", timeout=60)
        line = error_line(second)
        assert f"another run (process {first.pid})" in line
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert first.returncode == 130
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    config.resolve(tomllib.loads((out / "config.toml").read_text()))  # one run's, whole


def test_a_second_sweep_into_the_same_folder_is_refused_naming_the_first(tmp_path):
    (tmp_path / "scene.toml").write_text(tiny_2d(simulation__duration=0.1, output__video=False))
    (tmp_path / "sweep.toml").write_text('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [2.0]\n')
    with outdir.OutputDir(str(tmp_path / "out"), ("summary.csv",), clear=False):  # the first sweep
        line = error_line(taichi_sph("batch", tmp_path / "sweep.toml", "--out", tmp_path / "out",
                                     timeout=60))
    assert f"another run (process {os.getpid()})" in line
    assert not (tmp_path / "out" / "viscosity=2").exists()


# --- signals -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_repeated_signals_do_not_cut_the_shutdown_short(tmp_path, signum):
    scene = tiny_scene(tmp_path, simulation__duration=60.0)
    out = tmp_path / "out"
    proc = popen("run", scene, "--out", out, "--quiet")
    wait_for_rows(out / "stats.csv", 4, proc)
    for _ in range(40):  # the first asks to stop; the rest land in the shutdown, however long it is
        if proc.poll() is not None:
            break
        proc.send_signal(signum)
        time.sleep(0.005)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum and "Traceback" not in stderr, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    final = np.load(out / "final_state.npz")
    assert int(final["step"]) == summary["steps"]
    frames = whole_rows(out / "stats.csv")
    info = video_info(out / "video.mp4")
    assert info["frames"] == len(frames) == summary["frames"] and not info["decode_errors"]


def bare_app(tmp_path):
    """The window's loop alone: no window, no Vulkan, no scene."""
    from types import SimpleNamespace

    from taichi_sph.gui.app import App

    app = App.__new__(App)
    app.window = SimpleNamespace(running=True)
    app.frames = app.last_steps = 0
    app.last_seconds = (0.0, 0.0)
    app.max_frames, app.diverged, app.input_log = None, False, None
    app.values = {"simulation.dt": 1e-3}
    app.timing = SimpleNamespace(frame=lambda *a, **k: None, summary=lambda n: "timing")
    app.chooser = SimpleNamespace(status=lambda: "renderer")
    app.sim = SimpleNamespace(n=1)
    app.stepping = SimpleNamespace(overlapped=True, collect=lambda: None, state=lambda: {"x": np.zeros((1, 2))})
    app.waited = 0.0
    app.save_state = str(tmp_path / "state.npz")
    return app


def test_the_window_loop_stops_on_a_signal_and_signals_in_its_shutdown_change_nothing(tmp_path):
    from types import SimpleNamespace

    closed = []
    app = bare_app(tmp_path)

    def frame():  # the user presses Ctrl-C twice during the second frame
        if app.frames == 1:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return True

    def stop():  # and SIGTERM and Ctrl-C again while the recording closes
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        closed.append(True)

    app.frame, app.recorder = frame, SimpleNamespace(stop=stop)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert app.run() == 128 + signal.SIGINT
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    assert closed == [True] and app.frames == 1
    assert np.load(tmp_path / "state.npz")["x"].shape == (1, 2)


def test_a_dead_stepping_process_ends_the_window_with_one_error_line(tmp_path, capsys):
    from types import SimpleNamespace

    from taichi_sph.gui.stepping import SteppingFailed

    closed = []
    app = bare_app(tmp_path)

    def frame():
        if app.frames == 2:
            raise SteppingFailed("the window's stepping process was killed by SIGKILL: ...")
        return True

    app.frame, app.recorder = frame, SimpleNamespace(stop=lambda: closed.append(True))
    assert app.run() == 1
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert errors == ["error: the window's stepping process was killed by SIGKILL: ...; --save-state wrote "
                      "nothing (the state was the process's)"]
    assert closed == [True] and app.frames == 2  # the recordings closed, at the frames shown
    assert not (tmp_path / "state.npz").exists()  # no state to save: it died with the process


# --- the disk: full, read-only, unwritable; and memory -----------------------------------------------
class FailingDisk:
    """Files opened for writing after the first `good` ones are /dev/full: a real ENOSPC from the
    kernel on their first write. Or, with `code`, an error of that errno on opening them."""

    def __init__(self, monkeypatch, good: int, code: int | None = None):
        self.good, self.code, self.opened = good, code, 0
        real = outdir._open_nofollow

        def opening(path, flags, mode=0o644):
            self.opened += 1
            if self.opened <= self.good or flags & os.O_APPEND and path.endswith(outdir.MANIFEST_NAME):
                return real(path, flags, mode)
            if self.code is not None:
                raise OSError(self.code, os.strerror(self.code), path)
            return os.open("/dev/full", os.O_WRONLY)

        monkeypatch.setattr(outdir, "_open_nofollow", opening)


@pytest.mark.parametrize("code", [None, errno.EACCES, errno.EROFS], ids=["ENOSPC", "EACCES", "EROFS"])
def test_an_injected_disk_failure_is_one_error_line_and_exit_4(tmp_path, monkeypatch, capsys, code):
    scene = tiny_scene(tmp_path, output__states=True, output__video=False)
    out = tmp_path / "out"
    FailingDisk(monkeypatch, good=6, code=code)  # the lock, the manifest, config, stats, 2 states
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 4
    line = one_error(capsys.readouterr().err)
    assert str(out / "states") in line and os.strerror(code or errno.ENOSPC) in line
    no_temporaries(out)
    assert len(whole_rows(out / "stats.csv")) >= 2
    for state in out.glob("states/*.npz"):
        assert np.load(state)["x"].shape == (240, 2)  # what was written is whole


def test_a_row_cut_off_by_a_full_disk_is_taken_back(tmp_path, monkeypatch):
    path = tmp_path / "stats.csv"
    writer = files.StatsWriter(str(path), ["frame", "time"])
    writer.write({"frame": 0, "time": 0.0})
    real = os.write

    def half_then_full(fd, data):
        real(fd, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OSError):
        writer.write({"frame": 1, "time": 0.5})
    monkeypatch.undo()
    writer.close()
    assert [r["frame"] for r in whole_rows(path)] == ["0"]


@pytest.mark.parametrize("error", [MemoryError(), RuntimeError(
    "[host_memory_pool.cpp:allocate_raw_memory@62] Virtual memory allocation (4294967296 B) failed.")],
    ids=["MemoryError", "Taichi"])
def test_running_out_of_memory_is_one_error_line_and_exit_4(tmp_path, monkeypatch, capsys, error):
    from taichi_sph import simulation

    def fail(self, cfg):
        raise error

    monkeypatch.setattr(simulation.Scene, "__init__", fail)
    assert main(["run", str(tiny_scene(tmp_path)), "--out", str(tmp_path / "out"), "--quiet"]) == 4
    assert "out of memory" in one_error(capsys.readouterr().err)


def _mount_tmpfs(folder, size: str):
    folder.mkdir()
    try:
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], check=True,
                       capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as e:
        detail = getattr(e, "stderr", b"") or str(e)
        pytest.skip(f"cannot mount a tmpfs here (not root, or no CAP_SYS_ADMIN in this container): "
                    f"{detail.strip() if isinstance(detail, str) else detail.decode().strip()}")


@pytest.fixture
def small_disk(tmp_path):
    folder = tmp_path / "disk"
    _mount_tmpfs(folder, "96k")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False, capture_output=True)


def test_a_real_full_disk_is_one_error_line_and_exit_4(tmp_path, small_disk):
    scene = tiny_scene(tmp_path, simulation__duration=5.0, output__states=True)
    out = small_disk / "out"
    result = taichi_sph("run", scene, "--out", out, "--quiet", timeout=300)
    assert result.returncode == 4, result.stderr
    line = one_error(result.stderr.replace("[Taichi] Starting on arch=x64\n", ""))
    assert "No space left on device" in line and str(small_disk) in line
    no_temporaries(out)
    frames = whole_rows(out / "stats.csv")
    if (out / "video.mp4").exists():  # else ffmpeg could not finish it, and it was removed
        info = video_info(out / "video.mp4")
        assert not info["decode_errors"] and info["frames"] <= len(frames)
    for state in out.glob("states/*.npz"):
        assert np.load(state)["x"].shape == (240, 2)


def test_a_read_only_folder_is_refused_before_anything_runs(tmp_path, small_disk):
    # Mid-run, a read-only remount is refused while the run holds files open for writing (EBUSY):
    # the injected EROFS and EACCES above stand for that case.
    subprocess.run(["mount", "-o", "remount,ro", str(small_disk)], check=True, timeout=30)
    line = error_line(taichi_sph("run", tiny_scene(tmp_path), "--out", small_disk / "out", "--quiet",
                                 timeout=60))
    assert "Read-only file system" in line and "--out" in line


# --- batch -------------------------------------------------------------------------------------------
def test_batch_says_failed_for_a_run_that_failed_and_checks_names_first(tmp_path):
    (tmp_path / "scene.toml").write_text(tiny_2d(simulation__duration=0.1, output__video=False))
    (tmp_path / "sweep.toml").write_text('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [2.0]\n')
    out = tmp_path / "out"
    (out / "viscosity=2").mkdir(parents=True)
    (out / "viscosity=2" / "stats.csv").write_text("the user's")  # refused before any run starts
    before = _snapshot(out)
    line = error_line(taichi_sph("batch", tmp_path / "sweep.toml", "--out", out, "--quiet", timeout=120))
    assert "viscosity=2: --out: stats.csv is already there" in line
    assert _snapshot(out) == before
    # A run whose worker fails (here: another process holds its folder) is `failed`, exit 1.
    (out / "viscosity=2" / "stats.csv").unlink()
    from taichi_sph.runner import RUN_FILES

    with outdir.OutputDir(str(out / "viscosity=2"), RUN_FILES):
        result = taichi_sph("batch", tmp_path / "sweep.toml", "--out", out, "--quiet", timeout=120)
    assert result.returncode == 1, result.stderr
    with open(out / "summary.csv") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["failed"]
    # A name longer than the file system takes is refused before anything runs.
    (tmp_path / "long.toml").write_text('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [2.0]\n'
                                        f'"debug.fault" = ["{"n" * 300}"]\n')
    line = error_line(taichi_sph("batch", tmp_path / "long.toml", "--out", tmp_path / "o2", timeout=60))
    assert "bytes long" in line and not (tmp_path / "o2").exists()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q", "-s"]))

"""Bad input through the real command line: exit 2 and one `error:` line naming the file, the key and
what was expected; never a traceback (docs/cli.md)."""
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_sph.config import load

from cli_helpers import error_line, taichi_sph, tiny_2d

GOOD = tiny_2d()


def with_line(text: str, section: str, line: str) -> str:
    """The tiny scene with one more line in a section (TOML allows a table once, so insert there)."""
    return text.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1)


CONFIG_CASES = {
    # name: (config text, --set overrides, fragments the error line must contain)
    "toml syntax": (GOOD.replace("dim = 2", "dim = = 2"), [], ["invalid TOML", "line 2"]),
    "unknown key": (with_line(GOOD, "fluid", "viscosty = 1.0"), [],
                    ["fluid.viscosty", "unknown key", "did you mean 'fluid.viscosity'"]),
    "unknown section": (GOOD + "[fluids]\nspacing = 0.1\n", [], ["fluids", "did you mean 'fluid'"]),
    "wrong type": (GOOD.replace("dim = 2", 'dim = "two"'), [], ["simulation.dim", "one of 2, 3", '"two"']),
    "wrong type, number": (GOOD.replace("spacing = 0.02", 'spacing = "fine"'), [],
                           ["fluid.spacing", "expected a number > 0"]),
    "out of range": (with_line(GOOD, "simulation", "steps = 0"), [], ["simulation.steps", "≥ 1"]),
    "out of range, --set": (GOOD, ["boundary.restitution=1.5"], ["boundary.restitution", "≤ 1", "1.5"]),
    "vector length for dim": (with_line(GOOD, "simulation", "gravity = [0.0, -9.81, 0.0]"), [],
                              ["simulation.gravity", "a list of 2 numbers", "simulation.dim = 2"]),
    "block outside the domain": (GOOD, ["block.0.upper=[0.4, 0.7]"],
                                 ["block.0.upper", "outside the domain", "inside the container walls"]),
    "block through a wall": (GOOD, ["block.0.lower=[-0.1, 0.0]"], ["block.0.lower", "outside the domain"]),
    "overlapping blocks": (GOOD + "[[block]]\nlower = [0.3, 0.1]\nupper = [0.6, 0.3]\n", [],
                           ["block.1", "overlaps block 0"]),
    "no blocks": (GOOD.split("[[block]]")[0], [], ["block", "no fluid"]),
    "no particles": (GOOD, ["block.0.upper=[0.4, 0.005]"], ["block.0", "holds no particles"]),
    "block without a corner": (GOOD.replace("lower = [0.0, 0.0]\nupper = [0.4", "upper = [0.4"), [],
                               ["block.0.lower", "missing"]),
    "more particles than memory": (GOOD, ["fluid.spacing=1e-5"], ["fluid.spacing", "GiB", "larger spacing"]),
    "dt above the stability bound": (GOOD, ["simulation.dt=0.01"],
                                     ["simulation.dt", "stability bound", "CFL", "smaller time step"]),
    "duration and steps": (with_line(GOOD, "simulation", "steps = 10"), [],
                           ["simulation.steps", "duration or simulation.steps", "unless they agree"]),
    "odd frame size for video": (GOOD, ["render.width=161"], ["render.width", "even", "161"]),
    "--set without =": (GOOD, ["fluid.viscosity"], ["--set", "KEY=VALUE"]),
    "--set unknown key": (GOOD, ["fluid.stifness=3"], ["--set", "fluid.stifness", "did you mean 'fluid.stiffness'"]),
    "--set bad value": (GOOD, ["fluid.viscosity=[1,"], ["--set", "fluid.viscosity", "TOML value"]),
}


# `run` loads configs through the same path as `check`: a sample of the cases goes through it too.
RUN_CASES = ["unknown key", "dt above the stability bound", "no particles", "more particles than memory",
             "odd frame size for video"]


@pytest.mark.parametrize("command,case", [("check", c) for c in CONFIG_CASES] + [("run", c) for c in RUN_CASES])
def test_bad_config_is_one_error_line(tmp_path, case, command):
    text, overrides, fragments = CONFIG_CASES[case]
    path = tmp_path / "scene.toml"
    path.write_text(text)
    args = [command, path] + [a for o in overrides for a in ("--set", o)]
    if command == "run":
        args += ["--out", tmp_path / "out", "--quiet"]
    line = error_line(taichi_sph(*args))
    assert str(path) in line or "--set" in line
    for fragment in fragments:
        assert fragment in line, line
    if command == "run":
        assert not (tmp_path / "out" / "summary.json").exists(), "a bad config must not start a run"


def test_the_good_config_passes_and_check_prints_it_resolved(tmp_path):
    # The cases above are bad only where they differ from this one. Through the console script too.
    path = tmp_path / "scene.toml"
    path.write_text(GOOD)
    script = Path(sys.executable).parent / "taichi-sph"
    for result in (taichi_sph("check", path), subprocess.run([script, "check", path], capture_output=True,
                                                             text=True)):
        assert result.returncode == 0 and result.stderr == "", result.stderr
        assert "dt = " in result.stdout and "# derived" in result.stdout
    # What check prints is a config: it loads back to the same scene, nothing left to derive.
    resolved = tmp_path / "resolved.toml"
    resolved.write_text(result.stdout)
    assert load(resolved).values == load(path).values and not load(resolved).derived


UNREADABLE = {"missing": "no such file", "directory": "is a directory", "not utf-8": "not UTF-8",
              "link loop": "cannot read the file (Too many levels of symbolic links)",
              "name too long": "cannot read the file (File name too long)",
              "huge integer": "invalid TOML: Exceeds the limit"}


@pytest.mark.parametrize("case", UNREADABLE)
def test_unreadable_config_file(tmp_path, case):
    path = tmp_path / "scene.toml"
    if case == "directory":
        path.mkdir()
    elif case == "not utf-8":
        path.write_bytes(b"[simulation]\ndim = 2 # \xff\xfe\n")
    elif case == "link loop":
        path.symlink_to(tmp_path / "other.toml")
        (tmp_path / "other.toml").symlink_to(path)
    elif case == "name too long":
        path = tmp_path / ("n" * 300 + ".toml")
    elif case == "huge integer":
        path.write_text("[fluid]\nspacing = " + "9" * 5000 + "\n")
    line = error_line(taichi_sph("check", path))
    assert str(path)[:90] in line
    assert UNREADABLE[case] in line


def test_output_folder_that_cannot_be_written(tmp_path):
    # A regular file where a folder would have to be: fails for root too (unlike a chmod).
    (tmp_path / "blocker").write_text("")
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD)
    out = tmp_path / "blocker" / "out"
    line = error_line(taichi_sph("run", scene, "--out", out, "--quiet"))
    assert str(out) in line and "--out" in line and "cannot write there" in line


@pytest.mark.parametrize("args,fragments", [
    (["run"], ["the following arguments are required: config"]),
    (["run", "x.toml", "--steps", "0"], ["--steps", "positive"]),
    (["run", "x.toml", "--arch", "tpu"], ["--arch", "invalid choice"]),
    (["frobnicate"], ["invalid choice"]),
])
def test_bad_command_line(args, fragments):
    line = error_line(taichi_sph(*args))
    for fragment in fragments:
        assert fragment in line


# --- empty and zero values: refused, never taken for the default ------------------------------------
def _flag_cases():
    """(command, flag or positional dest, value) for every flag of every command that takes a value:
    an empty string always, and 0 and -1 where it takes a number."""
    from taichi_sph.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    cases = []
    for command, sub in commands.items():
        for action in sub._actions:
            if action.nargs == 0 or action.dest == "help":
                continue
            name = action.option_strings[0] if action.option_strings else action.dest
            values = [""] + (["0", "-1"] if action.type in (int, float) else [])
            cases += [(command, name, value) for value in values]
    return cases


def _argv(command, name, value, scene, sweep, out):
    base = {"run": ["run", scene, "--out", out], "check": ["check", scene], "bench": ["bench", scene],
            "view": ["view", scene], "batch": ["batch", sweep, "--out", out],
            "validate": ["validate", "--out", out, "--quick", "--solver", "flip"]}[command]
    if name.startswith("-"):
        return base + [f"{name}={value}" if value.startswith("-") else name, *([] if value.startswith("-") else [value])]
    position = {"config": 1, "sweep": 1}[name]
    return base[:position] + [value] + base[position + 1:]


def test_every_flag_refuses_empty_and_zero_values(tmp_path, capsys, monkeypatch):
    from taichi_sph.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('base = "scene.toml"\n[sweep]\n"fluid.viscosity" = [1.0]\n')
    cases = _flag_cases()
    wrong = []
    for command, name, value in cases:
        out = tmp_path / f"out-{len(wrong)}"
        code = main([str(a) for a in _argv(command, name, value, scene, sweep, out)])
        err = capsys.readouterr().err.strip().splitlines()
        ok = code == 2 and len(err) == 1 and err[0].startswith("error: ") and name.lstrip("-") in err[0]
        if not ok or out.exists():
            wrong.append((command, name, value, code, err[-1:]))
    assert not wrong, wrong
    assert len(cases) > 40  # every command's flags, not a hand-picked few

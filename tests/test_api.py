"""The Python API (README, "Python API"): `taichi_sph.load`, the Simulation it returns, and
`taichi_sph.render`. It must be the command line's scene, physics, frames and error text, from Python.

One tiny 2D scene (240 particles) serves the module; tests that change it reset it.
"""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

import taichi_sph
from cli_helpers import fluid_mask, tiny_2d
from taichi_sph.cli import main
from taichi_sph.config import tomllib

REPO = Path(__file__).resolve().parent.parent
# The scene's own frames: the software renderer (no Vulkan needed), coloured by density, which varies
# over the particles already at t = 0 (the surface has fewer neighbours), unlike the speed.
SCENE = tiny_2d(render__renderer="software", render__color_by="density", output__video=False,
                output__frames=True)
WIDTH, HEIGHT = 160, 80  # tiny_2d's frame


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("api") / "tiny.toml"
    path.write_text(SCENE)
    return path


@pytest.fixture(scope="module")
def scene(config_file):
    sim = taichi_sph.load(config_file)
    yield sim
    sim.close()


@pytest.fixture
def sim(scene):
    """The module's scene at t = 0, its live parameters put back afterwards."""
    saved = {key: scene.get(key) for key in scene.live_keys}
    scene.reset()
    yield scene
    for key, value in saved.items():
        scene.set(key, value)
    scene.reset()


def test_importing_the_package_and_the_api_does_not_start_taichi():
    # The command line imports the package for every command, `check` included: it must stay cheap.
    code = ("import sys, taichi_sph; taichi_sph.load, taichi_sph.render, taichi_sph.Simulation; "
            "sys.exit('taichi' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0


def test_a_file_and_the_same_dict_build_the_same_scene(sim):
    assert sim.n == 20 * 12 and sim.dim == 2 and sim.time == 0.0 and sim.step_count == 0
    state = sim.state()
    assert {"x", "v", "density", "pressure", "time", "step"} <= set(state)
    assert state["x"].shape == state["v"].shape == (sim.n, 2)
    assert state["density"].shape == state["pressure"].shape == (sim.n,)
    assert state["time"] == 0.0 and state["step"] == 0
    raw = tomllib.loads(SCENE)
    raw["block"][0]["lower"] = tuple(raw["block"][0]["lower"])  # a tuple is a TOML list here
    from_dict = taichi_sph.load(raw)
    np.testing.assert_array_equal(from_dict.state()["x"], state["x"])
    assert from_dict.config.to_toml() == sim.config.to_toml()


def test_overrides_are_set_keys(config_file):
    sim = taichi_sph.load(config_file, {"fluid.viscosity": 0.5, "block.0.velocity": [1.0, 0.0]})
    assert sim.get("fluid.viscosity") == 0.5 and sim.config["fluid"]["viscosity"] == 0.5
    np.testing.assert_array_equal(sim.state()["v"], np.tile([1.0, 0.0], (sim.n, 1)))


def test_arch_is_checked_and_taichi_starts_once(config_file):
    with pytest.raises(taichi_sph.UserError) as e:
        taichi_sph.load(config_file, arch="tpu")
    assert str(e.value).startswith('load: arch: expected one of "cpu", "gpu"')
    # conftest started Taichi on the CPU: another backend cannot be had in this process.
    with pytest.warns(UserWarning, match="Taichi already runs on cpu"):
        assert taichi_sph.load(config_file, arch="cuda").arch == "cpu"


def test_step_adds_dt_per_step_and_advance_to_lands_within_half_a_step(sim):
    dt = sim.dt
    assert dt == pytest.approx(sim.config["simulation"]["dt"], rel=1e-6)  # stored as f32
    sim.step(7)
    assert sim.step_count == 7 and sim.time == pytest.approx(7 * dt, rel=1e-9)
    state = sim.state()
    assert state["step"] == 7 and state["time"] == sim.time
    sim.advance_to(0.05)
    assert abs(sim.time - 0.05) <= 0.5 * dt and sim.step_count == round(0.05 / dt)
    steps = sim.step_count
    sim.advance_to(0.01)  # the past: no step
    assert sim.step_count == steps
    for bad, error in ((0, ValueError), (-1, ValueError), (1.5, TypeError), (True, TypeError)):
        with pytest.raises(error, match="sim.step: n: expected a whole number of steps"):
            sim.step(bad)


def test_set_changes_what_the_next_steps_do(sim):
    # Gravity turned sideways: the fluid, at rest, accelerates along x at g and not along y.
    sim.set("simulation.gravity", np.array([9.81, 0.0]))
    assert sim.get("simulation.gravity") == [pytest.approx(9.81), 0.0]
    sim.step(20)
    v = sim.state()["v"]
    assert v[:, 0].mean() == pytest.approx(9.81 * sim.time, rel=1e-3)
    assert abs(v[:, 1].mean()) < 1e-6
    # A shorter step: time advances by the new one.
    sim.reset()
    dt = sim.dt
    sim.set("simulation.dt", dt / 2)
    sim.step(4)
    assert sim.dt == pytest.approx(dt / 2) and sim.time == pytest.approx(2 * dt, rel=1e-6)


def test_set_refuses_unknown_fixed_and_bad_values_and_keeps_the_old_one(sim):
    before = sim.get("fluid.viscosity")
    with pytest.raises(taichi_sph.UserError) as e:
        sim.set("fluid.viscosty", 0.1)
    assert str(e.value).startswith(
        "sim.set: fluid.viscosty: unknown key (did you mean 'fluid.viscosity'?)")
    with pytest.raises(taichi_sph.UserError, match="fluid.spacing: not a live key of this scene"):
        sim.set("fluid.spacing", 0.01)
    with pytest.raises(taichi_sph.UserError, match="pbf.iterations: not a live key of this scene"):
        sim.set("pbf.iterations", 3)  # live for pbf, not here (muller03)
    with pytest.raises(taichi_sph.UserError) as e:
        sim.set("fluid.viscosity", -1.0)
    assert str(e.value) == "sim.set: fluid.viscosity: expected a number ≥ 0, got -1.0"
    with pytest.raises(taichi_sph.UserError, match="expected a list of 2 numbers"):
        sim.set("simulation.gravity", [0.0, -9.81, 0.0])
    assert sim.get("fluid.viscosity") == before
    # The time step against the stability bound, as the config checks it: directly, or through a
    # stiffer fluid that lowers the bound under the current step.
    dt = sim.dt
    with pytest.raises(taichi_sph.UserError, match=r"^sim.set: simulation.dt: .* above the stability"):
        sim.set("simulation.dt", 10 * dt)
    stiffness = sim.get("fluid.stiffness")
    with pytest.raises(taichi_sph.UserError, match="above the stability bound"):
        sim.set("fluid.stiffness", 100 * stiffness)
    assert sim.dt == dt and sim.get("fluid.stiffness") == stiffness


def cli_error(capsys, *args) -> str:
    assert main(list(map(str, args))) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0][len("error: "):]


@pytest.mark.parametrize("case", ["file", "override value", "override key", "missing file"])
def test_bad_input_raises_the_command_lines_error_text(tmp_path, config_file, capsys, case):
    path, overrides, flags = config_file, {}, []
    if case == "file":
        path = tmp_path / "bad.toml"
        path.write_text(SCENE.replace("[fluid]", "[fluid]\nviscosty = 0.1"))
    elif case == "override value":
        overrides, flags = {"fluid.viscosity": -1}, ["--set", "fluid.viscosity=-1"]
    elif case == "override key":
        overrides, flags = {"render.colour_by": "speed"}, ["--set", "render.colour_by=speed"]
    else:
        path = tmp_path / "nowhere.toml"
    expected = cli_error(capsys, "check", path, *flags)
    with pytest.raises(taichi_sph.UserError) as e:
        taichi_sph.load(path, overrides)
    assert str(e.value) == expected


def test_render_is_the_frame_run_writes(sim, config_file, tmp_path):
    # `run` takes its frame 0 at t = 0, a state the API's scene has too after reset().
    assert main(["run", str(config_file), "--out", str(tmp_path), "--steps", "1", "--quiet"]) == 0
    frame = iio.imread(tmp_path / "frames" / "frame_00000.png")[..., :3]
    image = taichi_sph.render(sim, WIDTH, HEIGHT)
    assert image.shape == (HEIGHT, WIDTH, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(image, frame)
    fluid = fluid_mask(image)
    assert fluid.sum() > 100 and len(np.unique(image[fluid], axis=0)) > 1  # coloured by density
    # A render key by its short name changes the picture; the defaults are 1280×720.
    plain = taichi_sph.render(sim, WIDTH, HEIGHT, color_by="none")
    assert fluid_mask(plain).sum() > 100 and not np.array_equal(plain, image)
    assert taichi_sph.render(sim).shape == (720, 1280, 3)


def test_render_refuses_unknown_keys_and_bad_values(sim):
    with pytest.raises(taichi_sph.UserError) as e:
        taichi_sph.render(sim, colour_by="speed")
    assert str(e.value).startswith("render: colour_by: unknown render key (did you mean 'color_by'?)")
    with pytest.raises(taichi_sph.UserError) as e:
        taichi_sph.render(sim, color_by="pink")
    assert str(e.value) == ('render: color_by: expected one of "speed", "density", "pressure", "none", '
                            'got "pink"')
    with pytest.raises(taichi_sph.UserError, match="render: width: expected an integer ≥ 16"):
        taichi_sph.render(sim, 8, 8)


def test_the_example_script_runs_as_a_plain_script(config_file, tmp_path):
    out = tmp_path / "example"
    result = subprocess.run([sys.executable, str(REPO / "apps" / "api_example.py"), str(config_file),
                             "--until", "0.04", "--out", str(out)], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr
    assert "t = 0.040 s" in result.stdout
    image = iio.imread(out / "frame.png")
    assert image.shape == (360, 640, 3) and fluid_mask(image).sum() > 100
    state = np.load(out / "state.npz")
    assert state["x"].shape == (240, 2) and float(state["time"]) == pytest.approx(0.04, abs=1e-3)


def test_the_api_needs_no_main_module_signals_or_real_streams(config_file):
    # What a notebook is like: code from a cell (no __main__ file), stdout and stderr that are not
    # files, and a thread other than the one that started the interpreter.
    code = textwrap.dedent(f"""
        import io, sys, threading
        import taichi_sph
        sys.stdout, sys.stderr = io.StringIO(), io.StringIO()
        done = []

        def cell():
            sim = taichi_sph.load({str(config_file)!r}, {{"fluid.viscosity": 0.1}})
            sim.advance_to(0.02)
            done.append(taichi_sph.render(sim, 64, 32).shape)

        worker = threading.Thread(target=cell)
        worker.start()
        worker.join()
        sys.__stdout__.write(repr(done))
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            cwd=os.path.dirname(config_file))
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[(32, 64, 3)]"


def test_the_example_notebook_runs(tmp_path):
    # Its code cells in order, in one fresh interpreter, as a kernel would run them (no Jupyter here).
    import json

    notebook = json.loads((REPO / "apps" / "api_example.ipynb").read_text())
    code = "\n\n".join("".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            cwd=tmp_path, env={**os.environ, "MPLBACKEND": "Agg"})
    assert result.returncode == 0, result.stderr
    assert "particles; highest:" in result.stdout


def test_render_is_the_api_function_whatever_is_imported_and_the_renderers_import_no_api():
    # The renderers' package has a name of its own: importing its modules leaves taichi_sph.render
    # the API's function (a package named `render` took the attribute over, and had to be callable).
    code = ("import taichi_sph, taichi_sph.rendering.offscreen, taichi_sph.api as api; "
            "import sys; sys.exit(taichi_sph.render is not api.render)")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
    import ast

    for path in (REPO / "taichi_sph" / "rendering").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                module = "." * node.level + (node.module or "")
                assert module.lstrip(".").split(".")[0] not in ("api", "cli", "gui", "runner", "batch"), (
                    path.name, module)

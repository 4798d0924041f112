"""The window's parts without a window: the 3D ray, the panel's rectangle, the mouse's ownership
rules, the steps per frame, and the input recordings' error handling."""
import json

import numpy as np
import pytest

from conftest import skip_or_fail
from scenes import scene, simulation
from taichi_sph import cli, config
from taichi_sph.gui import controls, pacing
from taichi_sph.gui.pointer import CHASE, Pointer
from taichi_sph.replay import InputLog

TANK = scene(2, [{"lower": [0.0, 0.0], "upper": [1.0, 0.2]}], fluid__spacing=0.02,
             domain__upper=[1.0, 0.6])


# --- the ray through the cursor ---------------------------------------------------------------------
def test_ray_through_a_pixel_passes_through_what_is_drawn_there():
    import taichi as ti

    from taichi_sph.gui import camera
    from taichi_sph.rendering.ggui import ensure_runtime_dir

    ensure_runtime_dir()
    width, height = 320, 200
    try:
        window = ti.ui.Window("ray", (width, height), show_window=False)
    except Exception as e:  # no Vulkan
        skip_or_fail(f"GGUI cannot render offscreen here: {e}")
    cam = ti.ui.Camera()
    cam.position(1.0, 2.0, 5.0)
    cam.lookat(0.0, 0.0, 0.0)
    cam.up(0.0, 1.0, 0.0)
    cam.fov(40)
    point = np.array([0.8, 0.5, 0.2])
    dot = ti.Vector.field(3, ti.f32, 1)
    dot[0] = point.tolist()
    view = window.get_scene()
    view.set_camera(cam)
    view.ambient_light((1.0, 1.0, 1.0))
    view.particles(dot, radius=0.03, color=(1.0, 1.0, 1.0))
    window.get_canvas().scene(view)
    image = window.get_image_buffer_as_numpy()  # (width, height, 4), y up
    xs, ys = np.nonzero(image[:, :, 0] > 0.5)
    assert len(xs) > 10, "the dot was not drawn"
    u, v = (xs.mean() + 0.5) / width, (ys.mean() + 0.5) / height
    origin, direction = camera.cursor_ray(cam, u, v, width / height)
    np.testing.assert_allclose(origin, [1.0, 2.0, 5.0], atol=1e-5)
    offset = point - origin
    miss = np.linalg.norm(offset - (offset @ direction) * direction)
    pixel = np.linalg.norm(offset) * 2 * np.tan(np.radians(20)) / height  # one pixel at that depth
    assert miss < 1.5 * pixel, (miss, pixel)
    np.testing.assert_allclose(camera.project(cam, [point], width / height)[0], [u, v], atol=1.5 / height)


# --- the panel's rectangle -------------------------------------------------------------------------
def test_panel_rectangle_follows_where_the_panel_is_drawn():
    panel = controls.Panel(400, 300)
    left, top, w, h = panel.rect
    inside = ((left + w / 2) / 400, 1 - (top + h / 2) / 300)
    assert panel.contains(*inside) and not panel.contains(0.1, 0.5)
    panel.visible = False
    assert not panel.contains(*inside)
    panel.visible = True
    # After a press on the panel, its title bar is looked for where the rectangle says.
    image = np.zeros((400, 300, 4), np.float32)  # (width, height), y up, like GGUI's buffer
    image[int(left):int(left + w), 300 - int(top) - controls.TITLE_PX:300 - int(top), :3] = controls.TITLE_COLOR
    panel.watch(*inside, held=True, pressed=True)
    panel.watch(*inside, held=False, pressed=False)
    assert panel.check_pending
    panel.check_place(image)
    assert panel.generation == 0 and panel.name == controls.TITLE
    # Dragged away (no title bar there any more): re-created at its place under a new name.
    panel.watch(*inside, held=True, pressed=True)
    panel.watch(*inside, held=False, pressed=False)
    panel.check_place(np.zeros_like(image))
    assert panel.generation == 1 and panel.name != controls.TITLE


# --- the mouse ----------------------------------------------------------------------------------------
class FakeWindow:
    def __init__(self):
        self.cursor, self.down = (0.5, 0.5), set()

    def get_cursor_pos(self):
        return self.cursor

    def is_pressed(self, *keys):
        return any(k in self.down for k in keys)


@pytest.fixture(scope="module")
def pointer_setup():
    from taichi_sph.rendering.ggui import ParticleView

    sim = simulation(TANK)
    view = ParticleView(sim, 400, 300)
    return sim, view


def test_mouse_drags_belong_to_what_they_started_on(pointer_setup):
    sim, view = pointer_setup
    pointer, window, panel = Pointer(sim, view), FakeWindow(), controls.Panel(400, 300)
    dt = sim.config["simulation"]["dt"]
    on_panel = ((panel.rect[0] + 10) / 400, 0.5)
    # A press on the panel, dragged out over the fluid: the panel's, never a force.
    window.cursor, window.down = on_panel, {"LMB"}
    assert pointer.update(window, panel, 10, dt, pressed=True) is None
    window.cursor = (0.2, 0.2)
    assert pointer.update(window, panel, 10, dt) is None
    assert pointer.outline() is None
    # Released, then pressed over the fluid: a pull at the world point under the cursor.
    window.down = set()
    pointer.update(window, panel, 10, dt)
    window.down = {"LMB"}
    mouse = pointer.update(window, panel, 10, dt, pressed=True)
    assert mouse["mode"] == 1
    np.testing.assert_allclose(mouse["origin"][1], view.screen_to_world(0.2, 0.2))
    assert pointer.outline() is not None
    # A flick across the window: the grab point follows at the speed the force carries fluid (a
    # fraction of the scene's free-fall speed), so it trails the cursor, and the ring with it.
    window.cursor = (0.6, 0.6)
    mouse = pointer.update(window, panel, 10, dt)
    moved = np.subtract(mouse["origin"][1], mouse["origin"][0])
    assert np.linalg.norm(moved) == pytest.approx(CHASE * pointer.max_speed * 10 * dt, rel=1e-5)
    assert np.linalg.norm(mouse["velocity"]) <= CHASE * pointer.max_speed * (1 + 1e-6)
    np.testing.assert_allclose(pointer.hover[0], mouse["origin"][1])
    # Paused (no steps), the mouse does nothing; the right button pushes.
    assert pointer.update(window, panel, 0, dt) is None
    window.down = {"RMB"}
    assert pointer.update(window, panel, 10, dt, pressed=True)["mode"] == -1


# --- steps per frame --------------------------------------------------------------------------------
def run_pacer(pacer, step_seconds, draw_seconds, dt, frames=60, overlapped=False, counted_from=None):
    """Frames that cost draw_seconds (a number, or a function of the frame's index) plus step_seconds
    a step (overlapped: the longer of the two); the steps of the next frame, and the simulated seconds
    per wall second from frame `counted_from` on (default: the second half)."""
    simulated = wall = 0.0
    for k in range(frames):
        steps = pacer.steps
        drawing = draw_seconds(k) if callable(draw_seconds) else draw_seconds
        frame = (max if overlapped else sum)((steps * step_seconds, drawing))
        pacer.update(steps, steps * step_seconds, frame, dt, drawing=drawing if overlapped else None)
        if k >= (frames // 2 if counted_from is None else counted_from):
            simulated, wall = simulated + steps * dt, wall + frame
    pacer.rate = simulated / wall
    return pacer.steps


def test_auto_steps_keep_real_time_where_they_can_and_never_run_ahead_of_it():
    dt = 1e-3
    # Fast machine: real time, at the frame rate the drawing allows (above the target).
    fast = pacing.Pacer()
    run_pacer(fast, 1e-6, 1.0 / 120, dt)
    assert fast.rate == pytest.approx(1.0, rel=0.05) and fast.fps == pytest.approx(120, rel=0.05)
    assert fast.shortfall(dt) is None
    # A step longer than a frame (flip's at 60 FPS): one every other frame, still real time.
    long_step = pacing.Pacer()
    run_pacer(long_step, 1e-4, 1.0 / 120, 1.0 / 60)
    assert long_step.rate == pytest.approx(1.0, rel=0.05)
    # Stepping takes half of real time, drawing 12 ms: real time at 1/(2 × 12 ms) = 42 FPS, between
    # the floor and the target; short of the target by the sum.
    mid = pacing.Pacer()
    run_pacer(mid, 0.5 * dt, 0.012, dt, frames=200)
    assert mid.rate == pytest.approx(1.0, rel=0.05) and mid.fps == pytest.approx(1 / 0.024, rel=0.05)
    assert mid.shortfall(dt) == "short 3.7 ms: step 8.3 + draw 12.0"
    # Stepping slower than real time: slow motion, frames at the floor rate, most of them stepping.
    slow = pacing.Pacer()
    assert run_pacer(slow, 2e-3, 0.01, dt) == pytest.approx((1 / pacing.FLOOR_FPS - 0.01) / 2e-3, abs=2)
    assert slow.rate == pytest.approx(slow.steps * dt / (slow.steps * 2e-3 + 0.01), rel=0.05)
    assert slow.shortfall(dt) == "stepping short: 33.3 ms per 16.7 (2.0x)"
    # Drawing alone takes longer than a frame: as long stepping as drawing, so the fluid moves.
    drawing = pacing.Pacer()
    assert run_pacer(drawing, 2e-3, 0.2, dt) == pytest.approx(0.2 / 2e-3, abs=2)
    assert drawing.shortfall(dt) == "drawing short: 200.0 ms > 16.7"
    # Stepping beside the drawing (gui/stepping.py), the same two machines: the frame is the longer
    # part, so the first keeps real time at 1/(12 ms), the second steps a whole floor-rate frame.
    mid = pacing.Pacer()
    run_pacer(mid, 0.5 * dt, 0.012, dt, frames=200, overlapped=True)
    assert mid.rate == pytest.approx(1.0, rel=0.05) and mid.fps == pytest.approx(1 / 0.012, rel=0.05)
    assert mid.shortfall(dt) is None
    slow = pacing.Pacer()
    assert run_pacer(slow, 2e-3, 0.01, dt, overlapped=True) == pytest.approx(1 / pacing.FLOOR_FPS / 2e-3, abs=2)
    assert slow.shortfall(dt) == "stepping short: 33.3 ms per 16.7 (2.0x)"
    # Paused, real time owes nothing: no burst of steps on resuming.
    paused = pacing.Pacer()
    run_pacer(paused, 1e-6, 1.0 / 120, dt)
    for _ in range(30):
        paused.update(0, 0.0, 1.0 / 120, dt, running=False)
    assert paused.steps <= 1
    # Fixed: exactly what was asked, whatever the timings.
    assert run_pacer(pacing.Pacer(7), 1e-6, 0.2, dt) == 7


def test_the_first_frames_compile_and_do_not_set_the_pace():
    """The first frame that steps compiles the kernels (0.7 s stepping, 0.5 s drawing here); from
    the frames after it the window keeps real time at once."""
    dt, step, draw = 0.007, 0.004, 0.029
    pacer = pacing.Pacer()
    pacer.update(1, 0.7, 0.7, dt, drawing=0.5)
    run_pacer(pacer, step, draw, dt, frames=40, overlapped=True, counted_from=5)
    assert pacer.rate == pytest.approx(1.0, abs=0.02)
    # The control: the compiling frame averaged in as any other holds the steps down for long.
    slow = pacing.Pacer()
    slow.warm = True
    slow.update(1, 0.7, 0.7, dt, drawing=0.5)
    assert run_pacer(slow, step, draw, dt, frames=5, overlapped=True) <= 2


def test_a_slow_frame_now_and_then_is_caught_up_not_lost(monkeypatch):
    """The window's frames are not even (an X server stall, a collection): every 10th frame here
    takes 2.5x as long. The machine can keep real time, so the debt of a slow frame is stepped
    over the next frames; it is forgiven only beyond CATCH_UP frames' worth (measured in the demo's
    window before: 0.95x real time at 33 FPS)."""
    def jittered():
        pacer = pacing.Pacer()
        run_pacer(pacer, 0.004, lambda k: 0.029 * (2.5 if k % 10 == 9 else 1.0), 0.007, frames=600,
                  overlapped=True, counted_from=100)
        return pacer.rate

    assert jittered() == pytest.approx(1.0, abs=0.005)  # never ahead of real time either
    # The control: forgiving every frame's shortfall at once loses the slow frames' time.
    monkeypatch.setattr(pacing, "CATCH_UP", 0)
    assert jittered() < 0.97


# --- input recordings: bad ones are one error line, exit 2 ----------------------------------------------
@pytest.fixture
def tank_file(tmp_path):
    path = tmp_path / "tank.toml"
    path.write_text('[simulation]\ndim = 2\n[fluid]\nspacing = 0.02\n[domain]\nupper = [1.0, 0.6]\n'
                    '[[block]]\nlower = [0.0, 0.0]\nupper = [1.0, 0.2]\n')
    return path


def replay_error(capsys, tank_file, recording, *extra):
    code = cli.main(["run", str(tank_file), "--replay", str(recording), "--out", str(tank_file.parent / "o"),
                     *extra])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def test_replay_of_a_missing_or_foreign_file_is_a_clear_error(tmp_path, tank_file, capsys):
    code, err = replay_error(capsys, tank_file, tmp_path / "none.jsonl")
    assert code == 2 and err == [f"error: {tmp_path / 'none.jsonl'}: no such file"]
    junk = tmp_path / "junk.jsonl"
    junk.write_text("not json\n")
    code, err = replay_error(capsys, tank_file, junk)
    assert code == 2 and len(err) == 1 and "line 1 is not JSON" in err[0]
    junk.write_text(json.dumps({"frame": 0, "steps": 1}) + "\n")
    code, err = replay_error(capsys, tank_file, junk)
    assert code == 2 and "expected a taichi-sph input recording" in err[0]


def test_replay_on_another_scene_names_what_differs(tmp_path, tank_file, capsys):
    recording = tmp_path / "session.jsonl"
    other = config.load(tank_file, ["fluid.viscosity=0.5"])
    log = InputLog(str(recording), other)
    log.write({"steps": 3})
    log.close()
    code, err = replay_error(capsys, tank_file, recording)
    assert code == 2 and len(err) == 1 and "fluid.viscosity" in err[0], err
    code, err = replay_error(capsys, tank_file, recording, "--steps", "5")
    assert code == 2 and "--steps or --replay" in err[0]


def test_view_without_a_display_says_so(tank_file, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    code = cli.main(["view", str(tank_file)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: view: no display")


def test_frames_with_parameter_changes_and_resets_replay_exactly(pointer_setup, tmp_path):
    """A recording of a pull, a slider change and a reset plays back to the same state, twice."""
    from types import SimpleNamespace

    from taichi_sph.replay import Replay

    sim, _ = pointer_setup
    cfg = sim.config
    mouse = {"mode": 1, "origin": [[0.3, 0.1], [0.32, 0.15]], "velocity": [0.4, 1.0], "radius": 0.1,
             "strength": 40.0, "damping": 10.0}
    frames = [{"steps": 12, "mouse": mouse}, {"steps": 7, "set": {"simulation.gravity": [2.0, -5.0],
                                                                   "fluid.viscosity": 0.5}},
              {"steps": 5, "reset": True, "mouse": {**mouse, "mode": -1}}]
    recording = tmp_path / "session.jsonl"
    log = InputLog(str(recording), cfg)
    for frame in frames:
        log.write(frame)
    log.close()
    replay = Replay(str(recording), cfg)
    assert replay.total_steps == 5
    states = []
    for _ in range(2):
        for key in ("simulation.gravity", "fluid.viscosity"):
            sim.set(key, cfg.get(key))
        sim.reset()
        assert list(replay.schedule(sim, SimpleNamespace(renderer=None))) == [12, 19, 5]
        states.append(sim.state())
        assert sim.get("simulation.gravity") == [2.0, -5.0]
    for name in ("x", "v", "density", "pressure", "time", "step"):
        assert np.array_equal(states[0][name], states[1][name]), name
    # The force acted: the state differs from the same steps without the mouse.
    sim.reset()
    sim.advance(5)
    assert not np.array_equal(sim.state()["x"], states[0]["x"])
    for key in ("simulation.gravity", "fluid.viscosity"):
        sim.set(key, cfg.get(key))


def test_the_stepping_process_hands_each_frame_the_state_this_process_reaches(pointer_setup):
    """The window's stepping process (gui/stepping.py) applies each frame's record as a replay does:
    what it hands back after a record, which the window draws in its next frame, is the Scene's here
    after the same records, bit for bit, the mouse's pull included. A killed process is an error
    that names it, not a hang."""
    from taichi_sph.gui import stepping
    from taichi_sph.replay import apply_frame

    sim, _ = pointer_setup
    cfg = sim.config
    mouse = {"mode": 1, "origin": [[0.3, 0.1], [0.32, 0.15]], "velocity": [0.4, 1.0], "radius": 0.1,
             "strength": 40.0, "damping": 10.0}
    frames = [{"steps": 3}, {"steps": 6, "mouse": mouse}, {"steps": 4, "set": {"simulation.gravity": [2.0, -5.0]}},
              {"steps": 2, "reset": True}]
    steps = stepping.Process("cpu")
    try:
        mirror = steps.load(cfg)
        assert steps.collect() is None  # nothing in flight
        sim.reset()
        shown = []
        for frame in frames:
            steps.submit(frame)
            done = steps.collect()
            apply_frame(sim, frame)
            sim.observe()
            assert done.steps == frame["steps"] and not done.stats["problem"]
            assert (mirror.n, mirror.time, mirror.step_count) == (sim.n, sim.time, sim.step_count)
            for name in ("x", "v", "density", "pressure"):
                mine, theirs = (getattr(p, name).to_numpy()[:sim.n] for p in (sim.particles, mirror.particles))
                assert np.array_equal(mine, theirs), (frame, name)
            shown.append(mirror.particles.x.to_numpy()[:sim.n])
        sim.reset()
        sim.advance(9)  # the first two frames without the mouse
        assert not np.array_equal(np.sort(sim.particles.x.to_numpy()[:sim.n], axis=0), np.sort(shown[1], axis=0))
        steps.child.kill()
        with pytest.raises(stepping.SteppingFailed, match="stepping process was killed by SIGKILL"):
            steps.submit({"steps": 1})
            steps.collect()
    finally:
        steps.close()
        sim.set("simulation.gravity", cfg.get("simulation.gravity"))


# --- which renderer the window uses, and where it frames the scene ----------------------------------
class FakeDrawing:
    def __init__(self, name):
        self.name = name


def test_the_window_keeps_the_renderer_whose_frames_were_fastest():
    from taichi_sph.gui.drawing import Chooser

    slow, fast = FakeDrawing("ggui"), FakeDrawing("software")
    cost = {"ggui": [9.0, 0.30, 0.25, 0.32], "software": [5.0, 0.05, 0.08, 0.06]}  # first: compiling
    chooser = Chooser([slow, fast], trials=3)
    order = []
    while chooser.chosen is None:
        drawing = chooser.next()
        order.append(drawing.name)
        chooser.took(cost[drawing.name].pop(0))
    assert order == ["ggui", "software"] * 4  # turn about, so that both see the same load
    assert chooser.chosen is fast and chooser.next() is fast
    assert chooser.status() == "renderer: software 50 ms (ggui 250)"
    # A compile that makes the first frame slow does not decide: only the later frames count.
    chooser = Chooser([slow, fast], trials=1)
    for seconds in (0.01, 9.0, 0.30, 0.05):
        chooser.next()
        chooser.took(seconds)
    assert chooser.chosen is fast


def test_a_renderer_asked_for_by_name_is_used_from_the_first_frame():
    from taichi_sph.gui.drawing import Chooser

    only = FakeDrawing("ggui")
    chooser = Chooser([only])
    assert chooser.chosen is only and chooser.next() is only
    chooser.took(1.0)
    assert chooser.status() == "renderer: ggui"


@pytest.mark.parametrize("dim", [2, 3])
def test_the_scene_is_framed_beside_the_panel_and_in_the_whole_window_without_it(dim):
    from taichi_sph.gui import camera
    from taichi_sph.rendering.ggui import ParticleView
    from taichi_sph.rendering.software import _box_corners

    blocks = [{"lower": [0.0] * dim, "upper": [0.4, 0.3, 0.3][:dim]}]
    sim = simulation(scene(dim, blocks, fluid__spacing=0.05, domain__upper=[2.4, 1.4, 0.8][:dim]))
    view = ParticleView(sim, 1280, 720)
    corners = _box_corners(view.lower, view.upper)

    def columns():
        """Where the container's corners land across the window, as fractions of its width."""
        if dim == 2:
            return view.world_to_screen(corners)[:, 0]
        return camera.project(view.camera, corners, 1280 / 720)[:, 0]

    whole = columns()
    edge = controls.PLACE[0]
    view.fit(0.0, edge)
    beside = columns()
    assert beside.max() < edge and beside.min() > 0.0  # nothing under the panel, nothing cut off
    # Shrunk only as much as the strip is narrower than the window, not to a corner.
    assert beside.max() - beside.min() > 0.85 * edge * (whole.max() - whole.min())
    centre = 0.5 * (beside.max() + beside.min())
    assert abs(centre - 0.5 * edge) < 0.1 * edge
    view.fit(0.0, 1.0)
    np.testing.assert_allclose(columns(), whole, atol=1e-6)


def test_after_the_panel_hides_the_fluid_is_drawn_against_its_walls(pointer_setup):
    """H reframes the scene: the particles must move with the walls (the kernel that places the discs
    once kept the framing it was first compiled with). Seen in the pixels: the fluid touching the
    left wall and the floor is drawn against them, beside the panel and without it."""
    from taichi_sph.rendering.ggui import BOX_COLOR, ParticleView
    from taichi_sph.rendering.software import SoftwareRenderer

    sim = pointer_setup[0]
    view = ParticleView(sim, 640, 360)
    renderer = SoftwareRenderer(sim, 640, 360, "speed", view=view)
    wall = np.round(np.float32(BOX_COLOR) * 255).astype(int)

    x = sim.state()["x"]
    beside_wall = x[np.argmin(x[:, 0] + 1e-3 * np.abs(x[:, 1] - 0.1))]  # the lowest x, mid-height
    on_floor = x[np.argmin(x[:, 1] + 1e-3 * np.abs(x[:, 0] - 0.5))]

    def gaps():
        """Pixels from the left wall's line to the fluid on the row through a particle beside it, and
        from the floor's line up to the fluid in the column through a particle on it."""
        image = renderer.render().astype(int)
        is_wall = np.abs(image - wall).max(axis=2) <= 1
        is_fluid = ~is_wall & (np.abs(image - image[0, 0]).max(axis=2) > 8)
        row = int(360 - view.world_to_screen([beside_wall])[0][1] * 360)
        col = int(view.world_to_screen([on_floor])[0][0] * 640)
        return (np.nonzero(is_fluid[row])[0].min() - np.nonzero(is_wall[row])[0].min(),
                np.nonzero(is_wall[:, col])[0].max() - np.nonzero(is_fluid[:, col])[0].max())

    # The walls are drawn a disc radius out: a disc touching them leaves the gap its centre has.
    nearest = np.array([beside_wall[0], on_floor[1]]) - view.lower
    for right in (controls.PLACE[0] - 0.005, 1.0, controls.PLACE[0] - 0.005):
        view.fit(0.0, right)
        np.testing.assert_allclose(gaps(), nearest * view.scale, atol=1.5, err_msg=f"framed in 0-{right}")


def test_w_asks_for_the_other_style_and_the_surface_is_drawn_by_the_software_renderer():
    from taichi_sph.gui.drawing import Chooser
    from taichi_sph.replay import apply_view

    req = controls.Requests()
    controls.handle_keys(["w"], False, None, req)
    assert req.style
    ggui, software = FakeDrawing("ggui"), FakeDrawing("software")
    chooser = Chooser([ggui, software], trials=1)
    assert chooser.next("surface") is software
    chooser.took(5.0)  # a surface frame times nothing
    assert chooser.status() == "renderer: software (surface style)"
    assert chooser.best == {"ggui": float("inf"), "software": float("inf")}
    assert chooser.next() is ggui  # the timing goes on where it was
    # With render.renderer = "ggui" W still shows the surface: the software drawing is made for it.
    chooser = Chooser([ggui], surface=lambda: FakeDrawing("software"))
    assert chooser.next() is ggui and chooser.next("surface").name == "software"
    assert chooser.status() == "renderer: software (surface style)" and chooser.next() is ggui
    assert Chooser([ggui]).next("surface") is ggui  # the control: without one, GGUI's particles
    # A replay applies the style the input log recorded to its own view.
    view = type("View", (), {"dim": 3, "style": "particles"})()
    apply_view(view, {"style": "surface"}, 1.0)
    assert view.style == "surface"


def test_a_frame_drawn_over_the_last_one_is_the_frame_drawn_afresh():
    """In 3D the software renderer redraws (and copies to the window) only the tiles that have
    particles now or had them when last drawn, while the view stays (2D draws every frame whole):
    frame after frame, as the fluid moves and the view is orbited, the picture shown is that of a
    renderer that draws every tile, as a new one does."""
    from taichi_sph.rendering.software import SoftwareRenderer

    dim = 3
    blocks = [{"lower": [0.0] * dim, "upper": [0.3, 0.5, 0.3]}]
    raw = scene(dim, blocks, fluid__spacing=0.05, domain__upper=[1.0, 0.8, 0.4])
    raw["obstacle"] = [{"shape": "sphere", "center": [0.7, 0.2, 0.2], "radius": 0.08}]
    sim = simulation(raw)
    shown = SoftwareRenderer(sim, 320, 180, "none")

    def frame(steps=40):
        sim.advance(steps)  # the column collapses: particles leave tiles, enter others
        shown.draw()
        over = shown.to_display().copy()
        shown.signature = None  # the same state again, every tile drawn, as by a new renderer
        shown.draw()
        return over, shown.to_display()

    for k in range(4):
        if k == 2:
            shown.view.orbit(30.0, 20.0)
        over, whole = frame()
        np.testing.assert_array_equal(over, whole, err_msg=f"frame {k}")
    # The control: told that no tile held particles when last drawn, it leaves stale ones behind.
    shown.last_count.fill(0)
    over, whole = frame(150)
    assert not np.array_equal(over, whole)
    # The surface style too (its depth comes from the same tiles; the new style redraws every tile).
    shown.view.style = "surface"
    for k in range(3):
        over, whole = frame()
        np.testing.assert_array_equal(over, whole, err_msg=f"surface frame {k}")

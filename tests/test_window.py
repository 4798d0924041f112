"""The live window in a real X server (Xvfb, Mesa's software Vulkan), driven with xdotool.

Each session runs `taichi-sph view` as a person would. `--record-input` gives one line per frame,
so the test can follow the frames and read, in world coordinates, what the mouse did; `--save-state`
gives the final particles. Baselines, the same steps without the mouse, are the same scene stepped
in this process: the window runs the headless Scene, and on one backend the solver is
deterministic to the bit, so any difference is the mouse's doing.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import skip_or_fail
from taichi_sph import config
from taichi_sph.config.scales import reference_speed
from taichi_sph.simulation import Scene

CLI = [sys.executable, "-m", "taichi_sph"]
SUBSTEPS = 10
TANK_2D = """
[simulation]
dim = 2
[fluid]
spacing = 0.0125          # 80 × 16 = 1,280 particles
[domain]
upper = [1.0, 0.6]
[[block]]
lower = [0.0, 0.0]
upper = [1.0, 0.2]
[render]
width = 480
height = 320
"""
SURFACE_2D = 0.2
TANK_3D = """
[simulation]
dim = 3
[fluid]
spacing = 0.03            # 20 × 4 × 13 = 1,040 particles
[domain]
upper = [0.6, 0.5, 0.4]
[[block]]
lower = [0.0, 0.0, 0.0]
upper = [0.6, 0.12, 0.4]
[render]
width = 480
height = 320
"""
SURFACE_3D = 0.12


# --- the X server and the sessions ---------------------------------------------------------------
@pytest.fixture(scope="module")
def xserver():
    missing = [tool for tool in ("Xvfb", "xdotool", "import") if shutil.which(tool) is None]
    if missing:
        skip_or_fail(f"the window tests need {', '.join(missing)} (apt-get install xvfb xdotool imagemagick)")
    runtime_dir = tempfile.mkdtemp(prefix="taichi-sph-xdg-")
    read, write = os.pipe()
    # -displayfd: Xvfb picks a free display itself and says which once it accepts connections.
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24",
                             "-nolisten", "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        skip_or_fail("Xvfb did not start")
    env = dict(os.environ, DISPLAY=f":{number}", XDG_RUNTIME_DIR=runtime_dir)
    for _ in range(60):  # -displayfd says it listens; wait until a client is served as well
        if subprocess.run(["xdotool", "getdisplaygeometry"], env=env, capture_output=True).returncode == 0:
            break
        time.sleep(0.5)
    yield env
    proc.terminate()
    proc.wait(timeout=30)
    shutil.rmtree(runtime_dir, ignore_errors=True)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenes")
    paths = {}
    for name, text in (("tank_2d", TANK_2D), ("tank_3d", TANK_3D)):
        paths[name] = folder / f"{name}.toml"
        paths[name].write_text(text)
    return paths


@pytest.fixture(scope="module")
def baseline(scenes):
    """The state of a scene after N steps without the mouse, stepped here (kernels compile once)."""
    sims = {}

    def state(name: str, steps: int) -> dict:
        if name not in sims:
            sims[name] = Scene(config.load(scenes[name]))
        sim = sims[name]
        sim.reset()
        sim.advance(steps)
        return sim.state()

    return state


class Session:
    """`taichi-sph view` in the X server, with its frames followed through --record-input."""

    def __init__(self, env, folder: Path, name: str, scene: Path, *flags):
        self.env, self.name = env, name
        self.log, self.state_path = folder / f"{name}.jsonl", folder / f"{name}.npz"
        self.output = open(folder / f"{name}.out", "w+")
        cmd = CLI + ["view", str(scene), "--substeps", str(SUBSTEPS), "--record-input", str(self.log),
                     "--save-state", str(self.state_path), *map(str, flags)]
        self.cmd, self.folder = cmd, folder
        self._launch()
        self.wid = self._window()
        self.wait_frames(3)
        self.move(5, 5)  # without a window manager, keys go to the window under the pointer

    def _launch(self):
        self.output.seek(0)
        self.output.truncate()
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=self.output, stderr=subprocess.STDOUT,
                                     cwd=self.folder)

    def _refused_by_x(self) -> bool:
        """Whether the process ended because GLFW could not connect to the X server. (The file's
        offset is the child's too: it is moved only once the child is gone.)"""
        if self.proc.poll() is None:
            return False
        self.output.seek(0)
        return "cannot initialize GLFW" in self.output.read()

    def _window(self, timeout=300) -> str:
        deadline, retried = time.monotonic() + timeout, False
        while time.monotonic() < deadline:
            if not retried and self._refused_by_x():
                # GLFW could not reach the X server (seen once in CI, with the suite on both cores,
                # in the first session only): a connection that failed, not the window; start again.
                retried = True
                self._launch()
            self._alive()
            found = subprocess.run(["xdotool", "search", "--name", "taichi-sph"], env=self.env,
                                   capture_output=True, text=True).stdout.split()
            if found:
                return found[0]
            time.sleep(0.5)
        self.fail("no window appeared")

    def _alive(self):
        if self.proc.poll() is not None:
            self.fail(f"the window exited early ({self.proc.returncode})")

    def fail(self, what: str):
        if self.proc.poll() is None:
            self.proc.kill()
        self.output.seek(0)
        pytest.fail(f"{self.name}: {what}\n{self.output.read()[-3000:]}")

    def frames(self) -> int:
        try:
            with open(self.log) as f:
                return max(sum(1 for _ in f) - 1, 0)  # the first line is the header
        except FileNotFoundError:
            return 0

    def wait_frames(self, count: int, timeout=300):
        """Wait until `count` more frames have been shown."""
        target = self.frames() + count
        deadline = time.monotonic() + timeout
        while self.frames() < target:
            self._alive()
            if time.monotonic() > deadline:
                self.fail(f"stuck at frame {self.frames()}")
            time.sleep(0.02)

    def xdo(self, *args):
        subprocess.run(["xdotool", *map(str, args)], env=self.env, check=True, timeout=60)

    def move(self, x: float, y: float):
        self.xdo("mousemove", "--window", self.wid, int(round(x)), int(round(y)))

    def screenshot(self, folder: Path) -> np.ndarray:
        """The window as the X server shows it (`import -window root`, cropped), RGB, top row first."""
        import imageio.v3 as iio

        path = folder / f"{self.name}-screen.png"
        subprocess.run(["import", "-window", "root", str(path)], env=self.env, check=True, timeout=60)
        geometry = subprocess.run(["xdotool", "getwindowgeometry", "--shell", self.wid], env=self.env,
                                  capture_output=True, text=True, check=True).stdout
        g = dict(line.split("=") for line in geometry.split())
        x, y, w, h = (int(g[k]) for k in ("X", "Y", "WIDTH", "HEIGHT"))
        return iio.imread(path)[y:y + h, x:x + w, :3]

    def finish(self, timeout=300) -> int:
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.fail("did not exit")
        self.output.close()
        return code

    def records(self) -> list[dict]:
        with open(self.log) as f:
            return [json.loads(line) for line in f][1:]

    def saved(self) -> dict:
        with np.load(self.state_path) as data:
            return {k: data[k] for k in data.files}


def water_pixels(image: np.ndarray) -> np.ndarray:
    """Where the picture shows water (the colour map: deep blue to white foam), left of the panel."""
    rgb = image.astype(int)
    mask = ((rgb[..., 2] > 70) & (rgb[..., 2] - rgb[..., 0] > 40)) | (rgb.min(axis=-1) > 180)
    mask[:, int(0.74 * image.shape[1]):] = False
    return mask


def water_column(image: np.ndarray, x: int) -> tuple[int, int]:
    """The top and bottom rows of water in column x of the picture."""
    rows = np.nonzero(water_pixels(image)[:, x])[0]
    assert len(rows) > 10, "no water in that column of the window"
    return int(rows.min()), int(rows.max())


def near_path(x: np.ndarray, path: np.ndarray, radius: float) -> np.ndarray:
    """Which points lie within `radius` of the polyline `path`."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(((x[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return (np.linalg.norm(x[:, None] - closest, axis=-1) < radius).any(axis=1)


# --- 2D: pull, record, replay, screenshot ---------------------------------------------------------
@pytest.fixture(scope="module")
def pull_session(xserver, scenes, tmp_path_factory):
    """Left-drag from inside the water straight up and then sideways, recording the window."""
    folder = tmp_path_factory.mktemp("pull")
    s = Session(xserver, folder, "pull", scenes["tank_2d"], "--record", folder / "pull.mp4")
    screen = s.screenshot(folder)
    x0 = int(0.2 * screen.shape[1])
    top, bottom = water_column(screen, x0)
    s.xdo("key", "Up")  # a wider reach
    s.move(x0, (top + bottom) / 2)
    s.wait_frames(2)
    s.xdo("mousedown", 1)
    s.wait_frames(3)
    # About 1 m/s of simulated time: slow enough for the water to follow (it lags at higher speeds).
    path = [(x0, top - k * 8) for k in range(-1, 9)] + [(x0 + k * 8, top - 64) for k in range(1, 7)]
    for x, y in path:
        s.move(x, y)
        s.wait_frames(4)
    dragging = s.screenshot(folder)
    s.xdo("mouseup", 1)
    s.wait_frames(1)
    s.xdo("key", "Escape")
    return {"session": s, "code": s.finish(), "folder": folder, "screen": screen, "dragging": dragging}


def test_left_drag_pulls_fluid_along_the_cursor(pull_session, baseline, scenes):
    s = pull_session["session"]
    assert pull_session["code"] == 0, "Esc must quit with exit 0"
    records = s.records()
    pulls = [r["mouse"] for r in records if "mouse" in r]
    assert len(pulls) >= 20 and all(m["mode"] == 1 for m in pulls), "the drag did not reach the window"
    path = np.array([m["origin"][1] for m in pulls])
    radius = pulls[0]["radius"]
    assert path[:, 1].max() > SURFACE_2D + radius, "the cursor did not leave the water"
    derived = config.load(scenes["tank_2d"])["interaction"]["radius"]
    assert radius == pytest.approx(1.15 * derived, rel=1e-6), "the Up key widens the reach"

    live = s.saved()
    still = baseline("tank_2d", int(live["step"]))

    def lifted(x):  # particles carried out of the water, near where the cursor went
        return int((near_path(x, path, radius) & (x[:, 1] > SURFACE_2D + 0.5 * radius)).sum())

    assert lifted(still["x"]) <= 3, "without the mouse the water stays in its layer"
    assert lifted(live["x"]) >= 40, (lifted(live["x"]), lifted(still["x"]))
    # Carried, not blown apart: nothing moves much faster than the scene's own free-fall speed.
    v_ref = reference_speed(config.load(scenes["tank_2d"]).values)
    assert np.linalg.norm(live["v"], axis=1).max() < 1.5 * v_ref


def test_record_gives_a_playable_mp4_of_every_frame_shown(pull_session):
    import imageio.v3 as iio

    s = pull_session["session"]
    frames = iio.imread(pull_session["folder"] / "pull.mp4", index=None)  # decodes every frame
    assert len(frames) == len(s.records())
    assert frames.shape[1:] == (320, 480, 3)
    # The video shows what the window showed: water, and the panel's title bar on the right.
    assert water_pixels(frames[-1]).sum() > 2000
    assert np.all(np.abs(frames[-1].astype(int) - [41, 74, 122]) <= 12, axis=-1).sum() > 500


def test_replay_reproduces_the_live_session_exactly(pull_session, scenes):
    import imageio.v3 as iio

    s, folder = pull_session["session"], pull_session["folder"]
    out = folder / "replay"
    done = subprocess.run(CLI + ["run", str(scenes["tank_2d"]), "--replay", str(s.log), "--out", str(out),
                                 "--quiet", "--set", "render.width=320", "--set", "render.height=200"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    live = s.saved()
    with np.load(out / "final_state.npz") as replayed:
        for name in ("x", "v", "density", "pressure", "step", "time"):
            assert np.array_equal(replayed[name], live[name]), f"{name} differs from the live session"
    # Re-rendered headless at another resolution, one video frame per window frame.
    video = iio.imread(out / "video.mp4", index=None)
    assert video.shape == (len(s.records()), 200, 320, 3)


def test_screenshot_shows_fluid_ring_and_panel(pull_session):
    screen, dragging = pull_session["screen"], pull_session["dragging"]
    h, w, _ = screen.shape
    assert water_pixels(screen).sum() > 0.1 * h * 0.74 * w * 0.3, "no water in the window"
    panel = screen[:, int(0.75 * w):].astype(int)
    title = np.all(np.abs(panel - [41, 74, 122]) <= 3, axis=-1)  # ImGui's title bar
    text = panel.min(axis=-1) > 200  # white text on the panel
    assert title.sum() > 500 and text.sum() > 300, "no control panel"
    # While pulling, the ring around the cursor is drawn in its cyan.
    ring = (dragging[..., 0] < 130) & (dragging[..., 1] > 200) & (dragging[..., 2] > 220)
    assert ring[:, : int(0.74 * w)].sum() > 50, "no ring at the cursor"


# --- 2D: push, and the panel keeps the mouse to itself --------------------------------------------
@pytest.fixture(scope="module")
def push_session(xserver, scenes, tmp_path_factory):
    folder = tmp_path_factory.mktemp("push")
    s = Session(xserver, folder, "push", scenes["tank_2d"], "--max-frames", 90)
    # A left press on the panel's title bar, held: it belongs to the panel.
    s.move(0.9 * 480, 10)
    s.wait_frames(2)
    s.xdo("mousedown", 1)
    s.wait_frames(6)
    s.xdo("mouseup", 1)
    s.wait_frames(2)
    screen = s.screenshot(folder)
    x0 = int(0.3 * screen.shape[1])
    top, bottom = water_column(screen, x0)
    s.move(x0, (top + bottom) / 2)
    s.wait_frames(2)
    s.xdo("mousedown", 3)  # held until --max-frames closes the window
    code = s.finish()
    s.xdo("mouseup", 3)
    return s, code


def test_right_button_pushes_fluid_away(push_session, baseline):
    s, code = push_session
    assert code == 0, "--max-frames must end the session with exit 0"
    records = s.records()
    assert len(records) == 90
    pushes = [r["mouse"] for r in records if "mouse" in r]
    assert len(pushes) >= 20 and all(m["mode"] == -1 for m in pushes)
    centre, radius = np.array(pushes[-1]["origin"][1]), pushes[-1]["radius"]
    live = s.saved()
    still = baseline("tank_2d", int(live["step"]))

    def near(x):
        return int((np.linalg.norm(x - centre, axis=1) < 0.5 * radius).sum())

    assert near(still["x"]) >= 20, "the push point was not inside the water"
    assert near(live["x"]) <= 0.3 * near(still["x"]), (near(live["x"]), near(still["x"]))


def test_a_press_on_the_panel_does_not_stir_the_fluid(push_session):
    s, _ = push_session
    records = s.records()
    pressed = [r["frame"] for r in records if "LMB" in r.get("keys", [])]
    assert pressed, "the press on the panel never reached the window"
    assert not any(r.get("mouse", {}).get("mode") == 1 for r in records)


# --- 2D: reset, pause, single step, V, Esc --------------------------------------------------------
@pytest.fixture(scope="module")
def keys_session(xserver, scenes, tmp_path_factory):
    folder = tmp_path_factory.mktemp("keys")
    s = Session(xserver, folder, "keys", scenes["tank_2d"])
    for key, frames in (("r", 5), ("v", 6), ("v", 4), ("space", 10), ("Right", 5), ("c", 2)):
        s.xdo("key", key)
        s.wait_frames(frames)
    with_panel = s.screenshot(folder)
    s.xdo("key", "h")
    s.wait_frames(3)
    without_panel = s.screenshot(folder)
    s.xdo("key", "Escape")
    return s, s.finish(), folder, with_panel, without_panel


def frame_of(records, key: str) -> list[int]:
    return [r["frame"] for r in records if key in r.get("keys", [])]


def test_reset_pause_and_single_step(keys_session, baseline):
    s, code = keys_session[:2]
    assert code == 0, "Esc must quit with exit 0"
    records = s.records()
    (reset,), (pause,), (step,) = frame_of(records, "r"), frame_of(records, " "), frame_of(records, "Right")
    assert records[reset].get("reset")
    # Paused from the Space frame on, but for exactly one step at the Right arrow.
    assert all(r["steps"] == (1 if r["frame"] == step else 0) for r in records[pause:])
    assert len(records) - pause >= 15
    live = s.saved()
    assert live["step"] == SUBSTEPS * (pause - reset) + 1
    # R restored the initial state and nothing moved while paused: the state is exactly that of
    # the scene stepped from the start as many steps as the window took after the reset.
    still = baseline("tank_2d", int(live["step"]))
    for name in ("x", "v", "density", "pressure"):
        assert np.array_equal(live[name], still[name]), name


def test_v_key_records_the_frames_between_its_presses(keys_session):
    import imageio.v3 as iio

    s, _, folder = keys_session[:3]
    start, stop = frame_of(s.records(), "v")
    (video,) = (folder / "recordings").glob("tank_2d-*.mp4")
    assert len(iio.imread(video, index=None)) == stop - start


def test_c_cycles_the_colour_and_h_hides_the_panel(keys_session):
    s, _, _, with_panel, without_panel = keys_session
    colours = [r["view"]["color_by"] for r in s.records() if "color_by" in r.get("view", {})]
    assert colours == ["speed", "density"]

    def title_pixels(image):
        return int(np.all(np.abs(image.astype(int) - [41, 74, 122]) <= 3, axis=-1).sum())

    assert title_pixels(with_panel) > 500 and title_pixels(without_panel) == 0


# --- 3D: pull along the ray through the cursor, orbit, Ctrl-C --------------------------------------
@pytest.fixture(scope="module")
def orbit_session(xserver, scenes, tmp_path_factory):
    """Orbit with the middle button, then lift water with the left one, then Ctrl-C mid-drag."""
    folder = tmp_path_factory.mktemp("orbit")
    s = Session(xserver, folder, "orbit", scenes["tank_3d"], "--record", folder / "orbit.mp4")
    s.move(240, 60)
    s.wait_frames(2)
    s.xdo("mousedown", 2)  # the middle button turns the camera
    for k in range(1, 6):
        s.move(240 + 12 * k, 60)
        s.wait_frames(2)
    s.xdo("mouseup", 2)
    s.wait_frames(2)
    orbit_to = len(s.records())
    screen = s.screenshot(folder)
    rows, cols = np.nonzero(water_pixels(screen))
    x0 = int(np.median(cols))
    top, bottom = water_column(screen, x0)
    s.move(x0, (top + bottom) / 2)
    s.wait_frames(2)
    s.xdo("mousedown", 1)
    s.wait_frames(3)
    for k in range(1, 11):
        s.move(x0, (top + bottom) / 2 - 8 * k)
        s.wait_frames(4)
    s.proc.send_signal(2)  # Ctrl-C, with the water held up
    code = s.finish()
    s.xdo("mouseup", 1)
    return s, code, folder, orbit_to


def test_3d_left_drag_pulls_fluid_towards_the_ray(orbit_session, baseline):
    s, _, _, _ = orbit_session
    pulls = [r["mouse"] for r in s.records() if "mouse" in r]
    assert len(pulls) >= 20 and all(m["mode"] == 1 and "direction" in m for m in pulls)
    origin, direction = np.array(pulls[-1]["origin"][1]), np.array(pulls[-1]["direction"][1])
    radius = pulls[-1]["radius"]
    live = s.saved()
    still = baseline("tank_3d", int(live["step"]))

    def lifted(x):  # near the last ray, and out of the water
        offset = x - origin
        to_ray = offset - np.outer(offset @ direction, direction)
        return int(((np.linalg.norm(to_ray, axis=1) < radius) & (x[:, 1] > SURFACE_3D + 0.5 * radius)).sum())

    assert lifted(still["x"]) <= 3
    assert lifted(live["x"]) >= 20, (lifted(live["x"]), lifted(still["x"]))


def test_3d_middle_drag_orbits_the_camera_without_forcing(orbit_session):
    s, _, _, orbit_to = orbit_session
    orbiting = s.records()[:orbit_to]
    cameras = [r["view"]["camera"] for r in orbiting if "camera" in r.get("view", {})]
    assert len(cameras) >= 2, "the camera did not move"
    assert abs(cameras[-1][0] - cameras[0][0]) > 5.0, "the azimuth did not change"
    assert not any("mouse" in r for r in orbiting)


def test_ctrl_c_closes_the_window_with_its_outputs(orbit_session):
    import imageio.v3 as iio

    s, code, folder, _ = orbit_session
    assert code == 130
    assert len(iio.imread(folder / "orbit.mp4", index=None)) == len(s.records())
    assert int(s.saved()["step"]) == sum(r["steps"] for r in s.records())


# --- the bare command ---------------------------------------------------------------------------------
def test_bare_command_opens_the_dam_break_window_where_there_is_a_display(xserver, tmp_path):
    """`taichi-sph` with a display: the live window of configs/dam_break_2d.toml (docs/cli.md)."""
    output = open(tmp_path / "demo.out", "w+")
    proc = subprocess.Popen(CLI, env=xserver, cwd=tmp_path, stdout=output, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 300
        title = ""
        while "FPS" not in title:  # GGUI adds the frame rate to the title once frames run
            assert proc.poll() is None and time.monotonic() < deadline, "no running window"
            time.sleep(0.5)
            found = subprocess.run(["xdotool", "search", "--name", "taichi-sph"], env=xserver,
                                   capture_output=True, text=True).stdout.split()
            if found:
                title = subprocess.run(["xdotool", "getwindowname", found[0]], env=xserver,
                                       capture_output=True, text=True).stdout
        for args in (("mousemove", "--window", found[0], 20, 20), ("key", "Escape")):
            subprocess.run(["xdotool", *map(str, args)], env=xserver, check=True, timeout=60)
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    output.seek(0)
    text = output.read()
    assert " frames" in text and not (tmp_path / "media").exists(), text

"""`taichi-sph view`: the frame loop of the live window.

Each frame: read the keys, the panel and the mouse into one frame record; hand it to the stepping
process, which applies it with replay.apply_frame (the same function a headless replay uses) while
the window draws the state the last record left, with the mouse's ring; record the frame if asked;
show it (gui/stepping.py). The Scene is the one `run` builds from the same config, so the window
shows the same physics as headless runs, whatever the solver.
"""
import contextlib
import glob
import os
import sys
import time
from pathlib import Path

import taichi as ti

from .. import config, display, runtime
from ..errors import Interrupted, UserError
from ..io import files
from ..io import outdir
from ..io.outdir import OutputDir
from ..paths import REPO_ROOT
from ..rendering.ggui import ParticleView, ensure_runtime_dir
from .camera import OrbitCamera
from .controls import PLACE, Panel, Requests, handle_keys, live_keys, next_color
from .drawing import Chooser, SoftwareDrawing, drawings
from .overlay import Ring
from .pacing import Pacer, SessionTiming
from .pointer import Pointer
from .recording import ScreenRecorder
from . import stepping
from ..replay import InputLog

WINDOW_TITLE = "taichi-sph"


class WindowUnavailable(UserError):
    """No display, or GGUI could not open a window (no Vulkan)."""


def has_display() -> bool:
    return display.problem() is None


MAX_SCENES = 64  # buttons in the panel's scene list
MAX_SCENE_LABEL = 60  # characters of a scene's name shown on its button


def scene_files(current: str) -> list[tuple[str, str]]:
    """(path, name) of the scenes the panel offers: the repository's configs/ and the current folder.
    Whatever a folder holds (names in no encoding, control characters, ImGui's `##`, thousands of
    files, entries that cannot be read), each name is a label ImGui shows as it is."""
    folders = [REPO_ROOT / "configs"]
    if os.path.isfile(current):
        folders.append(Path(current).resolve().parent)
    found = {}
    for folder in folders:
        try:
            paths = sorted(folder.glob("*.toml"))
        except OSError:  # a folder this user may not list
            continue
        for path in paths:
            if _is_file(path):
                found.setdefault(_label(path.stem), str(path))
    return [(path, name) for name, path in sorted(found.items())[:MAX_SCENES]]


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:
        return False


def _label(stem: str) -> str:
    # Undecodable bytes (kept by Python as surrogates, which no UTF-8 string for ImGui may hold) show
    # as U+FFFD; "##" would make ImGui hide the rest of the label and share its id.
    text = stem.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    text = "".join(ch if ch.isprintable() else "?" for ch in text).replace("##", "#_")
    if len(text) > MAX_SCENE_LABEL:
        text = text[:MAX_SCENE_LABEL - 3] + "..."
    return text if text.strip() else "?"


def view(cfg, arch: str, max_frames: int | None = None, save_state: str | None = None,
         record: str | None = None, record_input: str | None = None, substeps: int | None = None,
         overwrite: bool = False) -> int:
    for path, flag in ((save_state, "--save-state"), (record, "--record"), (record_input, "--record-input")):
        folder = os.path.dirname(os.path.abspath(path)) if path else None
        if folder and not (os.path.isdir(folder) and os.access(folder, os.W_OK)):
            raise UserError(f"cannot write {path}: expected an existing, writable folder", source=flag)
    # The folders of the files it writes are owned as a run's is (outdir.py): locked, no links,
    # nothing of the user's overwritten; a folder refused is bad input, found before the window is tried.
    owned = _output_folders(((save_state, "--save-state"), (record, "--record"),
                             (record_input, "--record-input")), overwrite)
    for folder in owned:
        folder.check()  # creates nothing: a refused window leaves nothing in the folder
    # Asked before Taichi: GLFW ends the process itself when DISPLAY names no server (display.py).
    problem = display.problem()
    if problem is not None:
        raise WindowUnavailable(f"{problem}: expected a desktop session; `taichi-sph run CONFIG` works "
                                f"without one", source="view")
    with contextlib.ExitStack() as stack:
        for folder in owned:
            stack.enter_context(folder)
        for path in (save_state, record, record_input):  # listed now: the input log is written by a
            if path is not None:                         # plain open()
                outdir.claim(path)
        steps = stepping.start(arch)  # first: its start-up overlaps the window's
        stack.callback(steps.close)
        runtime.init(arch, threads=stepping.WINDOW_THREADS if steps.overlapped else None)
        ensure_runtime_dir()
        app = App(cfg, steps, max_frames=max_frames, save_state=save_state, record=record,
                  record_input=record_input, substeps=substeps)
        return app.run()


def _output_folders(outputs, overwrite: bool) -> list[OutputDir]:
    """An OutputDir per folder that the given (path, flag) outputs write into, claiming their names."""
    folders: dict[str, list] = {}
    for path, flag in outputs:
        if path is None:
            continue
        folder, name = os.path.split(os.path.abspath(path))
        if any(name == other for other, _ in folders.get(folder, [])):
            raise UserError(f"{path} is named by two flags: expected a file of its own for each", source=flag)
        folders.setdefault(folder, []).append((name, flag))
    # Claims are glob patterns: a name of the user's such as "take[1].mp4" is escaped to be itself.
    return [OutputDir(folder, [glob.escape(name) for name, _ in names], flag=" and ".join(f for _, f in names),
                      clear=False, overwrite=overwrite) for folder, names in folders.items()]


class App:
    def __init__(self, cfg, steps, max_frames=None, save_state=None, record=None, record_input=None,
                 substeps=None):
        self.stepping = steps  # stepping.Process, or stepping.Serial
        self.width, self.height = cfg["render"]["width"], cfg["render"]["height"]
        try:
            self.window = ti.ui.Window(WINDOW_TITLE, (self.width, self.height), vsync=False,
                                       fps_limit=240)
        except Exception as e:  # GGUI raises plain Exceptions (no Vulkan, no X server, ...)
            raise WindowUnavailable(f"cannot open a GGUI window: {e}", source="view") from None
        self.gui = self.window.get_gui()
        self.panel = Panel(self.width, self.height)
        self.ring = Ring(self.height)
        self.pacer = Pacer(substeps)
        self.timing = SessionTiming()
        self.recorder = ScreenRecorder(cfg["render"]["fps"])
        self.max_frames, self.save_state = max_frames, save_state
        self.scenes = scene_files(cfg.source)
        self.load(cfg)
        self.input_log = InputLog(record_input, cfg) if record_input else None
        if record:
            self.recorder.start(record, self.width, self.height)
        self.frames = self.last_steps = 0
        self.last_seconds = (0.0, 0.0)  # the last frame's stepping and drawing
        self.drawing_seconds = self.waited = 0.0

    # --- scenes --------------------------------------------------------------------------------
    def load(self, cfg):
        self.cfg = cfg
        self.scene_name = cfg.name
        self.sim = self.stepping.load(cfg)  # the Scene, or a Mirror of the other process's
        self.view = ParticleView(self.sim, self.width, self.height, cfg["render"]["color_by"])
        self._frame_scene()
        self.chooser = Chooser(drawings(self.view, cfg["render"]["renderer"]),
                               surface=lambda: SoftwareDrawing(self.view))
        self.orbit = OrbitCamera(self.view) if self.sim.dim == 3 else None
        self.pointer = Pointer(self.sim, self.view, self.orbit)
        self.color_by = cfg["render"]["color_by"]
        self.particle_scale = 1.0
        # Read back from the fields: the f32 values round-trip exactly through the sliders.
        self.values = {key: self.sim.get(key) for key in live_keys(self.sim)}
        self.initial = dict(self.values)
        self.paused, self.diverged, self.message = False, False, None
        self.recorded_view = {}
        self.max_speed = 0.0

    def switch(self, path: str):
        try:
            cfg = config.load(path)
        except UserError as e:
            self.message = str(e)
            return
        if self.input_log is not None:
            print(f"the input recording {self.input_log.path} ends at the change of scene",
                  file=sys.stderr)
            self.input_log.close()
            self.input_log = None
        self.load(cfg)

    # --- the loop ------------------------------------------------------------------------------
    def run(self) -> int:
        # Ctrl-C (or SIGTERM) ends the session after the frame in hand, so that the video, the input
        # recording and the saved state all stop at the same frame; a second one interrupts at once;
        # none cuts short the closing of the files (runner.StopRequests).
        from ..runner import StopRequests

        self.last = time.perf_counter()
        failed = None
        with StopRequests() as stop:
            try:
                while self.window.running and stop.signum is None and self.frame():
                    self.frames += 1
                    self.timing.frame(self.last_steps, self.values["simulation.dt"], *self.last_seconds,
                                      waiting=self.waited if self.stepping.overlapped else None)
                    if self.max_frames and self.frames >= self.max_frames:
                        break
            except Interrupted:
                pass
            except stepping.SteppingFailed as e:
                failed = e
            finally:
                stop.shield()
                self.recorder.stop()
                if self.input_log is not None:
                    self.input_log.close()
                if failed is None:
                    try:
                        self._finish()
                    except stepping.SteppingFailed as e:
                        failed = e
        print(self.timing.summary(self.sim.n), file=sys.stderr)
        print(self.chooser.status(), file=sys.stderr)
        if failed is not None:
            lost = "; --save-state wrote nothing (the state was the process's)" if self.save_state else ""
            print(f"error: {failed}{lost}", file=sys.stderr)
            return failed.exit_code
        if stop.signum is not None:
            print("interrupted", file=sys.stderr)
            return 128 + stop.signum
        return 3 if self.diverged else 0

    def _finish(self):
        """The record in hand is stepped (its frame was shown and logged) and checked; the state saved."""
        done = self.stepping.collect()
        if done is not None:
            self._check(done.stats)
        if self.save_state:
            files.write_npz(self.save_state, self.stepping.state())

    def frame(self) -> bool:
        """One frame; False when the window should close."""
        window = self.window
        # The last frame's steps: overlapped, they ran while it was drawn; they pause a diverged
        # scene before this frame's record is made.
        started = time.perf_counter()
        done = self.stepping.collect()
        now = time.perf_counter()
        self.waited = now - started
        if done is None:  # the first frame of a scene
            self.last_steps, self.last_seconds = 0, (0.0, 0.0)
        else:
            self._check(done.stats)
            frame_seconds = now - self.last
            self.pacer.update(done.steps, done.seconds, frame_seconds, self.values["simulation.dt"],
                              running=not self.paused,
                              drawing=frame_seconds - self.waited if self.stepping.overlapped else None)
            self.last_steps, self.last_seconds = done.steps, (done.seconds, self.drawing_seconds)
        self.last = now
        keys = [e.key for e in window.get_events(ti.ui.PRESS)]
        window.get_events(ti.ui.RELEASE)  # drop them: buttons and keys are polled
        req = Requests()
        handle_keys(keys, window.is_pressed(ti.ui.SHIFT), self.pointer, req)
        u, v = window.get_cursor_pos()
        pressed = any(key in ("LMB", "RMB", "MMB") for key in keys)
        self.panel.watch(u, v, window.is_pressed(ti.ui.LMB), pressed)
        if self.panel.visible:
            self.panel.draw(self.gui, self, req)
        if req.quit:
            return False
        if req.scene:
            self.switch(req.scene)
            return True
        if req.record:
            self.recorder.toggle(self.scene_name, self.width, self.height)
        if req.panel:
            self.panel.visible = not self.panel.visible
            self._frame_scene()
        if req.next_color:
            self.color_by = next_color(self.color_by)  # each field keeps its own colour range
        if req.style:
            self.view.style = "surface" if self.view.style == "particles" else "particles"
        if req.pause:
            self.paused = not self.paused
        if req.step:
            self.paused = True
        if req.reset:
            self.diverged, self.message = False, None
        steps = 1 if req.step else 0 if self.paused else self.pacer.steps
        self.values.update(req.set)
        dt = self.values["simulation.dt"]
        mouse = self.pointer.update(window, self.panel, steps, dt, pressed)

        record = {"steps": steps}
        for name, value in (("keys", keys), ("set", req.set), ("reset", req.reset),
                            ("emitters", req.emitters and self.sim.emitters.count > 0), ("mouse", mouse),
                            ("view", self._view_changes())):
            if value:
                record[name] = value
        self.stepping.submit(record)  # overlapped: stepped while the last state is drawn
        if self.input_log is not None:
            self.input_log.write(record)

        self.view.radius = self.base_radius * self.particle_scale
        drawing, drawn = self.chooser.next(self.view.style), time.perf_counter()
        drawing.draw(window, self.color_by)
        outline = self.pointer.outline()
        if outline is not None:
            self.ring.draw(window.get_canvas(), outline, self.pointer.mode)
        if self.panel.check_pending and self.panel.visible:
            self.panel.check_place(window.get_image_buffer_as_numpy())
        self.recorder.capture(window)
        window.show()
        self.drawing_seconds = time.perf_counter() - drawn
        self.chooser.took(self.drawing_seconds)
        return True

    def _frame_scene(self):
        """Frame the scene beside the panel while it shows, in the whole window while it is hidden."""
        self.view.fit(0.0, PLACE[0] - 0.005 if self.panel.visible else 1.0)
        self.base_radius = self.view.radius  # 2D: the disc size follows the framing

    def _view_changes(self) -> dict:
        """The view settings that changed since the last frame (all of them at first)."""
        current = {"color_by": self.color_by, "particle_scale": self.particle_scale, "style": self.view.style}
        if self.orbit is not None:
            current["camera"] = self.orbit.state()
        changed = {k: v for k, v in current.items() if self.recorded_view.get(k) != v}
        self.recorded_view.update(changed)
        return changed

    def _check(self, stats: dict):
        self.max_speed = stats["max_speed"]
        if stats["problem"] and not self.diverged:
            self.diverged, self.paused = True, True
            self.message = (f"diverged at step {self.sim.step_count} (t = {self.sim.time:.4g} s): "
                            f"{stats['problem']}. Paused: R resets.")
            print(f"error: {self.message}", file=sys.stderr)

    def status_lines(self) -> list[str]:
        pacer, n = self.pacer, self.sim.n
        steps = self.last_steps
        rate = n * steps * pacer.fps
        pace = "paused" if self.paused else f"{pacer.sim_rate:.2g}x real time"
        lines = [f"{pacer.fps:.1f} FPS   {n:,} particles",
                 f"t = {self.sim.time:.3f} s   {pace}",
                 f"{steps} steps/frame   {rate / 1e6:.2f} M particle-steps/s",
                 f"max |v| = {self.max_speed:.2f} m/s",
                 self.chooser.status()]
        short = pacer.shortfall(self.values["simulation.dt"]) if pacer.auto and not self.paused else None
        return lines + [short] if short else lines

"""The control panel (ImGui through GGUI) and the keyboard: both turn into one frame's Requests.

GGUI does not say where ImGui has put the panel, or whether the mouse is over it, so the panel
keeps its own rectangle, and keeps ImGui to it: ImGui lets a person drag a panel by its title or
background, resize or collapse it, and GGUI places a panel only the first time it sees its name.
After every press that began on the panel, the frame checks that the panel's title bar is still
where the rectangle says; if not, the panel is re-created under a new ImGui name at its place.
"""
from dataclasses import dataclass, field

import numpy as np

from .. import config
from ..config.keys import BY_KEY, COLOR_FIELDS, PARAMS
from .pacing import MAX_STEPS

TITLE = "taichi-sph"
PLACE = (0.745, 0.01, 0.25, 0.98)  # x, y, width, height as fractions of the window, y down
TITLE_PX = 19  # ImGui's title bar: 13 px font + 2 × 3 px padding
TITLE_COLOR = (0.16, 0.29, 0.48)  # ImGui's dark style, TitleBgActive (the panel just clicked has focus)
ERROR_COLOR = (1.0, 0.45, 0.35)
HELP = (
    "Left drag: pull fluid, right drag: push",
    "Up/Down: mouse radius (Shift: strength)",
    "Space: pause    Right: one step",
    "R: reset   C: colour   V: record video",
    "E: emitters on/off (scenes with [[emitter]])",
    "W: particles / water surface",
    "H: hide this panel    Esc: quit",
)
HELP_3D = ("Middle or Shift+left drag: orbit", "Shift+right drag: zoom")


@dataclass
class Requests:
    """What the keys and the panel asked for in one frame."""

    pause: bool = False  # toggle
    step: bool = False
    reset: bool = False
    next_color: bool = False
    record: bool = False  # toggle
    panel: bool = False  # toggle
    emitters: bool = False  # toggle every [[emitter]]
    style: bool = False  # particles ↔ the water's surface
    quit: bool = False
    scene: str | None = None
    set: dict = field(default_factory=dict)  # live parameter changes, by config key


def handle_keys(keys: list[str], shift: bool, pointer, req: Requests):
    for key in keys:
        if key == " ":
            req.pause = True
        elif key == "Right":
            req.step = True
        elif key == "r":
            req.reset = True
        elif key == "c":
            req.next_color = True
        elif key == "v":
            req.record = True
        elif key == "h":
            req.panel = True
        elif key == "e":
            req.emitters = True
        elif key == "w":
            req.style = True
        elif key == "Escape":
            req.quit = True
        elif key in ("Up", "Down"):
            pointer.resize(up=key == "Up", strength=shift)


def live_keys(sim) -> list[str]:
    """The parameters this scene can change while it runs (its solver's and walls'), in the order
    config/keys.py declares them: a new solver brings its own sliders."""
    return [p.key for p in PARAMS if p.live and p.key in sim.live]


def next_color(current: str) -> str:
    return COLOR_FIELDS[(COLOR_FIELDS.index(current) + 1) % len(COLOR_FIELDS)]


class Panel:
    def __init__(self, width: int, height: int):
        self.width, self.height = width, height
        x, y, w, h = PLACE
        self.rect = (x * width, y * height, w * width, h * height)  # pixels: left, top, width, height
        self.visible = True
        self.generation = 0  # bumped to re-create the panel at its place
        self.pressed = False  # a press that began on the panel is held
        self.check_pending = False

    @property
    def name(self) -> str:
        return TITLE if not self.generation else f"{TITLE}##{self.generation}"

    def contains(self, u: float, v: float) -> bool:
        """Is canvas point (u, v) (y up, [0, 1]²) over the panel?"""
        if not self.visible:
            return False
        x, y = u * self.width, (1.0 - v) * self.height
        left, top, w, h = self.rect
        return left <= x <= left + w and top <= y <= top + h

    def watch(self, u: float, v: float, held: bool, pressed: bool):
        """Follow the left button: after a press that began on the panel, check its place."""
        if pressed and held and self.contains(u, v):
            self.pressed = True
        elif not held and self.pressed:
            self.pressed, self.check_pending = False, True

    def check_place(self, image):
        """`image`: the window as GGUI holds it, (width, height, 4) floats, y up."""
        self.check_pending = False
        left, top, w, _ = self.rect
        probes = [(left + w - 6, top + 4), (left + w - 6, top + TITLE_PX - 5), (left + 0.8 * w, top + 9)]
        found = 0
        for x, y in probes:
            x, y = int(x), int(self.height - 1 - y)
            if 0 <= x < image.shape[0] and 0 <= y < image.shape[1]:
                found += bool(np.all(np.abs(image[x, y, :3] - TITLE_COLOR) < 0.02))
        if found < 2:
            self.generation += 1

    # --- what is on it -------------------------------------------------------------------------
    def draw(self, gui, app, req: Requests):
        with gui.sub_window(self.name, *PLACE) as g:
            g.text(f"{app.scene_name}  ({app.sim.dim}D, {app.sim.solver.name})")
            for line in app.status_lines():
                g.text(line)
            if app.message:
                g.text(app.message, color=ERROR_COLOR)
            req.pause |= g.button("Run  (Space)" if app.paused else "Pause  (Space)")
            req.step |= g.button("Step  (Right)")
            req.reset |= g.button("Reset  (R)")
            req.next_color |= g.button(f"Colour: {app.color_by}  (C)")
            req.record |= g.button("Stop recording  (V)" if app.recorder.active else "Record video  (V)")
            if app.sim.emitters.count:
                on = app.sim.emitters.enabled[0]
                req.emitters |= g.button("Emitters off  (E)" if on else "Emitters on  (E)")

            pacer = app.pacer
            auto = g.checkbox("auto steps/frame", pacer.auto)
            if auto != pacer.auto:
                pacer.auto, pacer.fixed = auto, None if auto else pacer.steps
            if not pacer.auto:
                pacer.fixed = pacer.steps = g.slider_int("steps", pacer.fixed, 1, MAX_STEPS)

            g.text("Fluid")
            self._parameters(g, app, req)

            g.text("Mouse")
            pointer = app.pointer
            for name in ("radius", "strength", "damping"):  # carried by each frame's mouse record
                lo, hi = _around(float(app.cfg["interaction"][name]))
                setattr(pointer, name, g.slider_float(_label(f"interaction.{name}"),
                                                      getattr(pointer, name), lo, hi))

            g.text("Particles")
            app.particle_scale = g.slider_float("size", app.particle_scale, 0.25, 3.0)

            g.text("Scenes")
            for path, name in app.scenes:
                if g.button(name + ("  (shown)" if name == app.scene_name else "")):
                    req.scene = path
            for line in HELP + (HELP_3D if app.sim.dim == 3 else ()):
                g.text(line)

    def _parameters(self, g, app, req: Requests):
        """One slider per live parameter (a vector: one per component), acting on the next step."""
        bound = _stability_bound(app)
        for key in app.values:
            p, value, initial = BY_KEY[key], app.values[key], app.initial[key]
            if isinstance(value, list):
                new = list(value)
                lo, hi = p.slider or (-10.0, 10.0)
                for a, axis in enumerate("xyz"[:len(value)]):
                    new[a] = g.slider_float(f"{p.name} {axis}", value[a], lo, hi)
            else:
                lo, hi = p.slider or _around(initial)
                if key == "simulation.dt":
                    hi = min(hi, bound)
                # ImGui shows three decimals: time steps are shown in ms.
                scale = 1e3 if key == "simulation.dt" else 1.0
                shown = value * scale
                got = g.slider_float(_label(key), shown, lo * scale, hi * scale)
                # Untouched, ImGui hands back its float32 copy of what it was given.
                new = value if got == float(np.float32(shown)) else got / scale
                if key == "simulation.dt" and new > bound:
                    new = bound  # a stiffer fluid lowered the bound under the current step
            if new != value:
                req.set[key] = new


LABELS = {"simulation.dt": "dt [ms]", "interaction.radius": "radius [m]"}


def _label(key: str) -> str:
    return LABELS.get(key, BY_KEY[key].name)


def _around(value: float) -> tuple[float, float]:
    return (value / 10.0, value * 10.0) if value > 0 else (0.0, 1.0)


def _stability_bound(app) -> float:
    """The solver's largest stable time step for the current values of the sliders."""
    return config.stability_bound(app.cfg, app.values)[0]

"""How the window draws the fluid: GGUI's own canvas and scene, or the software renderer's frame shown
through `canvas.set_image`. With `render.renderer = "auto"` the window times both on its first frames
and keeps the faster: which one wins depends on the machine (on a CPU with lavapipe, the software
renderer by far; with a GPU's Vulkan driver, likely GGUI), so it is measured, not guessed."""
from ..rendering.software import SoftwareRenderer

TRIALS = 3  # timed frames per renderer, after one untimed frame each (compiling, first uploads)


class GguiDrawing:
    name = "ggui"

    def __init__(self, view):
        self.view = view

    def draw(self, window, color_by: str):
        self.view.draw(window, color_by)


class SoftwareDrawing:
    name = "software"

    def __init__(self, view):
        self.renderer = SoftwareRenderer(view.sim, view=view)

    def draw(self, window, color_by: str):
        self.renderer.draw(color_by)
        show_packed(window.get_canvas(), self.renderer.to_display())


def show_packed(canvas, pixels):
    """canvas.set_image for a frame already in the canvas's own format (RGBA8 in u32, (width, height),
    y up): set_image would first copy it into that format through a kernel of its own, a third of
    the software renderer's frame time here. This is set_image's last step (Taichi 1.7.4, pinned)."""
    from taichi.ui.utils import get_field_info

    canvas.canvas.set_image(get_field_info(pixels))


def drawings(view, choice: str) -> list:
    """The candidates for `render.renderer = choice`."""
    if choice == "ggui":
        return [GguiDrawing(view)]
    if choice == "software":
        return [SoftwareDrawing(view)]
    return [GguiDrawing(view), SoftwareDrawing(view)]


class Chooser:
    """Hands out a drawing per frame: over the first frames each candidate in turn (one untimed
    frame each, then TRIALS timed ones each), then the one whose best frame was fastest.
    `took(seconds)` reports what the frame just handed out cost (drawing it and showing it).
    `surface`: makes the software drawing for the surface style where no candidate is one
    (render.renderer = "ggui": W still shows the surface, which only the software renderer draws)."""

    def __init__(self, candidates: list, trials: int = TRIALS, surface=None):
        self.candidates = candidates
        self.software = next((c for c in candidates if c.name == "software"), None)
        self.make_software = surface
        self.best = {c.name: float("inf") for c in candidates}
        self.plan = [c for _ in range(trials + 1) for c in candidates] if len(candidates) > 1 else []
        self.warm = len(candidates)  # the first frame of each is not timed
        self.chosen = None if self.plan else candidates[0]
        self.current = None  # the drawing handed out last, if it is being timed
        self.surface = False  # the last frame was the surface style's

    def next(self, style: str = "particles"):
        """The drawing for this frame. The surface style only the software renderer draws: while it
        is on, that one is used (and the timing waits)."""
        if style == "surface" and self.software is None and self.make_software is not None:
            self.software = self.make_software()
        self.surface = style == "surface" and self.software is not None
        if self.surface:
            self.current = None
            return self.software
        self.current = self.chosen if self.chosen is not None else self.plan.pop(0)
        return self.current

    def took(self, seconds: float):
        if self.chosen is not None or self.current is None:  # decided, or a surface frame
            return
        if self.warm > 0:
            self.warm -= 1
        else:
            self.best[self.current.name] = min(self.best[self.current.name], seconds)
        if not self.plan:
            self.chosen = min(self.candidates, key=lambda c: self.best[c.name])

    def status(self) -> str:
        if self.surface:
            return "renderer: software (surface style)"
        if self.chosen is None:
            return "renderer: timing ggui against software"
        name = self.chosen.name
        if self.best[name] == float("inf"):  # asked for by name: not timed
            return f"renderer: {name}"
        others = ", ".join(f"{other} {1e3 * t:.0f}" for other, t in self.best.items() if other != name)
        return f"renderer: {name} {1e3 * self.best[name]:.0f} ms ({others})"  # short: the panel is narrow

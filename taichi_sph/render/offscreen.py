"""Frames of a simulation as RGB arrays: GGUI in an invisible window (Vulkan), or, where no Vulkan can
be had, the software renderer (software.py). `render.renderer = "auto"` takes the faster of the two
where both work, and falls back to software where GGUI does not."""
import os
import sys
import tempfile
import time

import numpy as np

from ..errors import UserError
from .ggui import ParticleView, ensure_runtime_dir


IMGUI_INI = "imgui.ini"


class OffscreenRenderer:
    name = "ggui"

    def __init__(self, sim, width: int, height: int, color_by: str):
        import taichi as ti

        ensure_runtime_dir()
        self._ini_was_there = os.path.exists(IMGUI_INI)
        # Taichi's C++ layer prints its own lines when Vulkan is missing: keep them for our message.
        failure = None
        with _CapturedStderr() as captured:
            try:
                self.window = ti.ui.Window("taichi-sph", (width, height), show_window=False, vsync=False)
            except Exception as e:  # Taichi raises RuntimeError("Vulkan must be available for GGUI")
                failure = e
        if failure is not None:
            said = " ".join(line.strip() for line in captured.text.splitlines() if line.strip())
            raise VulkanUnavailable(f"{failure}" + (f"; {said}" if said else ""))
        captured.replay()
        self.view = ParticleView(sim, width, height, color_by)

    def render(self) -> np.ndarray:
        """The current state as an (height, width, 3) uint8 image, top row first."""
        self.view.draw(self.window)
        rgba = self.window.get_image_buffer_as_numpy()  # (width, height, 4) floats, y up
        rgb = np.clip(rgba[:, :, :3] * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return np.ascontiguousarray(np.flipud(rgb.transpose(1, 0, 2)))

    def close(self):
        """Destroy the window; ImGui then saves its layout to ./imgui.ini, which is no output of ours."""
        self.window.destroy()
        if not self._ini_was_there and os.path.exists(IMGUI_INI):
            os.remove(IMGUI_INI)


class VulkanUnavailable(RuntimeError):
    pass


def make_renderer(sim, render: dict, source: str = "<config>"):
    """The renderer `render.renderer` asks for. `auto`: where GGUI can render, both are timed on the
    first frames and the faster kept (`measured_ms` on it says what each took); where it cannot, the
    software renderer, which `auto` says once on stderr."""
    from .software import SoftwareRenderer

    args = (sim, render["width"], render["height"], render["color_by"])
    choice = render["renderer"]
    if render["style"] == "surface":  # a style only the software renderer draws
        if choice == "ggui":
            raise UserError('render.style = "surface" is drawn by the software renderer only: expected '
                            '"auto" or "software"', source=source, key="render.renderer")
        return SoftwareRenderer(*args)
    if choice == "software":
        return SoftwareRenderer(*args)
    try:
        ggui = OffscreenRenderer(*args)
    except VulkanUnavailable as e:
        if choice == "ggui":
            raise UserError(f'"ggui" needs Vulkan, which is not available here ({e}): expected "auto" or '
                            f'"software"', source=source, key="render.renderer") from None
        print(f"note: GGUI cannot render here ({e}); using the software renderer", file=sys.stderr)
        return SoftwareRenderer(*args)
    if choice == "ggui":
        return ggui
    candidates = {"ggui": ggui, "software": SoftwareRenderer(*args)}
    name, seconds = fastest({k: r.render for k, r in candidates.items()})
    for other, renderer in candidates.items():
        if other != name:
            renderer.close()
    chosen = candidates[name]
    chosen.measured_ms = {k: 1e3 * t for k, t in seconds.items()}
    return chosen


def fastest(draws: dict, rounds: int = 3):
    """The name of the fastest of `draws` (name → a function that draws a frame), and the best time of
    each over `rounds` interleaved rounds, after one untimed call each (JIT compiling, first uploads).
    Taken on the machine at hand: which one wins depends on it (lavapipe's GGUI against Taichi on
    the CPU, a GPU's), and guessing it from the backend's name was wrong both ways."""
    import taichi as ti

    for draw in draws.values():
        draw()
    ti.sync()
    best = {name: float("inf") for name in draws}
    for _ in range(rounds):
        for name, draw in draws.items():
            started = time.perf_counter()
            draw()
            ti.sync()
            best[name] = min(best[name], time.perf_counter() - started)
    return min(best, key=best.get), best


class _CapturedStderr:
    """Redirect file descriptor 2 (where C++ writes too) into a temporary file for a while."""

    def __enter__(self):
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode(errors="replace")
        self._file.close()

    def replay(self):
        sys.stderr.write(self.text)

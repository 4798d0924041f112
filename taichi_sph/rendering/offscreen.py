"""Frames of a simulation as RGB arrays: GGUI in an invisible window (Vulkan), or, where no Vulkan can
be had, the software renderer (software.py). `render.renderer = "auto"` takes the faster of the two
where both work, and falls back to software where GGUI does not. The choice is remembered per
machine and scene size (CHOICES, under the user's cache folder), so only the first run of a size on
a machine pays for timing both."""
import json
import math
import os
import platform
import sys
import tempfile
import time

import numpy as np

from ..display import IMGUI_INI
from ..errors import UserError
from .ggui import ParticleView, ensure_runtime_dir, render_settings


class OffscreenRenderer:
    name = "ggui"

    def __init__(self, sim, width: int | None = None, height: int | None = None, color_by: str | None = None,
                 **render):
        """Render settings as ggui.render_settings takes them (the scene's, where not passed)."""
        import taichi as ti

        settings = render_settings(sim, width, height, color_by, **render)
        width, height = settings["width"], settings["height"]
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
        self.view = ParticleView(sim, **settings)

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
    """The renderer `render.renderer` asks for, drawing with the settings `render` (the render.* keys
    by their short names: the scene's `config["render"]`, or the Python API's). `auto`: the one
    remembered for this machine and scene size, else, where GGUI can render, both timed (choose) and
    the faster kept and remembered; where GGUI cannot render, the software renderer, which `auto`
    says once on stderr. On the renderer: `measured_ms` (what each took, when they were timed, now or
    when remembered), `choice` ("measured" or "remembered") and `choice_seconds` (what choosing
    cost this run)."""
    from .software import SoftwareRenderer

    choice = render["renderer"]
    if render["style"] == "surface":  # a style only the software renderer draws
        if choice == "ggui":
            raise UserError('render.style = "surface" is drawn by the software renderer only: expected '
                            '"auto" or "software"', source=source, key="render.renderer")
        return SoftwareRenderer(sim, **render)
    if choice == "software":
        return SoftwareRenderer(sim, **render)
    key = choice_key(sim, render) if choice == "auto" else None
    remembered = recall(key) if key else None
    if remembered is not None and remembered["renderer"] == "software":
        return _chosen(SoftwareRenderer(sim, **render), remembered["ms"], "remembered", 0.0)
    try:
        ggui = OffscreenRenderer(sim, **render)
    except VulkanUnavailable as e:
        if choice == "ggui":
            raise UserError(f'"ggui" needs Vulkan, which is not available here ({e}): expected "auto" or '
                            f'"software"', source=source, key="render.renderer") from None
        print(f"note: GGUI cannot render here ({e}); using the software renderer", file=sys.stderr)
        return SoftwareRenderer(sim, **render)
    if choice == "ggui":
        return ggui
    if remembered is not None:
        return _chosen(ggui, remembered["ms"], "remembered", 0.0)
    started = time.perf_counter()
    software = SoftwareRenderer(sim, **render)
    name, seconds, warm_up = choose(ggui.render, software.render)
    (software if name == "ggui" else ggui).close()
    ms = {k: 1e3 * t for k, t in seconds.items()}
    remember(key, name, ms)
    # The software renderer's first frame (compiling) is no cost of choosing where it is chosen: its
    # first frame in the run would have paid it.
    cost = time.perf_counter() - started - (warm_up if name == "software" else 0.0)
    return _chosen(ggui if name == "ggui" else software, ms, "measured", cost)


def _chosen(renderer, ms: dict, how: str, seconds: float):
    renderer.measured_ms, renderer.choice, renderer.choice_seconds = ms, how, seconds
    return renderer


# --- the remembered choices ------------------------------------------------------------------------
CHOICES = "renderer-choice.json"


def choices_path() -> str:
    """$XDG_CACHE_HOME/taichi-sph/renderer-choice.json (default ~/.cache): a cache, not an output."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "taichi-sph", CHOICES)


def choice_key(sim, render: dict) -> str:
    """The machine (host, CPU, Taichi's backend, the Vulkan driver asked for) and the scene's size
    (dimension, frame size, particles to the nearest power of 2): what decides which is faster."""
    import taichi as ti

    arch = ti.lang.impl.current_cfg().arch.name
    vulkan = os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES") or ""
    size = 2 ** round(math.log2(max(sim.particles.capacity, 1)))
    return (f"{platform.node()} {platform.machine()} {platform.processor()} {arch} vulkan={vulkan} | "
            f"{sim.dim}D {render['width']}x{render['height']} ~{size} particles")


def _read_choices() -> dict:
    try:
        with open(choices_path()) as f:
            data = json.load(f)
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def recall(key: str):
    """The remembered {"renderer", "ms"} for key, or None."""
    entry = _read_choices().get(key)
    if isinstance(entry, dict) and entry.get("renderer") in ("ggui", "software"):
        return {"renderer": entry["renderer"], "ms": entry.get("ms", {})}
    return None


def remember(key: str, name: str, ms: dict):
    """Add a choice to the cache file (written whole and renamed into place; a cache that cannot be
    written is only not remembered)."""
    path = choices_path()
    data = _read_choices()
    data[key] = {"renderer": name, "ms": {k: round(v, 2) for k, v in ms.items()}}
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f"{path}.tmp-{os.getpid()}"
        with open(tmp, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except OSError:
        pass


SECOND_LOOK = 2.0  # GGUI's first frame within this factor of software's: time a second one


def choose(ggui, software):
    """"ggui" or "software", whichever draws a frame faster on the machine at hand, the seconds each
    took, and those of the software renderer's first frame (it compiles its kernels). Timed: the
    software renderer's second frame against GGUI's first (its setup included, so an upper bound),
    and only where that is close, GGUI's second. Choosing then costs one frame of each where GGUI is
    far slower (measured with lavapipe, 30k particles in 3D at 1280×720: GGUI 1.95 s, software 72
    ms), and one more of GGUI where they are close. Which one wins depends on the machine (lavapipe's
    GGUI against Taichi on the CPU, a GPU's), and guessing it from the backend's name was wrong both
    ways."""
    import taichi as ti

    def timed(draw):
        ti.sync()
        t = time.perf_counter()
        draw()
        ti.sync()
        return time.perf_counter() - t

    warm_up = timed(software)
    seconds = {"software": timed(software), "ggui": timed(ggui)}
    if seconds["ggui"] <= SECOND_LOOK * seconds["software"]:
        seconds["ggui"] = timed(ggui)
    return min(seconds, key=seconds.get), seconds, warm_up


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

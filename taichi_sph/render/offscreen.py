"""Frames of a simulation as RGB arrays, from an invisible GGUI window (needs Vulkan)."""
import numpy as np

from .ggui import ParticleView, ensure_runtime_dir


class OffscreenRenderer:
    name = "ggui"

    def __init__(self, sim, width: int, height: int, color_by: str):
        import taichi as ti

        ensure_runtime_dir()
        self.window = ti.ui.Window("taichi-sph", (width, height), show_window=False, vsync=False)
        self.view = ParticleView(sim, width, height, color_by)

    def render(self) -> np.ndarray:
        """The current state as an (height, width, 3) uint8 image, top row first."""
        self.view.draw(self.window)
        rgba = self.window.get_image_buffer_as_numpy()  # (width, height, 4) floats, y up
        rgb = np.clip(rgba[:, :, :3] * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return np.ascontiguousarray(np.flipud(rgb.transpose(1, 0, 2)))

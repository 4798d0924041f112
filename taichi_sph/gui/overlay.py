"""The mouse's ring, drawn over the fluid on the window's canvas."""
import numpy as np
import taichi as ti

SEGMENTS = 72
LINE_WIDTH = 1.5  # pixels
COLORS = {"pull": (0.35, 0.95, 1.0), "push": (1.0, 0.55, 0.2), None: (0.75, 0.78, 0.85)}


class Ring:
    def __init__(self, height: int):
        self.height = height
        self.segments = ti.Vector.field(2, ti.f32, 2 * SEGMENTS)  # canvas.lines takes point pairs
        self.uploaded = None  # the outline in `segments`

    def draw(self, canvas, outline: np.ndarray, mode=None):
        """`outline`: SEGMENTS points around the ring, canvas coordinates in order."""
        # Uploaded only when it moved: from_numpy is a kernel launch, half the ring's 1.4 ms a frame.
        if self.uploaded is None or not np.array_equal(outline, self.uploaded):
            pairs = np.stack([outline, np.roll(outline, -1, axis=0)], axis=1).reshape(-1, 2)
            self.segments.from_numpy(pairs.astype(np.float32))
            self.uploaded = np.array(outline, copy=True)
        canvas.lines(self.segments, width=LINE_WIDTH / self.height, color=COLORS[mode])


def circle(centre, radius: float, axes=None) -> np.ndarray:
    """SEGMENTS points of a circle in the plane spanned by two unit `axes` (default: x and y)."""
    t = np.linspace(0.0, 2.0 * np.pi, SEGMENTS, endpoint=False)
    a, b = axes if axes is not None else (np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    return np.asarray(centre, float) + radius * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)

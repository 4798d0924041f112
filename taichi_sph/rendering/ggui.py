"""Drawing a simulation with GGUI: shared by the offscreen renderer and the live window.

2D: `canvas.circles`, the domain fitted into the frame with its aspect kept. 3D: `scene.particles`
with a camera orbiting the container, a point light, and the container drawn as lines.
Colour: speed, density or pressure through a colour map. The top of its scale follows the data (the
99th percentile of the particles' values, from a histogram on the device, so that a few splashing
particles do not darken the rest; never below a floor set by the scene's own scales), or is fixed
by `render.color_max`. The software renderer (software.py) draws from this same view.
"""
import math
import os
import tempfile

import numpy as np
import taichi as ti

from ..config.keys import COLOR_FIELDS
from ..config.scales import reference_speed
from . import colormap
from .obstacle_mesh import ObstacleView

BACKGROUND = (0.06, 0.07, 0.10)
BOX_COLOR = (0.55, 0.60, 0.70)
# The top of the automatic colour scale is this percentile (in per cent) of the particles' values, so
# that a few splashing or wall-pressed particles do not turn the rest of the fluid one dark colour.
COLOR_PERCENT = 99
HISTOGRAM_BINS = 256
FOV = 40  # 3D: the camera's vertical field of view, degrees


def ensure_runtime_dir():
    """GGUI (through Vulkan/X11 libraries) wants XDG_RUNTIME_DIR to be a writable folder."""
    path = os.environ.get("XDG_RUNTIME_DIR")
    if not path or not os.access(path, os.W_OK):
        path = os.path.join(tempfile.gettempdir(), f"taichi-sph-runtime-{os.getuid()}")
        os.makedirs(path, mode=0o700, exist_ok=True)
        os.environ["XDG_RUNTIME_DIR"] = path


class AutoRange:
    """A colour range that grows at once with the data and shrinks slowly, so frames do not flicker.
    A fixed `hi` (render.color_max > 0) keeps the scale the same in every frame and every run."""

    def __init__(self, decay: float = 0.97, fixed: float = 0.0):
        self.decay = decay
        self.fixed = fixed
        self.hi = fixed

    def update(self, value: float) -> float:
        if self.fixed > 0:
            return self.fixed
        self.hi = max(value, self.decay * self.hi, 1e-12)
        return self.hi


def render_settings(sim, width: int | None = None, height: int | None = None, color_by: str | None = None,
                    **render) -> dict:
    """The one route for render settings: `render.*` keys by their short names, the scene's config
    giving those not passed (None: not passed). Every renderer and view takes them so."""
    settings = dict(sim.config["render"])
    given = {"width": width, "height": height, "color_by": color_by, **render}
    unknown = sorted(set(given) - set(settings))
    if unknown:
        raise TypeError(f"not render keys: {', '.join(unknown)} (render.* takes {', '.join(settings)})")
    settings.update((k, v) for k, v in given.items() if v is not None)
    return settings


@ti.data_oriented
class ParticleView:
    def __init__(self, sim, width: int | None = None, height: int | None = None, color_by: str | None = None,
                 **render):
        """Render settings as render_settings() takes them (the scene's, where not passed)."""
        self.sim = sim
        self.particles = sim.particles
        self.dim = sim.dim
        self.settings = render = render_settings(sim, width, height, color_by, **render)
        self.width, self.height = render["width"], render["height"]
        self.color_by = color_by = render["color_by"]
        self.style = render["style"]  # "particles", or 3D "surface" (software renderer)
        dom = sim.config["domain"]
        self.lower = [float(a) for a in dom["lower"]]
        self.upper = [float(a) for a in dom["upper"]]
        self.rest_density = float(sim.config["fluid"]["rest_density"])
        spacing = float(sim.config["fluid"]["spacing"])
        cap = self.particles.capacity
        self.color = ti.Vector.field(3, ti.f32, cap)
        self.value_max = ti.field(ti.f32, ())
        # A range per field (the window switches between them); render.color_max fixes the scene's own.
        self.ranges = {f: AutoRange(fixed=float(render["color_max"]) if f == color_by else 0.0)
                       for f in COLOR_FIELDS}
        self.range = self.ranges[color_by]
        self.histogram = ti.field(ti.i32, HISTOGRAM_BINS)
        # The smallest automatic scale, from the scene's own scales (v_ref = √(2 g H), config/scales.py):
        # a tank at rest shows its round-off as noise otherwise.
        v_ref = reference_speed(sim.config)
        self.floor = {"speed": 0.1 * v_ref, "density": 1e-3 * self.rest_density,
                      "pressure": 0.05 * 0.5 * self.rest_density * v_ref**2}
        self.radius_m = radius = float(render["particle_size"]) * spacing
        box_lower, box_upper = self.lower, self.upper
        self.area = (0.0, 1.0)  # the columns the scene is framed in, as fractions of the width
        if self.dim == 2:
            self.pos = ti.Vector.field(2, ti.f32, cap)
            self._fit_2d()
            # The walls are drawn one particle radius out, where the discs of the fluid touching them end.
            box_lower = [a - radius for a in self.lower]
            box_upper = [a + radius for a in self.upper]
        else:
            self.radius = radius
            self.camera = ti.ui.Camera()
            self.orbit(render["camera_azimuth"], render["camera_elevation"], render["camera_distance"])
        self.box = ti.Vector.field(self.dim, ti.f32, 24 if self.dim == 3 else 8)
        self.box.from_numpy(_box_edges(box_lower, box_upper, self.dim))
        self.box_px = ti.Vector.field(2, ti.f32, 8)
        if self.dim == 2:
            self._box_to_canvas()
        self.obstacles = ObstacleView(self)

    def fit(self, left: float = 0.0, right: float = 1.0):
        """Frame the scene in the columns from `left` to `right` (fractions of the frame's width; the
        window keeps its panel's strip free): 2D, the box fitted there; 3D, the camera aimed so the
        container's centre is in the middle of the strip, and moved back so that it fits. The particle
        radius is reset to the config's (for that framing)."""
        self.area = (left, right)
        if self.dim == 2:
            self._fit_2d()
            self._box_to_canvas()
            self.obstacles.fit(self)
        else:
            self.radius = self.radius_m
            self.orbit(*self.orbit_angles)

    def _fit_2d(self):
        # Pixels per metre, with a small margin around the box.
        extent = [hi - lo for lo, hi in zip(self.lower, self.upper)]
        left, right = self.area[0] * self.width, self.area[1] * self.width
        self.scale = 0.96 * min((right - left) / extent[0], self.height / extent[1])
        self.offset = [left + 0.5 * (right - left - self.scale * extent[0]),
                       0.5 * (self.height - self.scale * extent[1])]
        self.radius = self.radius_m * self.scale / self.height  # canvas.circles: a fraction of the height

    # --- 3D camera -----------------------------------------------------------------------------
    def orbit(self, azimuth: float, elevation: float, distance_scale: float = 1.0):
        """Point the camera at the container's centre from the given angles (degrees)."""
        self.orbit_angles = (azimuth, elevation, distance_scale)
        centre = [0.5 * (lo + hi) for lo, hi in zip(self.lower, self.upper)]
        diag = math.dist(self.lower, self.upper)
        left, right = self.area
        d = 1.25 * diag * distance_scale / (right - left)  # a narrower strip: further back
        az, el = math.radians(azimuth), math.radians(elevation)
        # Aim beside the centre, along the camera's right, so that the centre lands in the middle of
        # the strip: at normalised x = left + right - 1, i.e. P00 · (−shift) / d.
        p00 = 1.0 / (math.tan(math.radians(FOV / 2)) * self.width / self.height)
        shift = -(left + right - 1.0) * d / p00
        target = [centre[0] + shift * math.cos(az), centre[1], centre[2] - shift * math.sin(az)]
        eye = [target[0] + d * math.cos(el) * math.sin(az), target[1] + d * math.sin(el),
               target[2] + d * math.cos(el) * math.cos(az)]
        self.camera.position(*eye)
        self.camera.lookat(*target)
        self.camera.up(0.0, 1.0, 0.0)
        self.camera.fov(FOV)

    # --- 2D screen mapping (for the window's mouse and overlays) --------------------------------
    def screen_to_world(self, u: float, v: float) -> list[float]:
        """2D: the world point under canvas coordinates (u, v) in [0, 1]², y up."""
        return [(u * self.width - self.offset[0]) / self.scale + self.lower[0],
                (v * self.height - self.offset[1]) / self.scale + self.lower[1]]

    def world_to_screen(self, points):
        """2D: canvas coordinates (y up, [0, 1]²) of world points, an (N, 2) array."""
        import numpy as np

        px = (np.asarray(points, np.float64) - self.lower) * self.scale + self.offset
        return px / [self.width, self.height]

    # --- colours -------------------------------------------------------------------------------
    @ti.func
    def _value(self, i, field: ti.template()):
        v = 0.0
        if ti.static(field == "speed"):
            v = self.particles.v[i].norm()
        elif ti.static(field == "density"):
            v = ti.abs(self.particles.density[i] - self.rest_density)
        elif ti.static(field == "pressure"):
            v = ti.max(self.particles.pressure[i], 0.0)
        return v

    @ti.kernel
    def _percentile(self, field: ti.template()) -> ti.types.vector(2, ti.f32):
        """The field's largest value, and how many of the HISTOGRAM_BINS bins up to it lie below
        the one where COLOR_PERCENT per cent of the particles are reached (np.searchsorted's
        count): one launch and one read back a frame, not four launches and two."""
        self.value_max[None] = 0.0
        for i in range(self.particles.n[None]):
            ti.atomic_max(self.value_max[None], self._value(i, field))
        for b in self.histogram:
            self.histogram[b] = 0
        for i in range(self.particles.n[None]):
            top = self.value_max[None]
            if top > 0:
                b = ti.min(ti.cast(self._value(i, field) / top * HISTOGRAM_BINS, ti.i32), HISTOGRAM_BINS - 1)
                ti.atomic_add(self.histogram[b], 1)
        below = 0
        ti.loop_config(serialize=True)
        for _ in range(1):
            total = 0
            for b in range(HISTOGRAM_BINS):
                total += self.histogram[b]
            # The first bin whose cumulative count reaches COLOR_PERCENT % of the total: in integers,
            # ceil(COLOR_PERCENT total / 100), as NumPy's float comparison finds it.
            reach, cumulative = (COLOR_PERCENT * total + 99) // 100, 0
            for b in range(HISTOGRAM_BINS):
                cumulative += self.histogram[b]
                if cumulative < reach:
                    below = b + 1
        return ti.Vector([self.value_max[None], below])

    def scale_top(self, field: str) -> float:
        """COLOR_PERCENT per cent of the field's values (to a bin of the histogram), at least its floor."""
        top, below = (float(a) for a in self._percentile(field))
        if top > 0:
            top *= (below + 1) / HISTOGRAM_BINS
        return max(top, self.floor[field])

    @ti.kernel
    def _fill(self, field: ti.template(), hi: ti.f32, scale: ti.f32, offset: ti.types.vector(2, ti.f32)):
        # The 2D framing comes in as arguments: a Python number read inside a kernel is compiled in
        # as a constant, and the window reframes (H hides the panel) after the first compile.
        for i in range(self.particles.n[None]):
            c = ti.Vector(colormap.WATER[1])
            if ti.static(field == "density"):
                # Signed: blue under-dense, white compressed.
                rel = (self.particles.density[i] - self.rest_density) / hi
                c = colormap.water(0.5 + 0.5 * rel)
            elif ti.static(field != "none"):
                c = colormap.water(self._value(i, field) / hi)
            self.color[i] = c
            if ti.static(self.dim == 2):
                p = (self.particles.x[i] - ti.Vector(self.lower)) * scale + offset
                self.pos[i] = p / ti.Vector([self.width, self.height])
        if ti.static(self.dim == 2):
            # canvas.circles draws every slot: park the unused ones (emitter reserve) off screen.
            for i in range(self.particles.n[None], self.particles.capacity):
                self.pos[i] = ti.Vector([-10.0, -10.0])

    def update(self, color_by: str | None = None):
        field = color_by or self.color_by
        if field == "density" or self.style == "surface":  # both read the density (flip's is lazy)
            self.sim.observe()
        hi = 1.0
        if field != "none":
            hi = self.ranges[field].update(self.scale_top(field))
        scale, offset = (self.scale, self.offset) if self.dim == 2 else (0.0, (0.0, 0.0))
        self._fill(field, hi, scale, offset)

    # --- drawing -------------------------------------------------------------------------------
    def draw(self, window, color_by: str | None = None):
        """Draw the current state into a GGUI window (offscreen or live)."""
        self.update(color_by)
        canvas = window.get_canvas()
        canvas.set_background_color(BACKGROUND)
        n = self.particles.count
        if self.dim == 2:
            canvas.lines(self.box_px, width=1.5 / self.height, color=BOX_COLOR)
            canvas.circles(self.pos, radius=self.radius, per_vertex_color=self.color)
            self.obstacles.draw(canvas=canvas)
        else:
            scene = window.get_scene()
            scene.set_camera(self.camera)
            scene.ambient_light((0.35, 0.35, 0.4))
            eye = self.camera.curr_position
            scene.point_light(pos=(eye[0], eye[1] + 2.0, eye[2]), color=(0.9, 0.9, 0.9))
            scene.lines(self.box, width=1.5, color=BOX_COLOR)
            # GGUI sizes its particle sprites by the frame's width, not its height (measured: the drawn
            # radius doubles from 400×400 to 800×400 with the same camera): undo that, so the radius is
            # the same in every frame shape, and the same as the software renderer's.
            scene.particles(self.particles.x, radius=self.radius * self.height / self.width,
                            per_vertex_color=self.color, index_count=n)
            self.obstacles.draw(scene=scene)
            canvas.scene(scene)

    def _box_to_canvas(self):
        pts = self.box.to_numpy()
        px = (pts - self.lower) * self.scale + self.offset
        self.box_px.from_numpy((px / [self.width, self.height]).astype("float32"))


def _box_edges(lower, upper, dim):
    """Line segments (pairs of points) along the container's edges."""
    corners = [[upper[a] if m >> a & 1 else lower[a] for a in range(dim)] for m in range(1 << dim)]
    edges = []
    for m in range(1 << dim):
        for a in range(dim):
            if not m >> a & 1:
                edges += [corners[m], corners[m | 1 << a]]
    return np.array(edges, dtype=np.float32)

"""A small software renderer written as Taichi kernels, for machines where GGUI gets no Vulkan.

It draws what GGUI draws, from the same ParticleView (colours, 2D framing, 3D camera), so the two
renderers give the same picture up to shading details:
- 2D: every particle is a disc splatted into the frame (the highest slot wins where discs overlap,
  as in canvas.circles, which draws later vertices on top);
- 3D: every particle is a shaded sphere impostor, depth-tested through an integer depth buffer
  (atomic_min on i32 works on every backend), the nearest one winning each pixel;
- the container edges are drawn as lines, behind the fluid in 2D and depth-tested in 3D;
- `[[obstacle]]` solids are GGUI's triangles (render/obstacles.py) rasterised: on top of the fluid
  in 2D (as canvas.triangles draws them), depth-tested against it and lit from the camera in 3D.
"""
import math

import numpy as np
import taichi as ti

from .ggui import BACKGROUND, BOX_COLOR, ParticleView
from .obstacles import COLOR as SOLID_COLOR

DEPTH_LEVELS = 1 << 30  # the depth buffer's resolution between the camera and the far plane
EMPTY = 0x7FFFFFFF
AMBIENT, DIFFUSE, SPECULAR = 0.45, 0.65, 0.20


def _unit(v):
    n = math.sqrt(sum(a * a for a in v))
    return tuple(a / n for a in v)


# Towards the light, in view space: above and behind the camera, like GGUI's point light.
LIGHT = _unit((0.25, 0.55, 0.80))
HALFWAY = _unit((LIGHT[0], LIGHT[1], LIGHT[2] + 1.0))  # Blinn's half vector, for the highlight


@ti.data_oriented
class SoftwareRenderer:
    name = "software"

    def __init__(self, sim, width: int, height: int, color_by: str):
        self.view = view = ParticleView(sim, width, height, color_by)
        self.particles = view.particles
        self.dim = view.dim
        self.width, self.height = width, height
        self.image = ti.Vector.field(3, ti.f32, (height, width))
        self.depth = ti.field(ti.i32, (height, width))
        self.owner = ti.field(ti.i32, (height, width))
        # Per particle: pixel column, pixel row (down), view depth, radius in pixels.
        self.screen = ti.Vector.field(4, ti.f32, self.particles.capacity)
        self.radius_px = view.radius * height if self.dim == 2 else 0.0
        self.reach = int(math.ceil(self.radius_px)) + 1  # 2D: the half-size of a disc's pixel square
        self.edges = view.box.shape[0] // 2
        self.solids = view.obstacles  # the triangles GGUI draws
        self.triangles = self.solids.count // 3
        if self.triangles:
            self.solid_depth = ti.field(ti.i32, (height, width))
            self.solid_owner = ti.field(ti.i32, (height, width))

    def close(self):
        """Nothing to release (the fields live as long as Taichi does)."""

    def render(self) -> np.ndarray:
        """The current state as an (height, width, 3) uint8 image, top row first."""
        self.view.update()
        self._clear()
        if self.dim == 2:
            self._splat_discs()
            self._compose(0.0)
            self._lines_2d()
            if self.triangles:
                self._solids_2d()
        else:
            mvp, far, focal = self._camera()
            self._project(mvp, focal)
            self._depth_pass(far)
            self._owner_pass(far)
            self._compose(1.0)
            if self.triangles:
                eye = self.view.camera.curr_position.to_numpy().tolist()
                self._solid_depth_pass(mvp, far)
                self._solid_owner_pass(mvp, far)
                self._solid_compose(ti.Vector(eye))
            self._lines_3d(mvp, far)
        return np.clip(self.image.to_numpy() * 255.0 + 0.5, 0, 255).astype(np.uint8)

    def _camera(self):
        """GGUI's own camera matrices (row vectors: clip = [x, 1] V P), as one column-vector matrix."""
        cam = self.view.camera
        view = np.array(cam.get_view_matrix(), dtype=np.float64)
        proj = np.array(cam.get_projection_matrix(self.width / self.height), dtype=np.float64)
        mvp = (view @ proj).T
        eye = np.array(cam.curr_position.to_numpy(), dtype=np.float64)
        corners = _box_corners(self.view.lower, self.view.upper)
        far = 1.01 * float(np.max(np.linalg.norm(corners - eye, axis=1))) + self.view.radius
        focal = 0.5 * self.height * proj[1, 1]  # pixels per unit of x/depth
        return ti.Matrix(mvp.astype(np.float32).tolist()), far, focal

    @ti.kernel
    def _clear(self):
        for r, c in self.image:
            self.image[r, c] = ti.Vector(BACKGROUND)
            self.depth[r, c] = EMPTY
            self.owner[r, c] = -1

    # --- 2D ------------------------------------------------------------------------------------
    @ti.kernel
    def _splat_discs(self):
        r2 = self.radius_px * self.radius_px
        for i in range(self.particles.n[None]):
            centre = self.view.pos[i] * ti.Vector([self.width, self.height])
            cx, cy = centre[0], self.height - centre[1]  # rows count down from the top
            for dx, dy in ti.ndrange((-self.reach, self.reach + 1), (-self.reach, self.reach + 1)):
                col, row = ti.cast(ti.floor(cx), ti.i32) + dx, ti.cast(ti.floor(cy), ti.i32) + dy
                if 0 <= col < self.width and 0 <= row < self.height:
                    ox, oy = col + 0.5 - cx, row + 0.5 - cy
                    if ox * ox + oy * oy <= r2:
                        self.depth[row, col] = 0
                        ti.atomic_max(self.owner[row, col], i)

    @ti.kernel
    def _lines_2d(self):
        for e in range(4):
            a = self.view.box_px[2 * e] * ti.Vector([self.width, self.height])
            b = self.view.box_px[2 * e + 1] * ti.Vector([self.width, self.height])
            steps = ti.cast(ti.ceil((b - a).norm()), ti.i32) + 1
            for s in range(steps + 1):
                p = a + (b - a) * (s / steps)
                col, row = ti.cast(ti.floor(p[0]), ti.i32), ti.cast(ti.floor(self.height - p[1]), ti.i32)
                col, row = ti.min(ti.max(col, 0), self.width - 1), ti.min(ti.max(row, 0), self.height - 1)
                if self.depth[row, col] == EMPTY:
                    self.image[row, col] = ti.Vector(BOX_COLOR)

    # --- 3D ------------------------------------------------------------------------------------
    @ti.func
    def _to_screen(self, mvp, x):
        clip = mvp @ ti.Vector([x[0], x[1], x[2], 1.0])
        w = clip[3]
        col = (0.5 + 0.5 * clip[0] / w) * self.width
        row = (0.5 - 0.5 * clip[1] / w) * self.height
        return ti.Vector([col, row, w])

    @ti.func
    def _quantize(self, depth, far):
        return ti.cast(ti.min(ti.max(depth / far, 0.0), 1.0) * (DEPTH_LEVELS - 1), ti.i32)

    @ti.kernel
    def _project(self, mvp: ti.types.matrix(4, 4, ti.f32), focal: ti.f32):
        for i in range(self.particles.n[None]):
            s = self._to_screen(mvp, self.particles.x[i])
            self.screen[i] = ti.Vector([s[0], s[1], s[2], self.view.radius * focal / ti.max(s[2], 1e-6)])

    @ti.func
    def _sphere_depth(self, i, col, row):
        """The depth of particle i's sphere at pixel (col, row), or -1 where it does not cover it."""
        s = self.screen[i]
        u, v = (col + 0.5 - s[0]) / s[3], (row + 0.5 - s[1]) / s[3]
        q = u * u + v * v
        d = -1.0
        if q <= 1.0 and s[2] > 0:
            d = s[2] - self.view.radius * ti.sqrt(1.0 - q)
        return d

    @ti.func
    def _footprint(self, i):
        s = self.screen[i]
        reach = ti.cast(ti.ceil(s[3]), ti.i32) + 1
        c0, r0 = ti.cast(ti.floor(s[0]), ti.i32), ti.cast(ti.floor(s[1]), ti.i32)
        return ti.max(c0 - reach, 0), ti.min(c0 + reach, self.width - 1), \
            ti.max(r0 - reach, 0), ti.min(r0 + reach, self.height - 1)

    @ti.kernel
    def _depth_pass(self, far: ti.f32):
        for i in range(self.particles.n[None]):
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                d = self._sphere_depth(i, col, row)
                if d > 0:
                    ti.atomic_min(self.depth[row, col], self._quantize(d, far))

    @ti.kernel
    def _owner_pass(self, far: ti.f32):
        for i in range(self.particles.n[None]):
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                d = self._sphere_depth(i, col, row)
                if d > 0 and self._quantize(d, far) == self.depth[row, col]:
                    ti.atomic_max(self.owner[row, col], i)

    @ti.kernel
    def _lines_3d(self, mvp: ti.types.matrix(4, 4, ti.f32), far: ti.f32):
        for e in range(self.edges):
            a = self._to_screen(mvp, self.view.box[2 * e])
            b = self._to_screen(mvp, self.view.box[2 * e + 1])
            if a[2] > 0 and b[2] > 0:
                steps = ti.cast(ti.ceil((ti.Vector([b[0], b[1]]) - ti.Vector([a[0], a[1]])).norm()), ti.i32) + 1
                for s in range(steps + 1):
                    p = a + (b - a) * (s / steps)
                    col, row = ti.cast(ti.floor(p[0]), ti.i32), ti.cast(ti.floor(p[1]), ti.i32)
                    if 0 <= col < self.width and 0 <= row < self.height:
                        if self._quantize(p[2], far) < self.depth[row, col]:
                            self.image[row, col] = ti.Vector(BOX_COLOR)

    # --- obstacles -----------------------------------------------------------------------------
    @ti.func
    def _covers(self, a, b, c, col, row):
        """Barycentric weights of pixel (col, row)'s centre in the screen triangle a b c (all ≥ 0: inside)."""
        p = ti.Vector([col + 0.5, row + 0.5])
        area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        w = ti.Vector([-1.0, -1.0, -1.0])
        if ti.abs(area) > 1e-12:
            wb = ((p[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (p[1] - a[1])) / area
            wc = ((b[0] - a[0]) * (p[1] - a[1]) - (p[0] - a[0]) * (b[1] - a[1])) / area
            w = ti.Vector([1.0 - wb - wc, wb, wc])
        return w

    @ti.func
    def _bounds(self, a, b, c):
        lo = ti.min(ti.min(a, b), c)
        hi = ti.max(ti.max(a, b), c)
        return ti.max(ti.cast(ti.floor(lo[0]), ti.i32), 0), ti.min(ti.cast(ti.ceil(hi[0]), ti.i32), self.width - 1), \
            ti.max(ti.cast(ti.floor(lo[1]), ti.i32), 0), ti.min(ti.cast(ti.ceil(hi[1]), ti.i32), self.height - 1)

    @ti.kernel
    def _solids_2d(self):
        size = ti.Vector([self.width, self.height])
        for t in range(self.triangles):
            q = [self.solids.vertices[3 * t + k] * size for k in ti.static(range(3))]
            a, b, c = [ti.Vector([p[0], self.height - p[1]]) for p in q]  # rows count down
            c_lo, c_hi, r_lo, r_hi = self._bounds(a, b, c)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                if self._covers(a, b, c, col, row).min() >= 0.0:
                    self.image[row, col] = ti.Vector(SOLID_COLOR)

    @ti.func
    def _screen_triangle(self, mvp, t):
        """Triangle t projected once: a row per corner of (column, row, view depth)."""
        s = [self._to_screen(mvp, self.solids.vertices[3 * t + k]) for k in ti.static(range(3))]
        return ti.Matrix.rows(s)

    @ti.func
    def _corner(self, s, k: ti.template()):
        return ti.Vector([s[k, 0], s[k, 1]])

    @ti.func
    def _solid_footprint(self, s):
        return self._bounds(self._corner(s, 0), self._corner(s, 1), self._corner(s, 2))

    @ti.func
    def _solid_fragment(self, s, col, row):
        """The view depth of screen triangle s at pixel (col, row), or -1 where it does not cover it."""
        w = self._covers(self._corner(s, 0), self._corner(s, 1), self._corner(s, 2), col, row)
        d = -1.0
        if w.min() >= 0.0 and s[0, 2] > 0 and s[1, 2] > 0 and s[2, 2] > 0:
            d = w[0] * s[0, 2] + w[1] * s[1, 2] + w[2] * s[2, 2]
        return d

    @ti.kernel
    def _solid_depth_pass(self, mvp: ti.types.matrix(4, 4, ti.f32), far: ti.f32):
        for r, c in self.solid_depth:
            self.solid_depth[r, c] = EMPTY
            self.solid_owner[r, c] = -1
        for t in range(self.triangles):
            s = self._screen_triangle(mvp, t)
            c_lo, c_hi, r_lo, r_hi = self._solid_footprint(s)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                d = self._solid_fragment(s, col, row)
                if d > 0:
                    ti.atomic_min(self.solid_depth[row, col], self._quantize(d, far))

    @ti.kernel
    def _solid_owner_pass(self, mvp: ti.types.matrix(4, 4, ti.f32), far: ti.f32):
        for t in range(self.triangles):
            s = self._screen_triangle(mvp, t)
            c_lo, c_hi, r_lo, r_hi = self._solid_footprint(s)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                d = self._solid_fragment(s, col, row)
                if d > 0 and self._quantize(d, far) == self.solid_depth[row, col]:
                    ti.atomic_max(self.solid_owner[row, col], t)

    @ti.kernel
    def _solid_compose(self, eye: ti.types.vector(3, ti.f32)):
        for row, col in self.image:
            t = self.solid_owner[row, col]
            if t >= 0 and self.solid_depth[row, col] < self.depth[row, col]:
                v = [self.solids.vertices[3 * t + k] for k in ti.static(range(3))]
                n = (self.solids.normals[3 * t] + self.solids.normals[3 * t + 1]
                     + self.solids.normals[3 * t + 2]).normalized()
                towards_eye = (eye - (v[0] + v[1] + v[2]) / 3.0).normalized()
                light = AMBIENT + DIFFUSE * ti.abs(n.dot(towards_eye))  # two-sided, as GGUI's mesh
                self.image[row, col] = ti.min(ti.Vector(SOLID_COLOR) * light, 1.0)

    # --- both ----------------------------------------------------------------------------------
    @ti.kernel
    def _compose(self, shaded: ti.f32):
        light, half = ti.Vector(LIGHT), ti.Vector(HALFWAY)
        for row, col in self.image:
            i = self.owner[row, col]
            if i >= 0:
                c = self.view.color[i]
                if shaded > 0:
                    s = self.screen[i]
                    u, v = (col + 0.5 - s[0]) / s[3], (row + 0.5 - s[1]) / s[3]
                    n = ti.Vector([u, -v, ti.sqrt(ti.max(1.0 - u * u - v * v, 0.0))])
                    diffuse = ti.max(n.dot(light), 0.0)
                    spec = ti.max(n.dot(half), 0.0) ** 32
                    c = c * (AMBIENT + DIFFUSE * diffuse) + SPECULAR * spec
                self.image[row, col] = ti.min(c, 1.0)


def _box_corners(lower, upper) -> np.ndarray:
    dim = len(lower)
    return np.array([[upper[a] if m >> a & 1 else lower[a] for a in range(dim)] for m in range(1 << dim)])

"""2D water with a surface (`render.style = "surface"` in 2D), drawn by the software renderer.

The particles are splatted (quadratic B-spline weights, as a FLIP grid transfers mass) onto a coarse
grid in world space, one cell per particle spacing, together with their colour (render.color_by) and
a foam weight; the grid is smoothed by a binomial filter. Per pixel, the coverage (1 in the bulk, 0
in air) is interpolated and thresholded with a smooth edge, which is the free surface; its gradient,
taken as a height field's, is the normal that lights the surface (a diffuse term and a highlight from
the upper left, and a bright rim where the water meets the air). Particles the body does not cover
(spray) are drawn as small droplets; foam is white mixed into the water where the particles are fast
(the flow breaking), never where it is slow, so a resting tank shows none.

Every pass is a loop over the particles, the grid's nodes or the frame's pixels, the same on a CPU
and a GPU (the splat serial on a CPU, atomic adds into the grid on a GPU), all in one kernel over the
renderer's background. A frame of the demo's 10k particles at 1280×720, one CPU thread, drawn into
the frame the window shows, beside b84ddfc's in one process (benchmarks/frames.py): 4.5-4.7 ms
against 4.9-5.3 (composed cell by cell, the filter's inner nodes without bounds tests, the
background NumPy's fill).
"""
import math

import taichi as ti

from ..config.scales import reference_speed
from .ggui import BACKGROUND
from .software import FOAM, FOAM_SPEED, OPAQUE  # foam: the 3D surface's thresholds and colour

CELL = 1.0  # the grid's cell, in particle spacings: at rest each node then holds about one particle
MARGIN = 4  # nodes beyond the container on each side (the splat's and the filter's reach)
EDGE = (0.30, 0.50)  # coverage where the water's edge begins, and where it is opaque
SPRAY = 0.40  # a particle where the body's coverage is below this is drawn as a droplet
DROPLET = 0.8  # a droplet's radius, in drawn particle radii
RELIEF = 2.5  # how steeply the coverage's gradient tilts the normal (a height field's slope)
FOAM_MAX = 0.75  # the most of the water's colour foam replaces
RIM = 0.22  # the brightening of the surface line where the water meets the air
RIM_DEPTH = 0.35  # the rim's band: coverage from EDGE[1] to EDGE[1] + RIM_DEPTH
INSIDE = EDGE[1] + RIM_DEPTH + 1e-4  # coverage past the edge and the rim (a margin for rounding)


def _unit(v):
    n = math.sqrt(sum(a * a for a in v))
    return tuple(a / n for a in v)


LIGHT = _unit((-0.45, 0.65, 0.62))  # towards the light: from the upper left, in front
HALFWAY = _unit((LIGHT[0], LIGHT[1], LIGHT[2] + 1.0))  # Blinn's half vector, the viewer along +z


@ti.data_oriented
class Water2D:
    """The surface style of a 2D SoftwareRenderer: `draw()` writes its frame into the renderer's `frame`
    (box lines included; obstacles are drawn on top by the renderer)."""

    def __init__(self, renderer):
        self.renderer = renderer
        view = self.view = renderer.view
        self.particles = view.particles
        cfg = view.sim.config
        spacing = float(cfg["fluid"]["spacing"])
        self.cell = CELL * spacing
        self.norm = (spacing / self.cell) ** 2  # coverage per unit of splatted weight
        self.origin = [lo - MARGIN * self.cell for lo in view.lower]
        self.nodes = tuple(int(math.ceil((hi - lo) / self.cell)) + 2 * MARGIN + 1
                           for lo, hi in zip(view.lower, view.upper))
        self.v_ref = reference_speed(cfg)
        self.foam = FOAM_MAX  # the most of the water's colour foam replaces (0: no foam drawn)
        # Splatted: weight (B-spline), colour (3), foam, count (nearest node); smoothed via `smooth`.
        self.acc = ti.Vector.field(6, ti.f32, self.nodes)
        self.smooth = ti.Vector.field(6, ti.f32, self.nodes)
        self.coverage = ti.field(ti.f32, self.nodes)
        # Per node: the coverage, and the lit water's colour there (times the coverage).
        self.attr = ti.Vector.field(4, ti.f32, self.nodes)
        # Per column of nodes: the lowest and highest node whose coverage may draw water (> EDGE[0]).
        self.wet_lo = ti.field(ti.i32, self.nodes[0])
        self.wet_hi = ti.field(ti.i32, self.nodes[0])
        self.row_cell = ti.field(ti.i32, renderer.height)  # per pixel row (y up): its cell's j
        self.row_frac = ti.field(ti.f32, renderer.height)  # and its place in it
        self.cell_y = ti.field(ti.i32, self.nodes[1])  # per row of cells: its lowest pixel row (y up)
        self.col_cell = ti.field(ti.i32, renderer.width)  # likewise per pixel column: its cell's i
        self.col_frac = ti.field(ti.f32, renderer.width)
        self.cell_x = ti.field(ti.i32, self.nodes[0])  # per column of cells: its first pixel column

    def draw(self):
        r, view = self.renderer, self.view
        # Pixel (col, row) → grid coordinates, an affine map (rows count down, y up).
        a_x = 1.0 / (view.scale * self.cell)
        b_x = ((0.5 - view.offset[0]) / view.scale + view.lower[0] - self.origin[0]) / self.cell
        a_y = -1.0 / (view.scale * self.cell)
        b_y = ((r.height - 0.5 - view.offset[1]) / view.scale + view.lower[1] - self.origin[1]) / self.cell
        r.clear()  # the background: _compose writes the water alone
        self._draw(self.v_ref, self.foam, ti.Vector([a_x, b_x, a_y, b_y]), view.scale, view.offset[0],
                   view.offset[1], view.radius * r.height, r.frame)

    # One kernel a frame, each pass a loop of its own in it: six launches were 0.8 ms of Python a frame
    # (7.9 ms, then 7.1 on one thread), two 0.1 ms more than one.
    @ti.kernel
    def _draw(self, v_ref: ti.f32, foam_max: ti.f32, to_grid: ti.types.vector(4, ti.f32), scale: ti.f32,
              off_x: ti.f32, off_y: ti.f32, radius_px: ti.f32, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        self._splat(v_ref)
        self._filter(self.acc, self.smooth, 0)
        self._filter(self.smooth, self.acc, 1)
        self._nodes(foam_max)
        self._compose(out, to_grid)
        self.renderer.box_lines_2d(out, self._dry, to_grid)  # the container's edges, behind the water
        self._droplets(out, scale, off_x, off_y, radius_px)

    # --- the grid ------------------------------------------------------------------------------
    @ti.func
    def _foam(self, i, v_ref):
        """Fast water, where the flow breaks: 0 below FOAM_SPEED[0] × v_ref (a resting tank, a
        settling one), rising smoothly to 1 at FOAM_SPEED[1] × v_ref."""
        s = (self.particles.v[i].norm() / v_ref - FOAM_SPEED[0]) / (FOAM_SPEED[1] - FOAM_SPEED[0])
        s = ti.min(ti.max(s, 0.0), 1.0)
        return s * s * (3.0 - 2.0 * s)

    @ti.func
    def _splat(self, v_ref):
        for I in ti.grouped(self.acc):
            self.acc[I] = ti.Vector.zero(ti.f32, 6)
        origin, lim = ti.Vector(self.origin), ti.Vector(self.nodes) - 3
        # Serial on a CPU, where the adds then need no atomics: 5x faster on one thread, and faster
        # than two threads' atomics (flip's scatter to its grid does the same).
        ti.loop_config(serialize=self.renderer.tiled)
        for i in range(self.particles.n[None]):
            g = (self.particles.x[i] - origin) / self.cell
            base = ti.cast(ti.floor(g - 0.5), ti.i32)
            if base[0] >= 0 and base[1] >= 0 and base[0] <= lim[0] and base[1] <= lim[1]:  # NaN: not
                f = g - base
                w = [0.5 * (1.5 - f) ** 2, 0.75 - (f - 1.0) ** 2, 0.5 * (f - 0.5) ** 2]
                for a, b in ti.static(ti.ndrange(3, 3)):
                    ti.atomic_add(self.acc[base + ti.Vector([a, b])][0], w[a][0] * w[b][1])
                # Colour and foam go to the nearest node only (the filter spreads them): the splat's
                # atomic adds, 45 a particle for all five on 3 × 3 nodes, are its cost on a CPU.
                c, near = self.view.color[i], base + 1
                ti.atomic_add(self.acc[near][1], c[0])
                ti.atomic_add(self.acc[near][2], c[1])
                ti.atomic_add(self.acc[near][3], c[2])
                ti.atomic_add(self.acc[near][4], self._foam(i, v_ref))
                ti.atomic_add(self.acc[near][5], 1.0)  # what the colour and foam are averages over

    @ti.func
    def _filter(self, src: ti.template(), dst: ti.template(), axis: ti.template()):
        """The binomial filter (1 4 6 4 1)/16 along one axis."""
        for i, j in src:
            total = ti.Vector.zero(ti.f32, 6)
            m = i if ti.static(axis == 0) else j
            if 2 <= m < src.shape[axis] - 2:  # all five taps on the grid: no tests (1.5x faster)
                for k, w in ti.static(zip(range(-2, 3), (1.0, 4.0, 6.0, 4.0, 1.0))):
                    total += w / 16.0 * src[i + (k if axis == 0 else 0), j + (k if axis == 1 else 0)]
            else:
                for k, w in ti.static(zip(range(-2, 3), (1.0, 4.0, 6.0, 4.0, 1.0))):
                    a, b = i + (k if axis == 0 else 0), j + (k if axis == 1 else 0)
                    if 0 <= a < src.shape[0] and 0 <= b < src.shape[1]:
                        total += w / 16.0 * src[a, b]
            dst[i, j] = total

    @ti.func
    def _nodes(self, foam_max):
        """Each node's coverage, and the colour of the water there, lit: the lighting is computed on
        the grid and interpolated over each cell's pixels (a cell is a few pixels across), which
        costs a few times less than lighting every pixel."""
        for i, j in self.acc:
            self.coverage[i, j] = self.acc[i, j][0] * self.norm
        light, half = ti.Vector(LIGHT), ti.Vector(HALFWAY)
        for i, j in self.acc:
            s = self.acc[i, j]
            cov = self.coverage[i, j]
            if cov < 0.05 * EDGE[0]:  # air: no pixel near it is drawn as water
                self.attr[i, j] = ti.Vector([cov, 0.0, 0.0, 0.0])
                continue
            i0, i1 = ti.max(i - 1, 0), ti.min(i + 1, self.nodes[0] - 1)
            j0, j1 = ti.max(j - 1, 0), ti.min(j + 1, self.nodes[1] - 1)
            gx = (self.coverage[i1, j] - self.coverage[i0, j]) / (i1 - i0)
            gy = (self.coverage[i, j1] - self.coverage[i, j0]) / (j1 - j0)
            inv = 1.0 / ti.max(s[5], 1e-6)
            tint = ti.Vector([s[1], s[2], s[3]]) * inv
            # The coverage as a height field: its gradient tilts the normal. Less so inside the body,
            # where it only shows the particles' uneven packing.
            relief = RELIEF * ti.min(ti.max((1.05 - cov) / 0.45, 0.2), 1.0)
            n = ti.Vector([-relief * gx, -relief * gy, 1.0]).normalized()
            diffuse = n.dot(light)
            h2 = ti.max(n.dot(half), 0.0) ** 2
            h8 = (h2 * h2) ** 2
            highlight = h8 * h8 * h8  # ^24, multiplied out
            water = tint * (0.55 + 0.45 * diffuse) + 0.55 * highlight
            # Foam on fast water where it is thin or near its surface, breaking up: not in the body's
            # middle, however fast.
            thin = ti.min(ti.max((1.1 - cov) / 0.5, 0.0), 1.0)
            foam = foam_max * s[4] * inv * thin
            water = water * (1.0 - foam) + ti.Vector(FOAM) * (foam * (0.8 + 0.2 * diffuse))
            # Premultiplied by the coverage: a pixel near the edge takes the colour of the water, not a
            # blend with the air's.
            self.attr[i, j] = ti.Vector([cov, water[0] * cov, water[1] * cov, water[2] * cov])
        for i in range(self.nodes[0]):
            lo, hi = self.nodes[1], -1
            for j in range(self.nodes[1]):
                if self.coverage[i, j] > EDGE[0]:
                    lo, hi = ti.min(lo, j), j
            self.wet_lo[i], self.wet_hi[i] = lo, hi

    @ti.func
    def _coverage_at(self, gx, gy):
        """The coverage at grid coordinates (gx, gy), bilinear; 0 off the grid."""
        c = 0.0
        i, j = ti.cast(ti.floor(gx), ti.i32), ti.cast(ti.floor(gy), ti.i32)
        if 0 <= i < self.nodes[0] - 1 and 0 <= j < self.nodes[1] - 1:
            fx, fy = gx - i, gy - j
            c = (self.coverage[i, j] * (1 - fx) + self.coverage[i + 1, j] * fx) * (1 - fy) + \
                (self.coverage[i, j + 1] * (1 - fx) + self.coverage[i + 1, j + 1] * fx) * fy
        return c

    # --- the frame -----------------------------------------------------------------------------
    @ti.func
    def _first_at_least(self, table: ti.template(), n, value):
        """The first index k < n with table[k] >= value (n if none), table rising."""
        lo, hi = 0, n
        while lo < hi:
            mid = (lo + hi) // 2
            if table[mid] < value:
                lo = mid + 1
            else:
                hi = mid
        return lo

    @ti.func
    def _compose(self, out: ti.template(), to_grid):
        """The water over the background (the frame's fill), every pixel that may hold it once,
        interpolated from the four corners of its grid cell. The pixels are visited cell by cell, the
        corners read and the cell classified once for its few pixel columns, each pixel column
        contiguous in memory; only the cells that may hold water are visited (`_wet_cells`)."""
        r = self.renderer
        for y in range(r.height):  # the rows' cells and fractions, the same in every column
            gy = (r.height - 1 - y) * to_grid[2] + to_grid[3]
            self.row_cell[y] = ti.cast(ti.floor(gy), ti.i32)
            self.row_frac[y] = gy - self.row_cell[y]
        for col in range(r.width):  # and the columns'
            gx = col * to_grid[0] + to_grid[1]
            self.col_cell[col] = ti.cast(ti.floor(gx), ti.i32)
            self.col_frac[col] = gx - self.col_cell[col]
        # Cell j's rows: cell_y[j] <= y < cell_y[j + 1]; cell column i's: cell_x[i] <= col < cell_x[i + 1].
        for j in range(self.nodes[1]):
            self.cell_y[j] = self._first_at_least(self.row_cell, r.height, j)
        for i in range(self.nodes[0]):
            self.cell_x[i] = self._first_at_least(self.col_cell, r.width, i)
        if ti.static(r.tiled):  # a CPU: a column of cells at a time, its wet cells only
            for i in range(self.nodes[0] - 1):
                j_lo, j_hi = self._wet_cells(i)
                for j in range(j_lo, j_hi + 1):
                    self._cell(out, i, j)
        else:  # a GPU: a thread per cell (a few hundred columns would leave it idle)
            for i, j in ti.ndrange(self.nodes[0] - 1, self.nodes[1] - 1):
                j_lo, j_hi = self._wet_cells(i)
                if j_lo <= j <= j_hi:
                    self._cell(out, i, j)

    @ti.func
    def _wet_cells(self, i):
        """The cells of column i that may hold water: between the lowest and highest node of its two
        node columns whose coverage can draw it (from `_nodes`), and one more below."""
        j_lo = ti.max(ti.min(self.wet_lo[i], self.wet_lo[i + 1]) - 1, 0)
        j_hi = ti.min(ti.max(self.wet_hi[i], self.wet_hi[i + 1]), self.nodes[1] - 2)
        return j_lo, j_hi

    @ti.func
    def _cell(self, out: ti.template(), i, j):
        """Cell (i, j)'s pixels, the water interpolated from its four corners: inside the body at all
        four, where the edge's alpha and the rim's band are exactly 1 and 0 (the same pixels as the
        general case, a third fewer operations), or with the water's edge and its rim over the
        background; nothing where no corner's coverage can draw water."""
        a00, a10 = self.attr[i, j], self.attr[i + 1, j]
        a01, a11 = self.attr[i, j + 1], self.attr[i + 1, j + 1]
        lowest = ti.min(ti.min(a00[0], a10[0]), ti.min(a01[0], a11[0]))
        if lowest > INSIDE:
            self._cell_pixels(out, i, j, a00, a10, a01, a11, True)
        elif ti.max(ti.max(a00[0], a10[0]), ti.max(a01[0], a11[0])) > EDGE[0]:
            self._cell_pixels(out, i, j, a00, a10, a01, a11, False)

    @ti.func
    def _cell_pixels(self, out: ti.template(), i, j, a00, a10, a01, a11, inside: ti.template()):
        """The pixels of cell (i, j) (columns cell_x[i] .. cell_x[i + 1] − 1, rows cell_y[j] ..
        cell_y[j + 1] − 1, y up), `inside` the body or at its edge."""
        r = self.renderer
        y0, y1 = self.cell_y[j], self.cell_y[j + 1]
        for col in range(self.cell_x[i], self.cell_x[i + 1]):
            fx = self.col_frac[col]
            bottom, top = a00 * (1 - fx) + a10 * fx, a01 * (1 - fx) + a11 * fx
            for y in range(y0, y1):
                fy = self.row_frac[y]
                a = bottom * (1 - fy) + top * fy
                water = ti.Vector([a[1], a[2], a[3]]) / a[0]
                if ti.static(inside):
                    r._store(out, r.height - 1 - y, col, r._pack(ti.min(water, 1.0)))
                else:
                    t = ti.min(ti.max((a[0] - EDGE[0]) / (EDGE[1] - EDGE[0]), 0.0), 1.0)
                    alpha = t * t * (3.0 - 2.0 * t)
                    if alpha > 0:
                        # The surface line: a thin bright band just inside the edge.
                        band = ti.min(ti.max((a[0] - EDGE[1]) / RIM_DEPTH, 0.0), 1.0)
                        water += RIM * alpha * (1.0 - band)
                        r._store(out, r.height - 1 - y, col,
                                 r._pack(ti.min(ti.Vector(BACKGROUND) * (1.0 - alpha) + water * alpha, 1.0)))

    @ti.func
    def _dry(self, out: ti.template(), row, col, to_grid):
        """Less than half the pixel covered by the water's edge."""
        return self._coverage_at(col * to_grid[0] + to_grid[1], row * to_grid[2] + to_grid[3]) < \
            0.5 * (EDGE[0] + EDGE[1])

    @ti.func
    def _droplets(self, out: ti.template(), scale, off_x, off_y, radius_px):
        """Spray: each particle outside the body's surface as a small disc, lighter than the water.
        Overlapping droplets keep the largest packed colour (atomic_max), whatever the order."""
        r = self.renderer
        origin, lower = ti.Vector(self.origin), ti.Vector(self.view.lower)
        rad = ti.max(DROPLET * radius_px, 0.75)
        for i in range(self.particles.n[None]):
            x = self.particles.x[i]
            g = (x - origin) / self.cell
            if self._coverage_at(g[0], g[1]) < SPRAY:
                p = (x - lower) * scale
                cx, cy = p[0] + off_x, r.height - (p[1] + off_y)
                c = self.view.color[i] * 0.6 + ti.Vector(FOAM) * 0.4
                b = ti.cast(ti.min(ti.max(c, 0.0) * 255.0 + 0.5, 255.0), ti.u32)
                packed = b[0] | (b[1] << 8) | (b[2] << 16) | ti.u32(OPAQUE)
                reach = ti.cast(ti.ceil(rad), ti.i32)
                c0, r0 = ti.cast(ti.floor(cx), ti.i32), ti.cast(ti.floor(cy), ti.i32)
                for dr, dc in ti.ndrange((-reach, reach + 1), (-reach, reach + 1)):
                    row, col = r0 + dr, c0 + dc
                    ox, oy = col + 0.5 - cx, row + 0.5 - cy
                    if 0 <= row < r.height and 0 <= col < r.width and ox * ox + oy * oy <= rad * rad:
                        ti.atomic_max(out[col, r.height - 1 - row], packed)  # the frame's layout: _store

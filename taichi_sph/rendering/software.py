"""A small software renderer written as Taichi kernels, for machines where GGUI gets no Vulkan.

It draws what GGUI draws, from the same ParticleView (colours, 2D framing, 3D camera), so the two
renderers give the same picture up to shading details:
- 2D: every particle is a disc splatted into the frame (the highest slot wins where discs overlap,
  as in canvas.circles, which draws later vertices on top);
- 3D: every particle is a shaded sphere impostor, depth-tested through an integer depth buffer, the
  nearest one winning each pixel (the highest slot among equally near ones);
- the container edges are drawn as lines, behind the fluid in 2D and depth-tested in 3D;
- `[[obstacle]]` solids are GGUI's triangles (render/obstacle_mesh.py) rasterised: on top of the fluid
  in 2D (as canvas.triangles draws them), depth-tested against it and lit from the camera in 3D.

On a CPU the particles are binned to tiles of TILE×TILE pixels first (a count, a prefix sum and a
scatter, with atomics per tile, not per pixel), then each tile is drawn by one thread, which owns its
pixels: the depth test needs no atomics, and in 3D the tile's particles are taken nearest first, so
hidden ones are turned away cheaply (2D needs no order: the highest slot wins each pixel by its test,
and a disc's pixels are kept to its chords). A tile with no particles, now or when last drawn, is
left as it was, and not copied to the window again, while the view is the same: on the dam breaks
three quarters of the frame. Splatting every particle straight into the frame with per-pixel atomics
cost 2-3 times as much on a CPU; on a GPU that splatting is what is done (see _tiles). Both give the
same picture: the nearest wins each pixel, then the highest slot, in whatever order they come.
"""
import math

import numpy as np
import taichi as ti

from ..config.scales import reference_speed
from ..runtime import on_cpu
from ..scan import PrefixSum
from .ggui import BACKGROUND, BOX_COLOR, ParticleView
from .obstacle_mesh import COLOR as SOLID_COLOR

OPAQUE = 0xFF000000  # the alpha byte of every pixel of the frame
DEPTH_LEVELS = 1 << 30  # the depth buffer's resolution between the camera and the far plane
EMPTY = 0x7FFFFFFF
CHORD_SLACK = 0.01  # pixels: a disc's chord is widened by this before each pixel is tested
TILE = 16  # pixels per side of a tile: a typical sphere (5-10 px across) falls into 1-4 of them
CULL_EVERY = 32  # 3D: a tile's farthest depths are refreshed after this many of its particles (see row_far)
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

    def __init__(self, sim, width: int | None = None, height: int | None = None, color_by: str | None = None,
                 view: ParticleView | None = None, **render):
        """`view`: draw from this one (the window's, which it reframes and recolours), else a new one
        with these render settings (ggui.render_settings: the scene's, where not passed)."""
        self.view = view = view or ParticleView(sim, width, height, color_by, **render)
        self.particles = view.particles
        self.dim = view.dim
        self.width, self.height = width, height = view.width, view.height
        # The frame, a pixel per u32 (r | g << 8 | b << 16 | opaque alpha << 24), laid out as GGUI's
        # canvas takes it: (width, height), y up. On a CPU it is the host array the window shows, which
        # the kernels (it is an argument of each) draw into in place: a field copied into such an
        # array after every frame cost 1.0 ms of the 2D demo's 6.9. On a GPU, a Taichi ndarray.
        # Drawn through _put / _store, which take (row down, column) like the buffers below.
        self.tiled = on_cpu()  # see _tiles
        self.frame = np.zeros((width, height), np.uint32) if self.tiled else ti.ndarray(ti.u32, (width, height))
        self.depth = ti.field(ti.i32, (height, width))
        self.owner = ti.field(ti.i32, (height, width))
        # Per particle: pixel column, pixel row (down), view depth (3D; 2D: 1), radius in pixels.
        self.screen = ti.Vector.field(4, ti.f32, self.particles.capacity)
        # 3D: the spheres' radius in metres, set every frame. A field, not view.radius read in the
        # kernels: a Python number there is compiled in once, and the window's size slider changes it.
        self.sphere_radius = ti.field(ti.f32, ())
        self.packed = ti.field(ti.u32, self.particles.capacity)  # 2D: each disc's colour as _put stores it
        self.tiles_x, self.tiles_y = -(-width // TILE), -(-height // TILE)
        self.tiles = self.tiles_x * self.tiles_y
        self.tile_start = ti.field(ti.i32, self.tiles + 1)  # counts, then (scanned) where each begins
        self.cursor = ti.field(ti.i32, self.tiles)
        self.scan = PrefixSum(self.tiles)
        # 3D: tiles without particles, now and when last drawn, hold the same pixels as then (background,
        # walls, solids): they are not drawn again while the view stays the same (`_signature`).
        # -1: not drawn yet.
        self.last_count = ti.field(ti.i32, self.tiles)
        # 3D: the farthest depth in each pixel row of a tile as its particles are drawn (EMPTY while a
        # pixel of the row is uncovered), refreshed every CULL_EVERY particles: a particle's row that
        # lies behind all of it is skipped before its chord is computed (3D spheres, 30k, one thread:
        # the tiles pass 15.2 -> 14.4 ms, and 13.9 refreshed every 32 particles instead of 16).
        self.row_far = ti.field(ti.i32, (self.tiles, TILE))
        self.last_count.fill(-1)
        self.changed = ti.field(ti.i32, self.tiles)  # drawn in this frame (the 3D surface's passes visit these)
        self.signature = None
        self.bins = ti.field(ti.i32, 4 * self.particles.capacity)  # particle slots, tile after tile
        self.edges = view.box.shape[0] // 2
        self.solids = view.obstacles  # the triangles GGUI draws
        self.triangles = self.solids.count // 3
        if self.triangles:
            self.solid_depth = ti.field(ti.i32, (height, width))
            self.solid_owner = ti.field(ti.i32, (height, width))
        self.surface = None  # 3D, render.style = "surface": its buffers, made when first drawn
        self.foam = FOAM_MAX  # 3D surface: the most of a pixel's colour foam replaces (0: no foam)
        self.water = None  # 2D, render.style = "surface": water.Water2D, made when first drawn

    def close(self):
        """Nothing to release (the fields live as long as Taichi does)."""

    def render(self) -> np.ndarray:
        """The current state as an (height, width, 3) uint8 image, top row first."""
        self.draw()
        packed = self.to_display().astype("<u4", copy=False).T[::-1]  # top row first
        return np.ascontiguousarray(packed).view(np.uint8).reshape(self.height, self.width, 4)[:, :, :3]

    def draw(self, color_by: str | None = None):
        """Draw the current state into `frame`, on the device (coloured by `color_by`, else the view's)."""
        self.view.update(color_by)
        if self.dim == 2:
            if self.view.style == "surface":
                self.water_2d().draw()  # every pixel, not tile by tile
            elif self.tiled:  # a CPU: the background, then the discs projected, painted and walled
                self.clear()
                self._draw_discs(self.view.radius * self.height, self.frame)
            else:
                self._project_2d(self.view.radius * self.height)
                self._tiles(0.0)
                self._lines_2d(self.frame)
            if self.triangles:
                self._solids_2d(self.frame)
        else:
            mvp, far, focal = self._camera()
            self.sphere_radius[None] = self.view.radius
            self._project(mvp, focal)
            self._tiles(far, spheres=self.view.style != "surface")
            if self.view.style == "surface":
                self._draw_surface(far, focal)
            if self.triangles:
                eye = self.view.camera.curr_position.to_numpy().tolist()
                self._solid_depth_pass(mvp, far)
                self._solid_owner_pass(mvp, far)
                self._solid_compose(ti.Vector(eye), self.frame)
            self._lines_3d(mvp, far, self.frame)

    def clear(self):
        """The whole frame the background: on a CPU NumPy's fill of the host array (0.09 ms at 1280 ×
        720; the same stores in a Taichi loop, which LLVM does not vectorise, 0.9 ms), on a GPU a
        kernel (Taichi's own Ndarray.fill refuses a u32 above 2^31)."""
        if isinstance(self.frame, np.ndarray):
            self.frame.fill(BACKGROUND_PACKED)
        else:
            self._clear(self.frame)

    @ti.kernel
    def _clear(self, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        for col, y in ti.ndrange(self.width, self.height):
            out[col, y] = ti.u32(BACKGROUND_PACKED)

    def water_2d(self):
        """The 2D surface style's drawing (water.Water2D), made when first asked for."""
        if self.water is None:
            from .water import Water2D

            self.water = Water2D(self)
        return self.water

    def to_display(self) -> np.ndarray:
        """The frame drawn last as GGUI's canvas takes it: (width, height) RGBA8 pixels packed in u32,
        y up. On a CPU the frame itself (the kernels draw into this host array); on a GPU a copy from
        the device. (GGUI's canvas takes a Taichi ndarray too, sparing a GPU the trip through the
        host, but Taichi 1.7.4's path for one fails: its get_field_info calls a method gone from
        Ndarray, and with that worked around, set_image crashed on the CPU backend.)"""
        return self.frame if isinstance(self.frame, np.ndarray) else self.frame.to_numpy()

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

    @ti.func
    def _pack(self, c):
        """Colour c (components in [0, 1]) as a pixel, rounded as NumPy's clip(255 c + 0.5)."""
        b = ti.cast(ti.min(ti.max(c, 0.0) * 255.0 + 0.5, 255.0), ti.i32)  # (i32: a cheaper conversion)
        return ti.cast(b[0] | (b[1] << 8) | (b[2] << 16), ti.u32) | ti.u32(OPAQUE)

    @ti.func
    def _put(self, out: ti.template(), row, col, c):
        self._store(out, row, col, self._pack(c))

    @ti.func
    def _store(self, out: ti.template(), row, col, packed):
        """A packed pixel at (row counted down, column) of the frame `out`."""
        out[col, self.height - 1 - row] = packed

    @ti.func
    def _load(self, out: ti.template(), row, col):
        return out[col, self.height - 1 - row]

    # --- tiles ---------------------------------------------------------------------------------
    def _tiles(self, far: float, spheres: bool = True):
        """Depth and owner of every pixel, then its colour (`spheres` False: the background alone,
        where the surface style colours the particles' pixels itself). On a CPU (3D; 2D paints its
        discs in _draw_discs): bin the particles to tiles and draw each tile in one thread. On a GPU,
        thousands of threads want work and atomics are cheap: every particle splats its own
        footprint, with atomics per pixel (one thread per tile also lost fragments of tiles holding
        thousands of particles on lavapipe's Vulkan)."""
        if self.tiled:
            self._bin_count()
            total = int(self.tile_start[self.tiles])
            if total > self.bins.shape[0]:  # a close camera: big spheres cover many tiles
                self.bins = ti.field(ti.i32, max(total, 2 * self.bins.shape[0]))
            self._bin_fill(self.bins)
            # The surface style too: it shades only pixels a particle covers now, in tiles drawn
            # now, so a tile without particles now or when last drawn is as it was (the 3D surface
            # frame 44.3 -> 42.5 ms on one thread, when every tile was drawn and copied).
            self._draw_tiles(self.bins, far, self._redraw_all(), spheres, self.frame)
        else:
            self._splat_depth(far)
            self._splat_owner(far)
            self._compose(spheres, self.frame)

    @ti.kernel
    def _splat_depth(self, far: ti.f32):
        for row, col in self.depth:
            self.depth[row, col] = EMPTY
            self.owner[row, col] = -1
        for i in range(self.particles.n[None]):
            s = self.screen[i]
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for row, col in ti.ndrange((r_lo, r_hi + 1), (c_lo, c_hi + 1)):
                q = self._fragment(s, col, row, far)
                if q >= 0:
                    ti.atomic_min(self.depth[row, col], q)

    @ti.kernel
    def _splat_owner(self, far: ti.f32):
        for i in range(self.particles.n[None]):
            s = self.screen[i]
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for row, col in ti.ndrange((r_lo, r_hi + 1), (c_lo, c_hi + 1)):
                q = self._fragment(s, col, row, far)
                if q >= 0 and q == self.depth[row, col]:
                    ti.atomic_max(self.owner[row, col], i)

    @ti.func
    def _footprint(self, i):
        """Particle i's square of pixels (columns c_lo..c_hi, rows r_lo..r_hi) clipped to the frame:
        empty (lo > hi) off screen, and for a particle behind the camera or not a number."""
        s = self.screen[i]
        c_lo, c_hi, r_lo, r_hi = 0, -1, 0, -1
        if s[2] > 0 and s[3] < 4.0 * (self.width + self.height):
            reach = ti.ceil(s[3]) + 1.0
            c0 = ti.min(ti.max(ti.floor(s[0]), -2.0 * self.width), 3.0 * self.width)
            r0 = ti.min(ti.max(ti.floor(s[1]), -2.0 * self.height), 3.0 * self.height)
            c_lo = ti.max(ti.cast(c0 - reach, ti.i32), 0)
            c_hi = ti.min(ti.cast(c0 + reach, ti.i32), self.width - 1)
            r_lo = ti.max(ti.cast(r0 - reach, ti.i32), 0)
            r_hi = ti.min(ti.cast(r0 + reach, ti.i32), self.height - 1)
        return c_lo, c_hi, r_lo, r_hi

    @ti.kernel
    def _bin_count(self):
        for t in range(self.tiles + 1):
            self.tile_start[t] = 0
        for i in range(self.particles.n[None]):
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for ty, tx in ti.ndrange((r_lo // TILE, r_hi // TILE + 1), (c_lo // TILE, c_hi // TILE + 1)):
                ti.atomic_add(self.tile_start[ty * self.tiles_x + tx], 1)
        self.scan.run(self.tile_start)
        for t in range(self.tiles):
            self.cursor[t] = self.tile_start[t]

    @ti.kernel
    def _bin_fill(self, bins: ti.template()):
        for i in range(self.particles.n[None]):
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            for ty, tx in ti.ndrange((r_lo // TILE, r_hi // TILE + 1), (c_lo // TILE, c_hi // TILE + 1)):
                bins[ti.atomic_add(self.cursor[ty * self.tiles_x + tx], 1)] = i

    @ti.func
    def _fragment(self, s, col, row, far):
        """The quantised depth at pixel (col, row) of the particle whose screen entry is s, or -1
        where it does not cover the pixel."""
        q = -1
        if ti.static(self.dim == 2):
            ox, oy = col + 0.5 - s[0], row + 0.5 - s[1]
            if ox * ox + oy * oy <= s[3] * s[3]:
                q = 0
        else:
            d = self._sphere_depth(s, col, row)
            if d > 0:
                q = self._quantize(d, far)
        return q

    @ti.func
    def _tile_box(self, t):
        """Tile t's pixels: rows row0..row1 − 1 (counted down), columns col0..col1 − 1."""
        row0, col0 = (t // self.tiles_x) * TILE, (t % self.tiles_x) * TILE
        return row0, ti.min(row0 + TILE, self.height), col0, ti.min(col0 + TILE, self.width)

    @ti.func
    def _order_key(self, i):
        """Tiles draw their particles nearest first, so that the winner of a pixel usually comes first
        and the rest are turned away cheaply."""
        return self.screen[i][2]

    @ti.func
    def _sort(self, bins: ti.template(), start, end):
        """Shell sort of bins[start:end] by _order_key (Ciura's gaps): a tile holds a few hundred."""
        for gap in ti.static([7983, 3548, 1577, 701, 301, 132, 57, 23, 10, 4, 1]):
            for a in range(start + gap, end):
                item = bins[a]
                key = self._order_key(item)
                b = a
                # Taichi's `and` evaluates both sides: clamp, so no read ever leaves the segment
                # (on a GPU another thread is sorting the next one).
                while b >= start + gap and self._order_key(bins[ti.max(b - gap, start)]) > key:
                    bins[b] = bins[b - gap]
                    b -= gap
                bins[b] = item

    @ti.func
    def _farthest(self, t, row0, row1, col0, col1):
        """The largest depth in tile t (EMPTY while any pixel is uncovered), and in each of its rows
        (row_far)."""
        d = 0
        for row in range(row0, row1):
            r = 0
            for col in range(col0, col1):
                r = ti.max(r, self.depth[row, col])
            self.row_far[t, row - row0] = r
            d = ti.max(d, r)
        return d

    def _redraw_all(self) -> bool:
        """Whether every tile is to be drawn, not only those with particles now or when last drawn:
        the view changed since the last frame (`_signature`)."""
        signature = self._signature()
        changed, self.signature = signature != self.signature, signature
        return changed

    def _signature(self):
        """What the pixels of a tile without particles depend on: the style, and the 2D framing or
        the 3D camera (walls and solids are drawn where they put them)."""
        if self.dim == 2:
            return (self.view.style, self.view.scale, tuple(self.view.offset))
        cam = self.view.camera
        return (self.view.style, tuple(np.ravel(cam.get_view_matrix()).tolist()),
                tuple(np.ravel(cam.get_projection_matrix(self.width / self.height)).tolist()))

    @ti.func
    def _rows(self, s, r_lo, r_hi):
        """The rows (r_lo .. r_hi clipped further) whose pixel centres the disc or sphere s may
        reach: its extent widened by CHORD_SLACK for rounding (the pixel test itself decides)."""
        top = ti.max(ti.cast(ti.ceil(s[1] - s[3] - 0.5 - CHORD_SLACK), ti.i32), r_lo)
        bottom = ti.min(ti.cast(ti.floor(s[1] + s[3] - 0.5 + CHORD_SLACK), ti.i32) + 1, r_hi + 1)
        return top, bottom

    @ti.func
    def _chord(self, s, row, c_lo, c_hi):
        """The columns (c_lo .. c_hi clipped further) whose pixel centres s's chord in `row` may
        reach, widened likewise."""
        dy = (row + 0.5 - s[1]) / s[3]
        half = s[3] * ti.sqrt(ti.max(1.0 - dy * dy, 0.0))
        first = ti.max(ti.cast(ti.ceil(s[0] - half - 0.5 - CHORD_SLACK), ti.i32), c_lo)
        last = ti.min(ti.cast(ti.floor(s[0] + half - 0.5 + CHORD_SLACK), ti.i32) + 1, c_hi + 1)
        return first, last

    @ti.kernel
    def _draw_discs(self, radius_px: ti.f32, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        """2D on a CPU, over the background, in one launch: the discs projected, painted in slot order
        on one thread, so that the highest slot covering a pixel wins (as a GPU's atomics decide), and
        the walls where no disc is. The background is `clear()`'s. Not tile by tile: a disc 6 px
        across lies in 2.3 tiles of 16 on average, each clipping its rows again, and the bins cost
        0.5 ms. The 2D demo's frame, one thread (benchmarks/frames.py against b84ddfc, which binned
        them): 4.5-4.9 -> 2.5-2.6 ms, the same pixels."""
        self._project_discs(radius_px)
        ti.loop_config(serialize=True)
        for i in range(self.particles.n[None]):
            s = self.screen[i]
            c_lo, c_hi, r_lo, r_hi = self._footprint(i)
            top, bottom = self._rows(s, r_lo, r_hi)
            for row in range(top, bottom):
                first, last = self._chord(s, row, c_lo, c_hi)
                for col in range(first, last):
                    if self._fragment(s, col, row, 0.0) >= 0:
                        self._store(out, row, col, self.packed[i])
        self.box_lines_2d(out, self._no_particle, 0)

    @ti.kernel
    def _draw_tiles(self, bins: ti.template(), far: ti.f32, everything: ti.i32, spheres: ti.template(),
                    out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        """3D on a CPU: each tile's spheres, nearest first, then its pixels coloured."""
        # A tile's cost varies with its particles: hand them out one by one, not in even shares.
        ti.loop_config(block_dim=1)
        for t in range(self.tiles):
            start, end = self.tile_start[t], self.tile_start[t + 1]
            self.changed[t] = everything or end > start or self.last_count[t] != 0
            if not self.changed[t]:
                continue  # no particles now or when last drawn: as it was
            self.last_count[t] = end - start
            row0, row1, col0, col1 = self._tile_box(t)
            for row in range(row0, row1):
                for col in range(col0, col1):
                    self.depth[row, col] = EMPTY
                    self.owner[row, col] = -1
            self._sort(bins, start, end)
            for r in range(TILE):
                self.row_far[t, r] = EMPTY
            farthest = EMPTY
            for k in range(start, end):
                i = bins[k]
                s = self.screen[i]
                # The particle's nearest depth: no pixel of it is nearer. The tile is covered by nearer
                # particles everywhere: skip it.
                near = self._quantize(s[2] - self.sphere_radius[None], far)
                if near <= farthest:
                    c_lo, c_hi, r_lo, r_hi = self._footprint(i)
                    top, bottom = self._rows(s, ti.max(r_lo, row0), ti.min(r_hi, row1 - 1))
                    for row in range(top, bottom):
                        if near > self.row_far[t, row - row0]:
                            continue  # nearer particles cover the row's every pixel
                        first, last = self._chord(s, row, ti.max(c_lo, col0), ti.min(c_hi, col1 - 1))
                        for col in range(first, last):
                            best = self.depth[row, col]
                            if near < best or (near == best and i > self.owner[row, col]):
                                q = self._fragment(s, col, row, far)
                                if q >= 0 and (q < best or (q == best and i > self.owner[row, col])):
                                    self.depth[row, col] = q
                                    self.owner[row, col] = i
                    if (k - start) % CULL_EVERY == CULL_EVERY - 1:
                        farthest = self._farthest(t, row0, row1, col0, col1)
            # Coloured while the tile's pixels are in cache; an empty tile is only background.
            for row in range(row0, row1):
                for col in range(col0, col1):
                    self._compose_pixel(out, row, col, spheres)

    @ti.kernel
    def _compose(self, spheres: ti.template(), out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        for row, col in self.owner:
            self._compose_pixel(out, row, col, spheres)

    @ti.func
    def _compose_pixel(self, out: ti.template(), row, col, spheres: ti.template()):
        i = self.owner[row, col]
        # Without spheres (the surface style, which shades the particles' pixels over this), the
        # background everywhere, sparing the spheres' shading.
        if i < 0 or ti.static(not spheres):
            self._store(out, row, col, ti.u32(BACKGROUND_PACKED))
        elif ti.static(self.dim == 2):  # a disc is flat: its colour packed once (_project_2d)
            self._store(out, row, col, self.packed[i])
        else:
            self._put(out, row, col, self._shade(row, col))

    @ti.func
    def _shade(self, row, col):
        """The colour of the particle that owns a pixel, lit as a sphere in 3D."""
        i = self.owner[row, col]
        c = self.view.color[i]
        if ti.static(self.dim == 3):
            s = self.screen[i]
            inv = 1.0 / s[3]
            u, v = (col + 0.5 - s[0]) * inv, (row + 0.5 - s[1]) * inv
            n = ti.Vector([u, -v, ti.sqrt(ti.max(1.0 - u * u - v * v, 0.0))])
            diffuse = ti.max(n.dot(ti.Vector(LIGHT)), 0.0)
            spec = ti.max(n.dot(ti.Vector(HALFWAY)), 0.0) ** 32
            c = c * (AMBIENT + DIFFUSE * diffuse) + SPECULAR * spec
        return ti.min(c, 1.0)

    # --- 2D ------------------------------------------------------------------------------------
    @ti.kernel
    def _project_2d(self, radius_px: ti.f32):
        self._project_discs(radius_px)

    @ti.func
    def _project_discs(self, radius_px):
        for i in range(self.particles.n[None]):
            centre = self.view.pos[i] * ti.Vector([self.width, self.height])
            # Rows count down from the top; the depth is any positive number (nothing is behind the camera).
            self.screen[i] = ti.Vector([centre[0], self.height - centre[1], 1.0, radius_px])
            self.packed[i] = self._pack(self.view.color[i])

    @ti.func
    def box_lines_2d(self, out: ti.template(), behind: ti.template(), arg):
        """The container's four edges, pixel by pixel, wherever behind(out, row, col, arg) says nothing of
        the fluid covers the pixel (the water style's test differs from the particles')."""
        for e in range(4):
            a = self.view.box_px[2 * e] * ti.Vector([self.width, self.height])
            b = self.view.box_px[2 * e + 1] * ti.Vector([self.width, self.height])
            steps = ti.cast(ti.ceil((b - a).norm()), ti.i32) + 1
            for s in range(steps + 1):
                p = a + (b - a) * (s / steps)
                col, row = ti.cast(ti.floor(p[0]), ti.i32), ti.cast(ti.floor(self.height - p[1]), ti.i32)
                col, row = ti.min(ti.max(col, 0), self.width - 1), ti.min(ti.max(row, 0), self.height - 1)
                if behind(out, row, col, arg):
                    self._put(out, row, col, ti.Vector(BOX_COLOR))

    @ti.func
    def _no_particle(self, out: ti.template(), row, col, unused):
        # A disc's colour is never the background's (the colour map's blue is 89/255 or more, the
        # background's 26), and the discs are drawn before the walls and the solids.
        return self._load(out, row, col) == ti.u32(BACKGROUND_PACKED)

    @ti.kernel
    def _lines_2d(self, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        self.box_lines_2d(out, self._no_particle, 0)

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
            self.screen[i] = ti.Vector([s[0], s[1], s[2], self.sphere_radius[None] * focal / ti.max(s[2], 1e-6)])

    @ti.func
    def _sphere_depth(self, s, col, row):
        """The depth at pixel (col, row) of the sphere whose screen entry is s, or -1 where it does not
        cover the pixel."""
        u, v = (col + 0.5 - s[0]) / s[3], (row + 0.5 - s[1]) / s[3]
        q = u * u + v * v
        d = -1.0
        if q <= 1.0 and s[2] > 0:
            d = s[2] - self.sphere_radius[None] * ti.sqrt(1.0 - q)
        return d

    @ti.kernel
    def _lines_3d(self, mvp: ti.types.matrix(4, 4, ti.f32), far: ti.f32,
                  out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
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
                            self._put(out, row, col, ti.Vector(BOX_COLOR))

    # --- 3D: the water's surface (render.style = "surface") --------------------------------------
    # Screen-space fluid rendering (after van der Laan, Green and Sainz 2009): the spheres' nearest
    # depth (the tiles' depth buffer) is smoothed by a separable bilateral filter, so the spheres melt
    # into one surface without blurring across its silhouettes; normals come from the smoothed depth;
    # the thickness of water along each ray, splatted at quarter resolution, sets how much of the
    # background shows through (Beer-Lambert, red absorbed first). Shading: Fresnel reflection of a
    # simple sky, the refracted colour, a specular highlight, and small white flecks of foam on
    # particles that are both fast and aerated (under-dense).
    def _draw_surface(self, far: float, focal: float):
        if self.surface is None:
            h, w = self.height, self.width
            cells = (-(-h // THICK_CELL), -(-w // THICK_CELL))
            self.surface = {"z": ti.field(ti.f32, (h, w)), "z2": ti.field(ti.f32, (h, w)),
                            "splat": ti.field(ti.f32, cells), "through": ti.Vector.field(3, ti.f32, cells)}
            self.surface_look = ti.Vector.field(4, ti.f32, self.particles.capacity)  # tint, foam
        f = self.surface
        eye = np.array(self.view.camera.curr_position.to_numpy(), float)
        centre = 0.5 * (np.array(self.view.lower) + np.array(self.view.upper))
        radius_px = self.view.radius * focal / max(float(np.linalg.norm(eye - centre)), 1e-9)
        reach = max(2, int(round(SMOOTHING * radius_px)))  # a sphere's radius on screen, mid-container
        self._linear_depth(f["z"], far)
        self._thickness(f["splat"])
        self._through(f["splat"], f["through"])
        self._bilateral(f["z"], f["z2"], 1, 0, reach)
        self._bilateral(f["z2"], f["z"], 0, 1, reach)
        v_ref = reference_speed(self.view.sim.config)
        self._shade_surface(f["z"], f["through"], focal, v_ref, self.foam, self.frame)

    @ti.kernel
    def _linear_depth(self, z: ti.template(), far: ti.f32):
        self._drawn_pixels(self._depth_to_z, z, self.depth, None, far)

    @ti.func
    def _depth_to_z(self, z: ti.template(), depth: ti.template(), unused: ti.template(), row, col, far):
        q = depth[row, col]
        z[row, col] = 0.0 if q == EMPTY else q / (DEPTH_LEVELS - 1) * far

    @ti.func
    def _drawn_pixels(self, task: ti.template(), a: ti.template(), b: ti.template(), c: ti.template(),
                      value):
        """task(a, b, c, row, col, value) at every pixel of the surface's buffers that may have changed.
        On a CPU only the tiles drawn in this frame (the depth's linearisation 1.1 -> 0.6 ms a
        3D frame): elsewhere no particle is, nor was when the tile was last drawn, so z holds 0 there
        from then (the filter keeps 0 at 0). On a GPU the whole frame."""
        if ti.static(self.tiled):
            ti.loop_config(block_dim=1)
            for t in range(self.tiles):
                if self.changed[t]:
                    row0, row1, col0, col1 = self._tile_box(t)
                    for row in range(row0, row1):
                        for col in range(col0, col1):
                            task(a, b, c, row, col, value)
        else:
            for row, col in self.depth:
                task(a, b, c, row, col, value)

    @ti.kernel
    def _thickness(self, thick: ti.template()):
        for r, c in thick:
            thick[r, c] = 0.0
        cell = THICK_CELL * THICK_CELL
        for i in range(self.particles.n[None]):
            s = self.screen[i]
            if s[2] > 0 and 0 <= s[0] < self.width and 0 <= s[1] < self.height:
                # A sphere's volume spread over the pixels it covers: its mean chord, 4R/3, on each.
                share = (4.0 / 3.0) * self.view.radius * math.pi * s[3] * s[3] / cell
                ti.atomic_add(thick[ti.cast(s[1], ti.i32) // THICK_CELL, ti.cast(s[0], ti.i32) // THICK_CELL], share)

    @ti.kernel
    def _through(self, thick: ti.template(), through: ti.template()):
        """The share of the background that shows through each cell: the thickness splat (one cell
        per sphere) spread over the cell's 3 × 3 neighbourhood, absorbed (once per cell, not pixel)."""
        for r, c in thick:
            t, cells = 0.0, 0.0
            for a, b in ti.ndrange((-1, 2), (-1, 2)):
                if 0 <= r + a < thick.shape[0] and 0 <= c + b < thick.shape[1]:
                    t += thick[r + a, c + b]
                    cells += 1.0
            # At most CLEAR of the background shows through: a thin sheet still reads as water.
            clear = ti.Vector([CLEAR, CLEAR, CLEAR])
            if t > 0:  # (most cells hold no water: no exp() there)
                clear = CLEAR * ti.exp(-ti.Vector(ABSORPTION) * (t / cells))
            through[r, c] = clear

    @ti.kernel
    def _bilateral(self, src: ti.template(), dst: ti.template(), dr: ti.i32, dc: ti.i32, reach: ti.i32):
        # LANES pixels of a row at a time, in straight-line code without branches per pixel, which the
        # compiler can vectorise: a pixel at a time took 1.3x as long (one thread), 16 lanes 10% less
        # for three times the compile time. A run of LANES empty pixels (most of a frame) is copied.
        # On a CPU only the tiles drawn in this frame: elsewhere src and dst hold 0 (see
        # _drawn_pixels).
        if ti.static(self.tiled):
            ti.loop_config(block_dim=1)
            for t in range(self.tiles):
                if self.changed[t]:
                    row0, row1, col0, _ = self._tile_box(t)
                    for row in range(row0, row1):
                        for b in range(TILE // LANES):
                            self._bilateral_block(src, dst, dr, dc, reach, row, col0 + b * LANES)
        else:
            for row, block in ti.ndrange(self.height, -(-self.width // LANES)):
                self._bilateral_block(src, dst, dr, dc, reach, row, block * LANES)

    @ti.func
    def _bilateral_block(self, src: ti.template(), dst: ti.template(), dr, dc, reach, row, col0):
        """The filter along (dr, dc) at LANES pixels of a row from column col0."""
        sigma_z = 3.0 * self.view.radius  # depth steps larger than a few particles: an edge, kept
        z0 = [src[row, ti.min(col0 + l, self.width - 1)] for l in ti.static(range(LANES))]
        wet = z0[0] > 0
        for l in ti.static(range(1, LANES)):
            wet = wet or z0[l] > 0
        out = [z0[l] for l in ti.static(range(LANES))]
        if wet:
            total = [0.0 for _ in ti.static(range(LANES))]
            weight = [0.0 for _ in ti.static(range(LANES))]
            for k in range(-reach, reach + 1):
                r = row + k * dr
                if 0 <= r < self.height:
                    x = k / (reach + 1.0)
                    for l in ti.static(range(LANES)):
                        c = col0 + l + k * dc
                        z = src[r, ti.min(ti.max(c, 0), self.width - 1)]
                        # Smooth bumps instead of Gaussians: no exp() in the innermost loop.
                        y = (z - z0[l]) / sigma_z
                        wk = (1.0 - x * x) * ti.max(1.0 - y * y, 0.0)
                        wk = ti.select((z > 0) & (c >= 0) & (c < self.width), wk, 0.0)
                        total[l] += wk * z
                        weight[l] += wk
            for l in ti.static(range(LANES)):
                out[l] = ti.select(z0[l] > 0, total[l] / ti.max(weight[l], 1e-30), z0[l])
        for l in ti.static(range(LANES)):
            if col0 + l < self.width:
                dst[row, col0 + l] = out[l]

    @ti.func
    def _view_point(self, row, col, d, focal):
        """The view-space point at a pixel whose smoothed depth is d (camera looking down −z)."""
        inv = 1.0 / focal
        return ti.Vector([(col + 0.5 - 0.5 * self.width) * inv * d, -(row + 0.5 - 0.5 * self.height) * inv * d, -d])

    @ti.func
    def _side(self, z: ti.template(), p, row, col, dr, dc, focal):
        """The smaller of the forward and backward differences of the surface along one axis at p,
        pixel (row, col)'s view-space point (zero where neither neighbour has water). The depths
        choose the neighbour; only its point is computed."""
        r1, c1 = ti.min(row + dr, self.height - 1), ti.min(col + dc, self.width - 1)
        r0, c0 = ti.max(row - dr, 0), ti.max(col - dc, 0)
        d, d1, d0 = -p[2], z[r1, c1], z[r0, c0]
        back = d1 <= 0 or (d0 > 0 and ti.abs(d - d0) < ti.abs(d1 - d))
        rn, cn, dn = ti.select(back, r0, r1), ti.select(back, c0, c1), ti.select(back, d0, d1)
        diff = (self._view_point(rn, cn, dn, focal) - p) * ti.select(back, -1.0, 1.0)
        return ti.select(dn > 0, diff, 0.0)

    @ti.kernel
    def _shade_surface(self, z: ti.template(), through: ti.template(), focal: ti.f32, v_ref: ti.f32,
                       foam_max: ti.f32, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        # What depends on the particle alone, once per particle rather than once per pixel: its
        # tint (color_by stays visible), and how much foam it carries. Foam is where the flow breaks:
        # on particles both fast and aerated (under-dense), drawn as a small fleck at the middle of
        # the particle's disc, not the whole sphere. A still tank is slow everywhere, its surface
        # particles included: no foam.
        rho0 = self.view.rest_density
        for i in range(self.particles.n[None]):
            tint = ti.Vector(WATER_DEEP) * (0.6 + 0.4 * self.view.color[i])
            aerated = ti.min(ti.max((FOAM_DENSITY * rho0 - self.particles.density[i]) / (0.25 * rho0), 0.0), 1.0)
            fast = ti.min(ti.max((self.particles.v[i].norm() / v_ref - FOAM_SPEED[0])
                                 / (FOAM_SPEED[1] - FOAM_SPEED[0]), 0.0), 1.0)
            self.surface_look[i] = ti.Vector([tint[0], tint[1], tint[2], foam_max * fast * aerated])
        self._drawn_pixels(self._shade_if_water, z, through, out, focal)

    @ti.func
    def _shade_if_water(self, z: ti.template(), through: ti.template(), out: ti.template(), row, col, focal):
        if z[row, col] > 0:
            self._shade_water(z, through, out, row, col, focal)

    @ti.func
    def _shade_water(self, z: ti.template(), through: ti.template(), out: ti.template(), row, col, focal):
        """A pixel of the water's surface (z > 0): lit from its normal, over what shows through."""
        light, half = ti.Vector(LIGHT), ti.Vector(HALFWAY)
        p = self._view_point(row, col, z[row, col], focal)
        dx = self._side(z, p, row, col, 0, 1, focal)
        dy = self._side(z, p, row, col, -1, 0, focal)  # rows count down, y up
        n = dx.cross(dy)
        if n.dot(n) < 1e-24:
            n = ti.Vector([0.0, 0.0, 1.0])
        n *= ti.rsqrt(n.dot(n))
        if n[2] < 0:
            n = -n
        eye = -p * ti.rsqrt(p.dot(p))
        cos = ti.max(n.dot(eye), 0.0)
        fresnel = 0.02 + 0.98 * (1.0 - cos) ** 5
        reflected = 2.0 * n.dot(eye) * n - eye
        sky = ti.Vector(HORIZON) + (ti.Vector(ZENITH) - ti.Vector(HORIZON)) * ti.max(reflected[1], 0.0)
        i = self.owner[row, col]
        look = self.surface_look[i]
        tint = ti.Vector([look[0], look[1], look[2]])
        clear = through[row // THICK_CELL, col // THICK_CELL]
        water = tint * (1.0 - clear) + ti.Vector(BACKGROUND) * clear
        c = water * (1.0 - fresnel) + sky * fresnel
        c += SURFACE_SPECULAR * ti.max(n.dot(half), 0.0) ** 64 + 0.15 * ti.max(n.dot(light), 0.0) * tint
        s = self.screen[i]
        u, v = (col + 0.5 - s[0]) / s[3], (row + 0.5 - s[1]) / s[3]
        fleck = ti.min(ti.max(1.0 - (u * u + v * v) / FOAM_FLECK**2, 0.0), 1.0)
        foam = look[3] * fleck
        c = c * (1.0 - foam) + foam * ti.Vector(FOAM)
        self._put(out, row, col, ti.min(c, 1.0))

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
    def _solids_2d(self, out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        size = ti.Vector([self.width, self.height])
        for t in range(self.triangles):
            q = [self.solids.vertices[3 * t + k] * size for k in ti.static(range(3))]
            a, b, c = [ti.Vector([p[0], self.height - p[1]]) for p in q]  # rows count down
            c_lo, c_hi, r_lo, r_hi = self._bounds(a, b, c)
            for col, row in ti.ndrange((c_lo, c_hi + 1), (r_lo, r_hi + 1)):
                if self._covers(a, b, c, col, row).min() >= 0.0:
                    self._put(out, row, col, ti.Vector(SOLID_COLOR))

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
    def _solid_compose(self, eye: ti.types.vector(3, ti.f32), out: ti.types.ndarray(dtype=ti.u32, ndim=2)):
        for row, col in self.owner:
            t = self.solid_owner[row, col]
            if t >= 0 and self.solid_depth[row, col] < self.depth[row, col]:
                v = [self.solids.vertices[3 * t + k] for k in ti.static(range(3))]
                n = (self.solids.normals[3 * t] + self.solids.normals[3 * t + 1]
                     + self.solids.normals[3 * t + 2]).normalized()
                towards_eye = (eye - (v[0] + v[1] + v[2]) / 3.0).normalized()
                light = AMBIENT + DIFFUSE * ti.abs(n.dot(towards_eye))  # two-sided, as GGUI's mesh
                self._put(out, row, col, ti.min(ti.Vector(SOLID_COLOR) * light, 1.0))


# The surface style's look, in linear RGB.
THICK_CELL = 4  # pixels per side of a cell of the thickness buffer
SMOOTHING = 2.0  # the bilateral filter's reach, in sphere radii on screen
LANES = 8  # pixels the bilateral filter computes side by side (SIMD); TILE is a multiple of it
ABSORPTION = (6.0, 2.0, 0.9)  # per metre of water: red goes first
WATER_DEEP = (0.08, 0.38, 0.62)  # the colour light scattered back by deep water takes
HORIZON, ZENITH = (0.62, 0.70, 0.78), (0.20, 0.36, 0.62)
FOAM = (0.92, 0.95, 0.97)
FOAM_MAX = 0.8
FOAM_SPEED = (0.5, 0.9)  # foam begins, and is full, at these multiples of v_ref = √(2 g H)
FOAM_DENSITY = 0.85  # and below this share of ρ0 (spray, a breaking crest's aerated water)
FOAM_FLECK = 0.45  # a foam fleck's radius, in particle radii
CLEAR = 0.6
SURFACE_SPECULAR = 0.9


def _packed(color) -> int:
    """A colour as the frame stores it (SoftwareRenderer._put, computed once on the host)."""
    b = np.clip(np.float32(color) * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint32)
    return int(b[0] | b[1] << 8 | b[2] << 16 | OPAQUE)


BACKGROUND_PACKED = _packed(BACKGROUND)


def _box_corners(lower, upper) -> np.ndarray:
    dim = len(lower)
    return np.array([[upper[a] if m >> a & 1 else lower[a] for a in range(dim)] for m in range(1 << dim)])

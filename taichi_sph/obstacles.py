"""Static obstacles, `[[obstacle]]`: boxes and spheres (circles in 2D), in 2D and 3D.

Every obstacle is a hard wall, whatever `boundary.method` is: a particle found inside one (or closer
than the wall margin) is put back on its surface and the velocity component into it is reflected and
scaled by `boundary.restitution`, as the container walls do. With `boundary.method = "particles"` the
surface is also sampled with boundary particles (boundary_particles.py), which push the fluid away
smoothly, so the hard wall only catches what would otherwise slip through.

A box is left through its nearest face among those that do not lie against the container (a box
standing on the floor never pushes a particle into the floor). Fluid of the initial blocks that falls
inside an obstacle is not created.
"""
import math

import numpy as np
import taichi as ti

from .errors import UserError

SHAPE_KEYS = {"box": ("lower", "upper"), "sphere": ("center", "radius")}


def check(tables: list, domain: dict, source: str) -> None:
    """Each table has exactly the keys of its shape and lies (at least partly) inside the domain."""
    lower, upper = domain["lower"], domain["upper"]
    for i, t in enumerate(tables):
        needed = SHAPE_KEYS[t["shape"]]
        for key in ("lower", "upper", "center", "radius"):
            shown = f"obstacle.{i}.{key}"
            if key in needed and t[key] is None:
                raise UserError(f"missing: a {t['shape']} needs {' and '.join(needed)}", source=source,
                                key=shown)
            if key not in needed and t[key] is not None:
                raise UserError(f"not a key of a {t['shape']} (it takes {' and '.join(needed)})",
                                source=source, key=shown)
        if t["shape"] == "box":
            if any(lo >= hi for lo, hi in zip(t["lower"], t["upper"])):
                raise UserError(f"expected upper > lower on every axis, got lower {t['lower']}, upper "
                                f"{t['upper']}", source=source, key=f"obstacle.{i}.upper")
            if any(hi <= dlo or lo >= dhi for lo, hi, dlo, dhi in zip(t["lower"], t["upper"], lower, upper)):
                raise UserError(f"the box {t['lower']} .. {t['upper']} is outside the domain {lower} .. "
                                f"{upper}", source=source, key=f"obstacle.{i}.lower")
            if not any(_open_faces(t["lower"], t["upper"], lower, upper)):
                raise UserError("the box fills the domain: expected a box with a face inside it",
                                source=source, key=f"obstacle.{i}.upper")
        elif any(c <= lo or c >= hi for c, lo, hi in zip(t["center"], lower, upper)):
            raise UserError(f"expected a center inside the domain {lower} .. {upper}, got {t['center']}",
                            source=source, key=f"obstacle.{i}.center")


def _open_faces(lo, hi, dom_lo, dom_hi):
    """Per face (axis a lower, axis a upper, ...): whether fluid can be pushed out through it."""
    faces = []
    for a in range(len(lo)):
        faces += [lo[a] > dom_lo[a], hi[a] < dom_hi[a]]
    return faces


def signed_distance(table: dict, x: np.ndarray) -> np.ndarray:
    """Distance from each row of x to the obstacle's surface: negative inside."""
    x = np.asarray(x, float)
    if table["shape"] == "sphere":
        return np.linalg.norm(x - np.asarray(table["center"]), axis=1) - table["radius"]
    lo, hi = np.asarray(table["lower"]), np.asarray(table["upper"])
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q = np.abs(x - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(q.max(axis=1), 0.0)


def outside_all(tables: list, x: np.ndarray) -> np.ndarray:
    """A mask of the rows of x that lie in no obstacle."""
    keep = np.ones(len(x), bool)
    for t in tables:
        keep &= signed_distance(t, x) >= 0.0
    return keep


def surface_samples(table: dict, spacing: float) -> np.ndarray:
    """Points one layer deep under the surface (Δx/2 inside it), about Δx apart."""
    dim = len(table["center"] if table["shape"] == "sphere" else table["lower"])
    if table["shape"] == "box":
        half = 0.5 * spacing
        return box_shell([a + half for a in table["lower"]], [b - half for b in table["upper"]], spacing)
    return sphere_shell(table["center"], table["radius"] - 0.5 * spacing, spacing, dim)


def box_shell(lower, upper, spacing: float) -> np.ndarray:
    """Points on the surface of a box, about `spacing` apart, corners included (a box thinner than
    the spacing along an axis becomes one layer there)."""
    axes = []
    for lo, hi in zip(lower, upper):
        if hi - lo <= 1e-9 * spacing:
            axes.append(np.array([0.5 * (lo + hi)]))
        else:
            axes.append(np.linspace(lo, hi, max(1, round((hi - lo) / spacing)) + 1))
    grids = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([g.ravel() for g in grids], 1)
    idx = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(len(a)) for a in axes], indexing="ij")], 1)
    on_face = np.zeros(len(pts), bool)
    for a, axis in enumerate(axes):
        on_face |= (idx[:, a] == 0) | (idx[:, a] == len(axis) - 1)
    return pts[on_face]


def sphere_shell(center, radius: float, spacing: float, dim: int) -> np.ndarray:
    """Points on a circle (2D) or sphere (3D, a Fibonacci lattice), about `spacing` apart."""
    c = np.asarray(center, float)
    if radius <= 0.0:
        return c[None, :]
    if dim == 2:
        n = max(3, round(2 * math.pi * radius / spacing))
        t = 2 * math.pi * np.arange(n) / n
        return c + radius * np.stack([np.cos(t), np.sin(t)], 1)
    n = max(4, round(4 * math.pi * radius**2 / spacing**2))
    k = np.arange(n) + 0.5
    y = 1.0 - 2.0 * k / n
    ring = np.sqrt(1.0 - y * y)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    return c + radius * np.stack([ring * np.cos(phi), y, ring * np.sin(phi)], 1)


class _Shape:
    """One obstacle as the constants a Taichi function needs (unrolled with ti.static)."""

    def __init__(self, table: dict, domain: dict, margin: float):
        self.kind = table["shape"]
        if self.kind == "box":
            self.lo = [a - margin for a in table["lower"]]
            self.hi = [b + margin for b in table["upper"]]
            self.open = _open_faces(table["lower"], table["upper"], domain["lower"], domain["upper"])
        else:
            self.center = [float(a) for a in table["center"]]
            self.radius = float(table["radius"]) + margin


@ti.data_oriented
class Obstacles:
    def __init__(self, tables: list, domain: dict, margin: float, restitution):
        self.tables = tables
        self.dim = len(domain["lower"])
        self.shapes = [_Shape(t, domain, margin) for t in tables]
        self.restitution = restitution  # the container walls' 0-d field: one restitution for all

    @ti.func
    def apply(self, x, v):
        """Put a particle found inside an obstacle back on its surface; reflect its normal velocity."""
        e = self.restitution[None]
        for s in ti.static(self.shapes):
            if ti.static(s.kind == "box"):
                inside = True
                for a in ti.static(range(self.dim)):
                    inside = inside and s.lo[a] < x[a] < s.hi[a]
                if inside:
                    best, axis, side = 1e30, 0, 0
                    for a in ti.static(range(self.dim)):
                        if ti.static(s.open[2 * a]) and x[a] - s.lo[a] < best:
                            best, axis, side = x[a] - s.lo[a], a, 0
                        if ti.static(s.open[2 * a + 1]) and s.hi[a] - x[a] < best:
                            best, axis, side = s.hi[a] - x[a], a, 1
                    for a in ti.static(range(self.dim)):
                        if axis == a:
                            if side == 0:
                                x[a] = s.lo[a]
                                if v[a] > 0:
                                    v[a] = -e * v[a]
                            else:
                                x[a] = s.hi[a]
                                if v[a] < 0:
                                    v[a] = -e * v[a]
            else:
                d = x - ti.Vector(s.center)
                r = d.norm()
                if r < s.radius:
                    n = ti.Vector.unit(self.dim, 1, ti.f32)  # the centre itself: leave upwards
                    if r > 1e-9 * s.radius:
                        n = d / r
                    x = ti.Vector(s.center) + s.radius * n
                    vn = v.dot(n)
                    if vn < 0:
                        v -= (1.0 + e) * vn * n
        return x, v

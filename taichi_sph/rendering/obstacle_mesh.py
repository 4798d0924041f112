"""Drawing `[[obstacle]]` solids with GGUI: filled boxes and discs on the 2D canvas, meshes in 3D.

The geometry is fixed, so the triangles are made once on the host; ParticleView.draw calls `draw`.
"""
import math

import numpy as np
import taichi as ti

COLOR = (0.42, 0.36, 0.30)  # dry stone, apart from the water's blues
CIRCLE_SEGMENTS = 64
SPHERE_RINGS, SPHERE_SEGMENTS = 16, 32


def box_triangles(lower, upper) -> np.ndarray:
    """Triangle corners (3 rows each) covering a rectangle (2D) or the faces of a box (3D)."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if len(lo) == 2:
        a, b, c, d = lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]
        return np.array([a, b, c, a, c, d], float)
    tris = []
    for axis in range(3):
        u, w = [k for k in range(3) if k != axis]
        for side in (lo[axis], hi[axis]):
            quad = []
            for du, dw in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.empty(3)
                p[axis], p[u], p[w] = side, (lo[u], hi[u])[du], (lo[w], hi[w])[dw]
                quad.append(p)
            tris += [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
    return np.array(tris)


def sphere_triangles(center, radius: float, dim: int) -> np.ndarray:
    """A disc as a triangle fan (2D), or a latitude–longitude sphere (3D)."""
    c = np.asarray(center, float)
    if dim == 2:
        t = 2 * math.pi * np.arange(CIRCLE_SEGMENTS + 1) / CIRCLE_SEGMENTS
        rim = c + radius * np.stack([np.cos(t), np.sin(t)], 1)
        return np.stack([np.broadcast_to(c, rim[:-1].shape), rim[:-1], rim[1:]], 1).reshape(-1, 2)

    def point(i, j):
        theta, phi = math.pi * i / SPHERE_RINGS, 2 * math.pi * j / SPHERE_SEGMENTS
        return c + radius * np.array([math.sin(theta) * math.cos(phi), math.cos(theta),
                                      math.sin(theta) * math.sin(phi)])

    tris = []
    for i in range(SPHERE_RINGS):
        for j in range(SPHERE_SEGMENTS):
            a, b, cc, d = point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1)
            tris += [a, b, cc, a, cc, d]
    return np.array(tris)


def triangles(tables: list, dim: int) -> np.ndarray:
    parts = [box_triangles(t["lower"], t["upper"]) if t["shape"] == "box"
             else sphere_triangles(t["center"], t["radius"], dim) for t in tables]
    return np.concatenate(parts).astype(np.float32) if parts else np.zeros((0, dim), np.float32)


def normals(tables: list) -> np.ndarray:
    """3D: the outward normal at each vertex of `triangles` (faces of a box, radii of a sphere), so
    that the scene's light shades them."""
    parts = []
    for t in tables:
        if t["shape"] == "sphere":
            parts.append((sphere_triangles(t["center"], t["radius"], 3) - t["center"]) / t["radius"])
        else:
            for axis in range(3):
                for sign in (-1.0, 1.0):
                    n = np.zeros(3)
                    n[axis] = sign
                    parts.append(np.tile(n, (6, 1)))
    return np.concatenate(parts).astype(np.float32)


class ObstacleView:
    def __init__(self, view):
        """`view`: the ParticleView whose frame the obstacles are drawn into."""
        self.dim = view.dim
        self.world = tris = triangles(view.sim.config["obstacle"], self.dim)
        self.count = len(tris)
        if not self.count:
            return
        self.vertices = ti.Vector.field(tris.shape[1], ti.f32, self.count)
        if self.dim == 2:
            self.fit(view)
        else:
            self.vertices.from_numpy(tris)
        if self.dim == 3:
            self.normals = ti.Vector.field(3, ti.f32, self.count)
            self.normals.from_numpy(normals(view.sim.config["obstacle"]))

    def fit(self, view):
        """2D: world → canvas coordinates in [0, 1]², as the view maps particles now."""
        if self.count and self.dim == 2:
            px = (self.world - view.lower) * view.scale + view.offset
            self.vertices.from_numpy((px / [view.width, view.height]).astype(np.float32))

    def draw(self, canvas=None, scene=None):
        if not self.count:
            return
        if self.dim == 2:
            canvas.triangles(self.vertices, color=COLOR)
        else:
            scene.mesh(self.vertices, normals=self.normals, color=COLOR, two_sided=True)

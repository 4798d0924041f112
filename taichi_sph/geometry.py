"""Shapes in numpy, no Taichi: the fluid's blocks, the obstacles and the emitters' nozzles, and their
checks against the container.

- Blocks (`[[block]]`): a cell-centred lattice of spacing Δx, round(width/Δx) particles per axis.
- Obstacles (`[[obstacle]]`): boxes and spheres (circles in 2D) as signed distances and as surface
  samples (`box_shell`, `sphere_shell`, also the container's shell of boundary particles). As walls
  they act in boundary/obstacles.py, and are drawn by rendering/obstacle_mesh.py.
- Nozzles (`[[emitter]]`): a row (2D) or a disc (3D) of lattice points across the jet; emitters.py
  emits from them.

The config's checks (`check_blocks`, `check_obstacles`, `check_emitters`) raise one UserError naming
the key.
"""
import math

import numpy as np

from .errors import UserError


# --- blocks ----------------------------------------------------------------------------------------
def lattice_counts(lower, upper, spacing: float) -> list[int]:
    """Particles along each axis of a box: round(width / Δx) (docs/config.md)."""
    return [int(round((hi - lo) / spacing)) for lo, hi in zip(lower, upper)]


def fill_block(lower, upper, spacing: float) -> np.ndarray:
    """A cell-centred lattice at spacing Δx, centred in the box, x varying fastest.

    The spacing is exactly Δx, so each particle carries one cell's worth of fluid; when the width is
    not a multiple of Δx the lattice is centred and the leftover splits evenly between both sides.
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    counts = lattice_counts(lower, upper, spacing)
    if min(counts) <= 0:
        return np.zeros((0, len(lower)), np.float32)
    start = lower + 0.5 * (upper - lower - np.asarray(counts) * spacing) + 0.5 * spacing
    axes = [(start[a] + spacing * np.arange(counts[a])).astype(np.float32) for a in range(len(counts))]
    # meshgrid with indexing="ij" then reversed axes puts the first axis (x) fastest in C order.
    grids = np.meshgrid(*axes[::-1], indexing="ij", copy=False)
    return np.stack([g.ravel() for g in grids[::-1]], axis=1)


def initial_particles(config: dict) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of every block, in fill order (the particle ids)."""
    dim = config["simulation"]["dim"]
    spacing = config["fluid"]["spacing"]
    xs, vs = [np.zeros((0, dim), np.float32)], [np.zeros((0, dim), np.float32)]
    for block in config["block"]:
        x = fill_block(block["lower"], block["upper"], spacing)
        xs.append(x)
        vs.append(np.broadcast_to(np.asarray(block["velocity"], np.float32), x.shape))
    return np.concatenate(xs), np.concatenate(vs).astype(np.float32)


def check_blocks(blocks: list, domain: dict, spacing: float, source: str) -> None:
    """Each block is a box inside the domain, overlaps no other, and holds particles at this spacing."""
    lower, upper = domain["lower"], domain["upper"]
    for i, b in enumerate(blocks):
        if any(lo >= hi for lo, hi in zip(b["lower"], b["upper"])):
            raise UserError(f"expected upper > lower on every axis, got lower {b['lower']}, upper "
                            f"{b['upper']}", source=source, key=f"block.{i}.upper")
        for name, corner in (("lower", b["lower"]), ("upper", b["upper"])):
            if any(c < lo or c > hi for c, lo, hi in zip(corner, lower, upper)):
                raise UserError(f"{corner} is outside the domain {lower} .. {upper}: the block must lie "
                                f"inside the container walls", source=source, key=f"block.{i}.{name}")
        for j in range(i):
            other = blocks[j]
            if all(a_lo < b_hi and b_lo < a_hi for a_lo, a_hi, b_lo, b_hi
                   in zip(b["lower"], b["upper"], other["lower"], other["upper"])):
                raise UserError(f"overlaps block {j} ({other['lower']} .. {other['upper']}): expected "
                                f"blocks that do not overlap (their particles would sit on each other)",
                                source=source, key=f"block.{i}")
        count = math.prod(lattice_counts(b["lower"], b["upper"], spacing))
        if count == 0:
            raise UserError(f"holds no particles at fluid.spacing = {spacing}: expected a block at least "
                            f"one spacing wide on every axis", source=source, key=f"block.{i}")


# --- obstacles -------------------------------------------------------------------------------------
SHAPE_KEYS = {"box": ("lower", "upper"), "sphere": ("center", "radius")}


def check_obstacles(tables: list, domain: dict, source: str) -> None:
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
            if not any(open_faces(t["lower"], t["upper"], lower, upper)):
                raise UserError("the box fills the domain: expected a box with a face inside it",
                                source=source, key=f"obstacle.{i}.upper")
        elif any(c <= lo or c >= hi for c, lo, hi in zip(t["center"], lower, upper)):
            raise UserError(f"expected a center inside the domain {lower} .. {upper}, got {t['center']}",
                            source=source, key=f"obstacle.{i}.center")


def open_faces(lo, hi, dom_lo, dom_hi):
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


# --- nozzles ---------------------------------------------------------------------------------------
def unit(direction) -> np.ndarray:
    d = np.asarray(direction, float)
    return d / np.linalg.norm(d)


def nozzle(position, direction, size: float, spacing: float) -> np.ndarray:
    """The nozzle's points: lattice points Δx apart, across the jet, within `size` of each other."""
    d = unit(direction)
    centre = np.asarray(position, float)
    across = max(1, round(size / spacing))
    steps = (np.arange(across) - 0.5 * (across - 1)) * spacing
    if len(d) == 2:
        return centre + steps[:, None] * np.array([-d[1], d[0]])
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    a, b = (g.ravel() for g in np.meshgrid(steps, steps, indexing="ij"))
    radius = 0.5 * max(size, spacing) + 1e-6 * spacing
    keep = a * a + b * b <= radius * radius
    if not keep.any():
        keep = a * a + b * b == (a * a + b * b).min()
    return centre + a[keep, None] * e1 + b[keep, None] * e2


def check_emitters(tables: list, domain: dict, obstacles: list, spacing: float, source: str) -> None:
    """Each nozzle lies inside the domain and outside every obstacle, by at least half a spacing (the
    room a particle takes next to a wall, as the blocks' lattice has next to the container's)."""
    lower, upper = domain["lower"], domain["upper"]
    for i, t in enumerate(tables):
        if not any(a != 0.0 for a in t["direction"]):
            raise UserError("expected a non-zero direction", source=source, key=f"emitter.{i}.direction")
        r = 0.5 * t["size"]
        if any(p - r <= lo or p + r >= hi for p, lo, hi in zip(t["position"], lower, upper)):
            raise UserError(f"expected the nozzle (position ± size/2) inside the domain {lower} .. {upper}, "
                            f"got position {t['position']}", source=source, key=f"emitter.{i}.position")
        if t.get("stop") is not None and t["stop"] <= t["start"]:
            raise UserError(f"expected stop > start = {t['start']}, got {t['stop']}", source=source,
                            key=f"emitter.{i}.stop")
        points = nozzle(t["position"], t["direction"], t["size"], spacing)
        for j, o in enumerate(obstacles):
            gap = signed_distance(o, points).min()
            if gap < 0.5 * spacing:
                where = "inside" if gap < 0 else f"{gap:.3g} m from"
                raise UserError(f"the nozzle at {t['position']} lies {where} obstacle {j} ({o['shape']}): "
                                f"expected it outside every obstacle, by at least half of fluid.spacing "
                                f"({0.5 * spacing:g} m)", source=source, key=f"emitter.{i}.position")


EXACT_POINTS = 200_000  # lattice sites counted one by one (a few ms); more: judged by the corners


def check_fluid_outside_obstacles(blocks: list, obstacles: list, spacing: float, emitters: bool,
                                  source: str) -> None:
    """Fluid of the blocks inside obstacles is not made: refuse a scene left with none (and no
    emitter to bring some), naming the obstacle that covers the first block."""
    if emitters or not obstacles or not blocks:
        return
    total = sum(math.prod(lattice_counts(b["lower"], b["upper"], spacing)) for b in blocks)
    if total <= EXACT_POINTS:
        left = sum(int(outside_all(obstacles, fill_block(b["lower"], b["upper"], spacing)).sum())
                   for b in blocks)
    else:  # a block is covered when its lattice's corners lie in one obstacle (both shapes are convex)
        left = sum(not any(_covers(o, b, spacing) for o in obstacles) for b in blocks)
    if left == 0:
        first = fill_block(blocks[0]["lower"], blocks[0]["upper"], spacing)[:1]
        j = next((j for j, o in enumerate(obstacles) if signed_distance(o, first)[0] < 0), 0)
        raise UserError(f"covers all the fluid: every particle of the blocks would lie inside the "
                        f"obstacles, and none is made there: expected fluid outside them",
                        source=source, key=f"obstacle.{j}")


def _covers(obstacle: dict, block: dict, spacing: float) -> bool:
    lower, upper = np.asarray(block["lower"], float), np.asarray(block["upper"], float)
    counts = np.asarray(lattice_counts(lower, upper, spacing))
    first = lower + 0.5 * (upper - lower - counts * spacing) + 0.5 * spacing  # as fill_block places it
    last = first + (counts - 1) * spacing
    corners = np.array(np.meshgrid(*zip(first, last), indexing="ij")).reshape(len(first), -1).T
    return bool((signed_distance(obstacle, corners) < 0).all())


def obstacle_volume(obstacle: dict, domain: dict) -> float:
    """The obstacle's volume (area in 2D) inside the container: exact for a box, and for a sphere
    counted on a 64-per-axis grid where the container cuts it."""
    lo, hi = np.asarray(domain["lower"], float), np.asarray(domain["upper"], float)
    if obstacle["shape"] == "box":
        a = np.maximum(np.asarray(obstacle["lower"]), lo)
        b = np.minimum(np.asarray(obstacle["upper"]), hi)
        return float(np.prod(np.maximum(b - a, 0.0)))
    c, r = np.asarray(obstacle["center"], float), obstacle["radius"]
    dim = len(c)
    full = math.pi * r * r if dim == 2 else 4.0 / 3.0 * math.pi * r ** 3
    a, b = np.maximum(c - r, lo), np.minimum(c + r, hi)
    if np.all(a == c - r) and np.all(b == c + r):
        return full
    cells = 64
    axes = [a[k] + (np.arange(cells) + 0.5) * (b[k] - a[k]) / cells for k in range(dim)]
    grid = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], 1)
    inside = np.count_nonzero(np.linalg.norm(grid - c, axis=1) < r)
    return float(inside * np.prod((b - a) / cells))

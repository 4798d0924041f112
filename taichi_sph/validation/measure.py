"""What is measured on the particles: the surge front, the column height, the hydrostatic profile.

Particles sit on a cell-centred lattice, each one the centre of a cell Δx wide, so the fluid's edge
is half a spacing beyond its outermost particle: the initial column measures exactly a by 2a.
"""
import numpy as np

# Particles farther apart than the kernel support h = 2Δx do not interact: such a gap separates a
# droplet from the fluid body. One more spacing of slack keeps a stretched, thin surge tip attached.
GAP_SPACINGS = 3.0


def connected_extent(coord: np.ndarray, spacing: float, gap: float = GAP_SPACINGS) -> float:
    """The edge of the fluid connected to the wall at coordinate 0.

    Walk the particles in order of `coord` from the wall and stop at the first gap wider than
    `gap` spacings: what lies beyond is spray, not the front. Returns that last particle's
    coordinate plus half a spacing (its cell's far side); 0 when there is no particle.
    """
    if len(coord) == 0:
        return 0.0
    c = np.sort(coord)
    breaks = np.flatnonzero(np.diff(c) > gap * spacing)
    last = c[breaks[0]] if len(breaks) else c[-1]
    return float(last) + 0.5 * spacing


def surge_front(x: np.ndarray, spacing: float) -> float:
    """The leading edge of the fluid along the floor, measured from the back wall at x = 0."""
    return connected_extent(x[:, 0], spacing)


def column_height(x: np.ndarray, spacing: float, strip: float) -> float:
    """The height of the residual column at the back wall: the connected fluid within `strip` of the
    wall (at least 2Δx), measured from the floor at y = 0. The seed's `reflect` walls press a layer
    of particles flat against the wall with voids beside it, so a strip one particle wide would
    read a void as the top of the column."""
    at_wall = x[:, 0] < max(strip, 2.0 * spacing)
    return connected_extent(x[at_wall, 1], spacing)


def free_surface(x: np.ndarray, spacing: float) -> float:
    """The level of a resting free surface: the median over columns Δx wide of each column's top
    particle, plus half a spacing (robust to one particle riding high or a dip at a wall)."""
    col = np.floor(x[:, 0] / spacing).astype(np.int64)
    order = np.lexsort((x[:, 1], col))
    last_of_column = np.r_[np.flatnonzero(np.diff(col[order])), len(order) - 1]
    return float(np.median(x[order[last_of_column], 1])) + 0.5 * spacing


def weight_depth(x: np.ndarray, spacing: float, width: float) -> np.ndarray:
    """Per particle of a 2D fluid at rest, the depth of fluid at rest density whose weight it carries:
    the particles above it, each Δx² of fluid, over the floor's width (a particle carries half its own
    cell). At rest the pressure at a height holds up exactly the fluid above it, p = ρ0 g × this,
    whatever the arrangement near the surface (a top row sunk a fraction of Δx into the next, or a
    column compressed by the solver's tolerance, moves the surface, not this weight). Particles
    within half a spacing of its height count half, as its own does: ranked one by one, a row's
    particles, level to round-off, carried from nothing to the whole row's weight in whatever order
    round-off put them (a flip tank's wall column read 2.4% off at D/20, every particle exact)."""
    y = x[:, 1]
    ys = np.sort(y)
    higher = len(y) - np.searchsorted(ys, y + 0.5 * spacing, side="right")
    level = len(y) - higher - np.searchsorted(ys, y - 0.5 * spacing, side="left")
    return (higher + 0.5 * level) * spacing * spacing / width


def layer_means(depth: np.ndarray, pressure: np.ndarray, thickness: float, lo: float, hi: float):
    """Mean depth and mean pressure of horizontal layers `thickness` thick between depths lo and hi.
    Single particles scatter by the SPH density noise; whole layers do not."""
    edges = np.arange(lo, hi - 0.5 * thickness, thickness)
    d, p = [], []
    for top in edges:
        layer = (depth >= top) & (depth < top + thickness)
        if layer.any():
            d.append(depth[layer].mean())
            p.append(pressure[layer].mean())
    return np.array(d), np.array(p)

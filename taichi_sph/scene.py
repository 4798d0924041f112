"""Initial particles from the config's `[[block]]` boxes."""
import numpy as np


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

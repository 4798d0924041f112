"""FLIP's artefacts on the 2D demo, as numbers (issue 21): water held at the lid (it fell in drips, the
spray's one-particle columns), the columns themselves, and the bulk's streaks.

    .venv/bin/python benchmarks/artefacts.py [--config configs/dam_break_2d.toml]
                                             [--at 0.9,1.0,...,2.0] [--png FILE] [--set KEY=VALUE ...]

Runs the scene through the times `--at` and measures its particles at each:
- at the lid: particles within 3Δx of the domain's upper wall (summed over the times);
- columns: of the airborne particles (SPH density under 0.8 ρ0: spray and thin sheets, not the
  body), the share with another airborne particle straight above or below it, within 0.2 Δx sideways
  and h up or down (over all the times);
- streaks, three ways, in the interior cells of a grid h wide (a cell whose 2·dim neighbours hold
  fluid too), each the mean over the times:
  - the coefficient of variation (standard deviation over mean) of the particle count per interior
    cell, where a fluid spread evenly at ρ0 holds (h/Δx)^dim each;
  - lines: the share of the interior particles with another closer than 0.8 Δx (in a line particles
    crowd along it, with gaps beside; in a rest lattice none is);
  - holes: the share of the interior area (sampled every Δx/4) farther than 0.6 Δx from every
    particle (the dark gaps between lines; in a square lattice of spacing Δx, 5% of the area).
`--png` also writes the frame at the first time, drawn as particles (render.style = "particles").
The README's figures: the default times, with `--set simulation.dt=` ×0.99, 1 and 1.01 (the flow is
chaotic: a step 1% longer is another run).
"""
import argparse
import json

import numpy as np


def columns(x: np.ndarray, airborne: np.ndarray, spacing: float, h: float) -> tuple[int, int]:
    """(airborne particles with another straight above or below, airborne particles)."""
    a = x[airborne]
    if len(a) < 2:
        return 0, len(a)
    dx = np.abs(a[:, None, 0] - a[None, :, 0])
    dy = np.abs(a[:, None, 1] - a[None, :, 1])
    near = (dx < 0.2 * spacing) & (dy < h) & (dy > 0.0)
    return int(near.any(axis=1).sum()), len(a)


def interior(x: np.ndarray, lower, upper, h: float):
    """The interior cells (a grid h wide: a cell whose 2·dim neighbours hold fluid too), as a mask,
    with the particle counts per cell and the map from a point to its cell."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    res = np.array([max(1, int(round((b - a) / h))) for a, b in zip(lower, upper)])

    def cell_of(p):
        return np.clip(((p - lower) / ((upper - lower) / res)).astype(int), 0, res - 1)

    cell = cell_of(x)
    counts = np.zeros(res, int)
    np.add.at(counts, tuple(cell.T), 1)
    full = counts > 0
    inner = full.copy()
    for axis in range(x.shape[1]):
        for shift in (-1, 1):
            inner &= np.roll(full, shift, axis=axis)
        edge = [slice(None)] * x.shape[1]
        edge[axis] = 0
        inner[tuple(edge)] = False
        edge[axis] = -1
        inner[tuple(edge)] = False
    return inner, counts, cell_of


def nearest(points: np.ndarray, x: np.ndarray, reach: float, lower) -> np.ndarray:
    """Each point's distance to the nearest particle of x other than itself (points may be x),
    capped at `reach`: the particles binned in cells `reach` wide, each point's 3^dim cells searched."""
    lower = np.asarray(lower, float)
    key = lambda p: np.floor((p - lower) / reach).astype(int) + 1  # a border of empty cells
    kx, kp = key(x), key(points)
    res = np.maximum(kx.max(axis=0), kp.max(axis=0)) + 2
    flat = lambda k: np.ravel_multi_index(tuple(k.T), res)
    fx = flat(kx)
    order = np.argsort(fx, kind="stable")
    counts = np.bincount(fx, minlength=int(np.prod(res)))
    start = np.concatenate([[0], np.cumsum(counts)])
    table = np.full((int(np.prod(res)), max(int(counts.max()), 1)), -1)
    table[fx[order], np.arange(len(x)) - start[fx[order]]] = order  # each cell's particles, -1 padded
    best = np.full(len(points), reach)
    for off in np.ndindex(*([3] * x.shape[1])):
        cand = table[flat(kp + np.array(off) - 1)]  # (points, per cell)
        d = np.linalg.norm(points[:, None, :] - x[np.maximum(cand, 0)], axis=-1)
        d[(cand < 0) | (d == 0.0)] = reach
        best = np.minimum(best, d.min(axis=1))
    return best


def streaks(x: np.ndarray, lower, upper, h: float, spacing: float) -> dict:
    """The bulk's streaks: the particle count's coefficient of variation over the interior cells,
    and the share of interior particles in lines and of interior area in holes (the module's notes)."""
    inner, counts, cell_of = interior(x, lower, upper, h)
    c = counts[inner]
    in_bulk = inner[tuple(cell_of(x).T)]
    lines = nearest(x, x, 2 * spacing, lower)[in_bulk] < 0.8 * spacing
    axes = [np.arange(a, b, spacing / 4) + spacing / 8 for a, b in zip(lower, upper)]
    samples = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, x.shape[1])
    samples = samples[inner[tuple(cell_of(samples).T)]]
    holes = nearest(samples, x, 2 * spacing, lower) > 0.6 * spacing
    return {"cell_count_cv": float(c.std() / c.mean()), "lines": float(lines.mean()), "holes": float(holes.mean())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/dam_break_2d.toml")
    ap.add_argument("--at", default=",".join(f"{0.9 + 0.1 * k:.1f}" for k in range(12)),
                    help="times, comma-separated (default: 0.9 to 2.0 s every 0.1 s)")
    ap.add_argument("--png")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    from taichi_sph import runtime
    runtime.init("cpu")
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    cfg = load(args.config, args.set)
    sim = Scene(cfg)
    fluid, upper = cfg["fluid"], cfg["domain"]["upper"]
    spacing, h, rho0 = float(fluid["spacing"]), float(fluid["smoothing_radius"]), float(fluid["rest_density"])
    at_lid = inline = airborne = 0
    bulk = []
    for k, at in enumerate(float(t) for t in args.at.split(",")):
        sim.advance_to(at)
        state = sim.state()
        x, rho = state["x"], state["density"]
        at_lid += int((x[:, -1] > upper[-1] - 3 * spacing).sum())
        n_in, n_air = columns(x, rho < 0.8 * rho0, spacing, h)
        inline, airborne = inline + n_in, airborne + n_air
        bulk.append(streaks(x.astype(np.float64), cfg["domain"]["lower"], upper, h, spacing))
        if args.png and k == 0:
            import imageio.v3 as iio
            from taichi_sph.rendering.software import SoftwareRenderer

            sim.config["render"]["style"] = "particles"
            iio.imwrite(args.png, SoftwareRenderer(sim, 1280, 720).render())
    print(json.dumps({"dt": cfg["simulation"]["dt"], "times": args.at, "at_lid": at_lid,
                      "airborne": airborne, "column_share": round(inline / max(airborne, 1), 3),
                      **{k: round(float(np.mean([b[k] for b in bulk])), 3) for k in bulk[0]}}))


if __name__ == "__main__":
    main()

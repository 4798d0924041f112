"""FLIP's artefacts on the 2D demo, as numbers (issue 21): water held at the lid (it fell in drips, the
spray's one-particle columns), the columns themselves, and the bulk's streaks.

    .venv/bin/python benchmarks/artefacts.py [--config configs/dam_break_2d.toml]
                                             [--at 0.9,1.0,...,2.0] [--png FILE] [--set KEY=VALUE ...]

Runs the scene through the times `--at` and measures its particles at each:
- at the lid: particles within 3Δx of the domain's upper wall (summed over the times);
- columns: of the airborne particles (SPH density under 0.8 ρ0: spray and thin sheets, not the
  body), the share with another airborne particle straight above or below it, within 0.2 Δx sideways
  and h up or down (over all the times);
- streaks: the coefficient of variation (standard deviation over mean) of the particle count per
  interior cell of a grid h wide (a cell whose 2·dim neighbours hold fluid too), where a fluid spread
  evenly at ρ0 holds (h/Δx)^dim each; lines with gaps between them raise it (the mean over the times).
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


def streaks(x: np.ndarray, lower, upper, h: float) -> float:
    """The coefficient of variation of the particles per interior cell (cells h wide)."""
    res = [max(1, int(round((b - a) / h))) for a, b in zip(lower, upper)]
    cell = np.clip(((x - np.asarray(lower)) / ((np.asarray(upper) - np.asarray(lower)) / res)).astype(int),
                   0, np.asarray(res) - 1)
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
    c = counts[inner]
    return float(c.std() / c.mean())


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
    cv = []
    for k, at in enumerate(float(t) for t in args.at.split(",")):
        sim.advance_to(at)
        state = sim.state()
        x, rho = state["x"], state["density"]
        at_lid += int((x[:, -1] > upper[-1] - 3 * spacing).sum())
        n_in, n_air = columns(x, rho < 0.8 * rho0, spacing, h)
        inline, airborne = inline + n_in, airborne + n_air
        cv.append(streaks(x, cfg["domain"]["lower"], upper, h))
        if args.png and k == 0:
            import imageio.v3 as iio
            from taichi_sph.rendering.software import SoftwareRenderer

            sim.config["render"]["style"] = "particles"
            iio.imwrite(args.png, SoftwareRenderer(sim, 1280, 720).render())
    print(json.dumps({"dt": cfg["simulation"]["dt"], "times": args.at, "at_lid": at_lid,
                      "airborne": airborne, "column_share": round(inline / max(airborne, 1), 3),
                      "cell_count_cv": round(float(np.mean(cv)), 3)}))


if __name__ == "__main__":
    main()

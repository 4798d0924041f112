"""What one neighbour pass of each solver costs per particle, all solvers on one scene in one process.

    .venv/bin/python benchmarks/passes.py [CONFIG] [--reps 8] [--calls 20] [--set KEY=VALUE ...]

Each solver is built on CONFIG (default configs/dam_break_2d.toml) with `simulation.solver` set to it,
so all start from the same particles; every pass (one Grid.for_all_neighbors sum and what its `done`
writes) is wrapped in a kernel of its own and timed on that state, in interleaved blocks, best of
--reps. Printed: ns per particle per pass, and its ratios to the mean of muller03's two passes and to
muller03's force pass, measured in the same run (the ratios do not depend on the machine as much).
"""
import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# Each solver's neighbour passes, in the order a step runs them.
PASSES = {
    "muller03": ("densities", "compute_acceleration"),
    "pbf": ("constraints", "corrections", "densities", "vorticity_xsph", "confine"),
    "dfsph": ("compute_density_alpha", "accelerations", "density_rate", "apply_pressure"),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs" / "dam_break_2d.toml"))
    ap.add_argument("--reps", type=int, default=8)
    ap.add_argument("--calls", type=int, default=20)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()

    import taichi as ti

    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    runtime.init("cpu")
    timed = []  # (solver, pass, kernel, particles)
    for solver, names in PASSES.items():
        sim = Scene(load(args.config, args.set + [f"simulation.solver={solver}"]))
        sim.observe()  # the grid built and the densities summed, as a step's passes find them
        for name in names:
            timed.append((solver, name, _kernel(getattr(sim.solver, name)), sim.n))
    for _, _, kernel, _ in timed:
        kernel()  # compiles
    ti.sync()
    best = [float("inf")] * len(timed)
    for _ in range(args.reps):
        for k, (_, _, kernel, n) in enumerate(timed):
            t = time.perf_counter()
            for _ in range(args.calls):
                kernel()
            ti.sync()
            best[k] = min(best[k], (time.perf_counter() - t) / args.calls / n * 1e9)
    ref = sum(b for (s, _, _, _), b in zip(timed, best) if s == "muller03") / len(PASSES["muller03"])
    force = best[1]
    print(f"{' '.join([args.config] + args.set)}: {timed[0][3]:,} particles; ns per particle per pass, and "
          f"the ratios to muller03's mean pass ({ref:.1f} ns) and to its force pass ({force:.1f} ns)")
    print("| solver | pass | ns/particle | / muller03 mean pass | / muller03 force pass |")
    print("| --- | --- | --- | --- | --- |")
    for (solver, name, _, _), b in zip(timed, best):
        print(f"| {solver} | {name} | {b:.1f} | {b / ref:.2f} | {b / force:.2f} |")


def _kernel(func):
    import taichi as ti

    @ti.kernel
    def run():
        func()

    return run


if __name__ == "__main__":
    main()

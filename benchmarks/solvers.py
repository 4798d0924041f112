"""The solvers side by side on the 2D dam break: what a simulated second costs and how well each keeps
the density (issue 6's comparison; the README's "The solvers on the 2D dam break").

    .venv/bin/python benchmarks/solvers.py [--seconds 2] [--boundary reflect|particles] [--arch cpu]

configs/dam_break_2d.toml, dam_break_2d_pbf.toml and dam_break_2d_dfsph.toml are the same scene with
each solver's derived step. Each solver runs in its own process, one after the other: the collapse and
the impact for `--seconds`, frame by frame at 60 frames/s (no rendering). Printed per solver: steps
taken, mean step, wall time per simulated second, and the worst frame's mean and max compression
(stats.csv's density error, docs/cli.md). Particle-steps/s for the same scenes:
`taichi-sph bench CONFIG`.
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"muller03": "dam_break_2d_muller03.toml", "pbf": "dam_break_2d_pbf.toml", "dfsph": "dam_break_2d_dfsph.toml",
           "flip": "dam_break_2d.toml"}
FPS = 60


def measure(solver: str, seconds: float, boundary: str, arch: str) -> dict:
    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    runtime.init(arch)
    cfg = load(str(ROOT / "configs" / CONFIGS[solver]), [f"boundary.method={boundary}"])
    sim = Scene(cfg)
    sim.advance_to(1.0 / FPS)  # compiles every kernel; not timed
    start_steps, start_time = sim.step_count, sim.time
    mean_err = max_err = 0.0
    wall = 0.0
    for k in range(2, int(round(seconds * FPS)) + 1):
        t0 = time.perf_counter()
        sim.advance_to(k / FPS)
        stats = sim.check()  # reads back the state: part of a frame's cost for every solver alike
        wall += time.perf_counter() - t0
        mean_err = max(mean_err, stats["mean_density_error"])
        max_err = max(max_err, stats["max_density_error"])
    steps, simulated = sim.step_count - start_steps, sim.time - start_time
    return {"solver": solver, "particles": sim.n, "steps": steps, "mean_step_ms": 1e3 * simulated / steps,
            "wall_per_simulated_second": wall / simulated, "worst_mean_compression": mean_err,
            "worst_max_compression": max_err, "particle_steps_per_second": sim.n * steps / wall}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--boundary", choices=["reflect", "particles"], default="reflect")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--solvers", default=",".join(CONFIGS))
    ap.add_argument("--one", help=argparse.SUPPRESS)  # internal: measure one solver, print JSON
    args = ap.parse_args()
    if args.one:
        print(json.dumps(measure(args.one, args.seconds, args.boundary, args.arch)))
        return
    print("| solver | particles | steps | mean step | wall s per simulated s | worst frame: mean / max "
          "compression | particle-steps/s (in the run) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for solver in args.solvers.split(","):
        out = subprocess.run([sys.executable, __file__, "--one", solver, "--seconds", str(args.seconds),
                              "--boundary", args.boundary, "--arch", args.arch],
                             capture_output=True, text=True, check=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        print(f"| `{solver}` | {r['particles']:,} | {r['steps']:,} | {r['mean_step_ms']:.3f} ms | "
              f"{r['wall_per_simulated_second']:.1f} | {100 * r['worst_mean_compression']:.2f}% / "
              f"{100 * r['worst_max_compression']:.1f}% | {r['particle_steps_per_second'] / 1e6:.2f} M |",
              flush=True)


if __name__ == "__main__":
    main()

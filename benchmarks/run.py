"""Benchmark table: `taichi-sph bench` over 2D/3D dam breaks from 10k to 1M particles, per solver.

    .venv/bin/python benchmarks/run.py [--quick] [--solvers muller03,...] [--arch cpu] [--out benchmarks/results]

Each case runs in its own process (a fresh Taichi, JIT and warm-up excluded by `bench`). Writes
`results.md` (the table the README shows), `results.json` and, when matplotlib is installed,
`results.png` (particle-steps/s against N). Memory per particle: the bytes of the scene's Taichi fields
(exact), and the slope of the process's peak resident memory between the two largest cases (the
fixed cost of Python, LLVM and Taichi cancels out; NumPy copies made at start-up remain).
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# The dam-break geometries of issue 5: 2D block 0.5 x 1.0 m in a 3.22 x 1.8 m tank; 3D block
# 0.6 x 0.8 x 0.5 m in a 2 x 1.2 x 0.8 m box. The spacing sets N; h = 2 spacing.
GEOMETRY = {
    2: {"domain": [3.22, 1.8], "block": [0.5, 1.0]},
    3: {"domain": [2.0, 1.2, 0.8], "block": [0.6, 0.8, 0.5]},
}
SIZES = {2: [10_000, 20_000, 100_000, 300_000, 1_000_000], 3: [10_000, 30_000, 100_000, 300_000, 1_000_000]}
QUICK = {2: [10_000, 20_000, 100_000], 3: [10_000, 30_000, 100_000]}


def spacing_for(dim: int, n: int) -> float:
    volume = 1.0
    for w in GEOMETRY[dim]["block"]:
        volume *= w
    return (volume / n) ** (1.0 / dim)


def case_args(dim: int, n: int, solver: str) -> list[str]:
    g = GEOMETRY[dim]
    dx = spacing_for(dim, n)
    fmt = lambda v: "[" + ", ".join(f"{a:g}" for a in v) + "]"  # noqa: E731
    sets = {
        "simulation.dim": dim,
        "simulation.solver": f'"{solver}"',
        "simulation.gravity": fmt([0.0, -9.81, 0.0][:dim]),
        "fluid.spacing": f"{dx:.6g}",
        "fluid.smoothing_radius": f"{2 * dx:.6g}",
        "domain.lower": fmt([0.0] * dim),
        "domain.upper": fmt(g["domain"]),
        "block.0.lower": fmt([0.0] * dim),
        "block.0.upper": fmt(g["block"]),
    }
    return [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]


def run_case(dim, n, solver, arch, steps):
    cmd = [sys.executable, "-m", "taichi_sph", "bench", str(ROOT / "benchmarks" / f"dam_break_{dim}d.toml"),
           "--json", "--steps", str(steps), "--repeat", str(REPEAT), "--arch", arch,
           *case_args(dim, n, solver)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if out.returncode:
        return {"dim": dim, "target_particles": n, "solver": solver, "error": out.stderr.strip()[-300:]}
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["target_particles"] = n
    return result


# Every case times the same steps of the collapse (steps 20-60, then 60-100, ...: the best of REPEAT
# blocks), so that every size is measured in the same state of the flow: the cost per step depends
# on it (a settled lattice is cheaper than the disordered flow after impact).
STEPS, REPEAT = 40, 3


def steps_for(n: int) -> int:
    return STEPS


def memory_per_particle(results, dim):
    """(Taichi field bytes, peak-RSS slope) per particle at the largest case of a dimension."""
    ok = sorted((r for r in results if r.get("dim") == dim and "error" not in r), key=lambda r: r["particles"])
    if len(ok) < 2:
        return None
    a, b = ok[-2], ok[-1]
    return b["field_bytes_per_particle"], (b["peak_rss_bytes"] - a["peak_rss_bytes"]) / (b["particles"] - a["particles"])


def markdown(results, arch) -> str:
    lines = ["| dim | solver | particles | steps | particle-steps/s | cost per particle-step | arch |",
             "| --- | --- | ---: | ---: | ---: | ---: | --- |"]
    for r in results:
        if "error" in r:
            lines.append(f"| {r['dim']}D | {r['solver']} | ~{r['target_particles']:,} | | failed: {r['error']} | | {arch} |")
            continue
        lines.append(f"| {r['dim']}D | {r['solver']} | {r['particles']:,} | {r['steps']} | "
                     f"{r['particle_steps_per_second']:.3g} | {1e9 / r['particle_steps_per_second']:.0f} ns | {r['arch']} |")
    for dim in (2, 3):
        m = memory_per_particle(results, dim)
        if m is not None:
            lines.append(f"\nMemory, {dim}D: {m[0]:.0f} bytes per particle in Taichi fields (summed over the "
                         f"scene's fields, grid cells included); the process's peak RSS grows by {m[1]:.0f} "
                         f"bytes per particle between the two largest cases (host copies at start-up included).")
    return "\n".join(lines) + "\n"


def plot(results, path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install matplotlib)", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for dim in (2, 3):
        for solver in sorted({r["solver"] for r in results}):
            pts = sorted((r["particles"], r["particle_steps_per_second"]) for r in results
                         if r.get("dim") == dim and r["solver"] == solver and "error" not in r)
            if pts:
                ax.plot(*zip(*pts), marker="o", label=f"{dim}D {solver}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("particles")
    ax.set_ylabel("particle-steps per second")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="only up to 100k particles")
    ap.add_argument("--solvers", default="muller03")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    sizes = QUICK if args.quick else SIZES
    results = []
    for dim in (int(d) for d in args.dims.split(",")):
        for solver in args.solvers.split(","):
            for n in sizes[dim]:
                r = run_case(dim, n, solver, args.arch, steps_for(n))
                results.append(r)
                print(json.dumps(r), flush=True)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    table = markdown(results, args.arch)
    with open(os.path.join(args.out, "results.md"), "w") as f:
        f.write(table)
    plot(results, os.path.join(args.out, "results.png"))
    print(table)


if __name__ == "__main__":
    main()

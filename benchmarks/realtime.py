"""Real time per solver: simulated seconds per wall second on the dam breaks, with the ratio to muller03.

    .venv/bin/python benchmarks/realtime.py [--rows 2d-10k,3d-30k] [--walls reflect,particles]
        [--solvers muller03,pbf,dfsph,flip] [--span 0.0333] [--reps 3] [--out benchmarks/results]

A row is a scene (configs/dam_break_2d.toml at 10k and 30k particles, configs/dam_break_3d.toml at
30k and 100k) with one wall model. All solvers of a row run in one process, one Taichi runtime: each
is built with its own derived step and compiled (a few steps, not timed), then each advances `span`
simulated seconds in turn, `reps` rounds interleaved, and the fastest round counts. On a shared
machine separate processes differ by more than the effects measured; interleaved rounds in one
process see the same load, so the ratio to muller03 holds from machine to machine.

The timed span starts at the beginning of the collapse; dfsph's step (CFL) shrinks as the flow
speeds up, so its later figure is lower. Writes realtime.md (the README's table), realtime.json and,
with matplotlib, realtime.png.
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROWS = {  # name: (config, --set overrides)
    "2d-10k": ("configs/dam_break_2d.toml", []),
    "2d-30k": ("configs/dam_break_2d.toml", ["fluid.spacing=0.0049"]),
    "3d-30k": ("configs/dam_break_3d.toml", []),
    "3d-100k": ("configs/dam_break_3d.toml", ["fluid.spacing=0.01339", "fluid.smoothing_radius=0.02678"]),
}
SOLVERS = ("muller03", "pbf", "dfsph", "flip")


def measure_row(row: str, walls: str, solvers, span: float, reps: int) -> list[dict]:
    import taichi as ti

    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    runtime.init("cpu")
    path, sets = ROWS[row]
    sims = {}
    for solver in solvers:
        sim = Scene(load(str(ROOT / path), [*sets, f'simulation.solver="{solver}"',
                                                 f'boundary.method="{walls}"']))
        sim.advance(3)  # compiles every kernel of a step
        ti.sync()
        sims[solver] = sim
    best = {s: float("inf") for s in solvers}
    for _ in range(reps):
        for solver, sim in sims.items():
            t0, start = sim.time, time.perf_counter()
            sim.advance_to(t0 + span)
            ti.sync()
            best[solver] = min(best[solver], (time.perf_counter() - start) / (sim.time - t0))
    out = []
    for solver, sim in sims.items():
        sim.check()
        rate = 1.0 / best[solver]
        out.append({"row": row, "walls": walls, "solver": solver, "particles": sim.n, "dim": sim.dim,
                    "dt": sim.config["simulation"]["dt"], "sim_seconds_per_wall_second": rate})
    ref = next((r["sim_seconds_per_wall_second"] for r in out if r["solver"] == "muller03"), None)
    for r in out:
        r["ratio_to_muller03"] = r["sim_seconds_per_wall_second"] / ref if ref else None
    return out


def table(results: list[dict]) -> str:
    lines = ["| scene | walls | particles | solver | step | simulated s per wall s | × muller03 |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        ratio = f"{r['ratio_to_muller03']:.1f}×" if r["ratio_to_muller03"] else "—"
        lines.append(f"| {r['row']} | {r['walls']} | {r['particles']:,} | `{r['solver']}` | "
                     f"{1e3 * r['dt']:.3g} ms | {r['sim_seconds_per_wall_second']:.3g} | {ratio} |")
    return "\n".join(lines)


def plot(results: list[dict], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    groups = sorted({(r["row"], r["walls"]) for r in results}, key=lambda g: (list(ROWS).index(g[0]), g[1]))
    solvers = [s for s in SOLVERS if any(r["solver"] == s for r in results)]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    width = 0.8 / len(solvers)
    for k, solver in enumerate(solvers):
        xs, ys = [], []
        for g, (row, walls) in enumerate(groups):
            for r in results:
                if (r["row"], r["walls"], r["solver"]) == (row, walls, solver):
                    xs.append(g + (k - (len(solvers) - 1) / 2) * width)
                    ys.append(r["sim_seconds_per_wall_second"])
        ax.bar(xs, ys, width, label=solver)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xticks(range(len(groups)), [f"{row}\n{walls}" for row, walls in groups])
    ax.set_ylabel("simulated s per wall s (1 = real time)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--walls", default="reflect,particles")
    ap.add_argument("--solvers", default=",".join(SOLVERS))
    ap.add_argument("--span", type=float, default=1 / 30)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--one", nargs=2, help=argparse.SUPPRESS)  # internal: ROW WALLS in this process
    args = ap.parse_args()
    solvers = args.solvers.split(",")
    if args.one:
        print(json.dumps(measure_row(*args.one, solvers, args.span, args.reps)))
        return
    results = []
    for row in args.rows.split(","):
        for walls in args.walls.split(","):
            cmd = [sys.executable, __file__, "--one", row, walls, "--solvers", args.solvers,
                   "--span", str(args.span), "--reps", str(args.reps)]
            out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            if out.returncode:
                print(f"{row} {walls}: failed\n{out.stderr[-2000:]}", file=sys.stderr)
                continue
            rows = json.loads(out.stdout.strip().splitlines()[-1])
            results += rows
            for r in rows:
                print(f"{row:8s} {walls:9s} {r['solver']:8s} {r['particles']:>8,}  "
                      f"{r['sim_seconds_per_wall_second']:.3g}x real time"
                      + (f"  ({r['ratio_to_muller03']:.1f}x muller03)" if r["ratio_to_muller03"] else ""),
                      flush=True)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "realtime.json").write_text(json.dumps(results, indent=1))
    (out_dir / "realtime.md").write_text(table(results) + "\n")
    plot(results, out_dir / "realtime.png")
    print(table(results))


if __name__ == "__main__":
    main()

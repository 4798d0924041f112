"""flip beside Ten Minute Physics' FLIP (one thread of JavaScript in Node) on the same dam break.

    .venv/bin/python benchmarks/flip_peer.py --peer PATH/18-flip.html [--reps 3] [--threads N]

The peer is matthias-research/pages, tenMinutePhysics/18-flip.html (a public repository: bring your own
copy; nothing of it is in this one). benchmarks/peer/flip_peer.mjs runs its FlipFluid class headless in
Node with the settings of its own demo (dt 1/60 s, 50 pressure and 2 separation iterations).

The scene: a 0.5 × 1.0 m column in a 2.5 × 1.2 m tank, about 10,000 particles in each (flip: Δx =
7.07 mm on a square lattice, cells 2Δx; the peer: cells of 12.5 mm, particles of radius 0.3 cells on
its hexagonal lattice). Timed: t = 0.25 to 1.25 s (the collapse and the run-up; start-up and
compiling excluded), `reps` rounds, flip and the peer alternating in one run, the fastest round of each
counts. The figure is simulated seconds per wall second; the ratio flip / peer is what holds from
machine to machine. Without Node or the peer's file only flip's row is printed.
"""
import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TANK, COLUMN, SPAN = (2.5, 1.2), (0.5, 1.0), (0.25, 1.25)
SPACING, PEER_CELL = 0.00707, 0.0125


def scene(solver: str = "flip") -> dict:
    return {"simulation": {"dim": 2, "solver": solver, "duration": SPAN[1]},
            "fluid": {"spacing": SPACING},
            "domain": {"lower": [0.0, 0.0], "upper": list(TANK)},
            "block": [{"lower": [0.0, 0.0], "upper": list(COLUMN)}],
            "output": {"video": False}}


def time_flip(sim) -> float:
    import taichi as ti

    sim.reset()
    sim.advance_to(SPAN[0])
    ti.sync()
    t0, start = sim.time, time.perf_counter()
    sim.advance_to(SPAN[1])
    ti.sync()
    return (sim.time - t0) / (time.perf_counter() - start)


def time_peer(node: str, peer: str) -> dict:
    cmd = [node, str(ROOT / "benchmarks" / "peer" / "flip_peer.mjs"), peer, *map(str, TANK), *map(str, COLUMN),
           str(PEER_CELL), *map(str, SPAN)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--peer", help="a copy of tenMinutePhysics/18-flip.html")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="Taichi's CPU threads (0: Taichi's default)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "flip_peer.json"))
    args = ap.parse_args()
    node = shutil.which("node")
    if args.peer and not (node and Path(args.peer).is_file()):
        sys.exit(f"error: --peer needs Node on the PATH and the file {args.peer}")
    from taichi_sph import runtime
    from taichi_sph.config import resolve
    from taichi_sph.simulation import Scene

    runtime.init("cpu", threads=args.threads or None)
    sim = Scene(resolve(scene(), source="benchmarks/flip_peer.py"))
    sim.advance(3)  # compiles
    best = {"flip": 0.0, "peer": 0.0}
    peer_info = {}
    for _ in range(args.reps):
        best["flip"] = max(best["flip"], time_flip(sim))
        if args.peer:
            peer_info = time_peer(node, args.peer)
            best["peer"] = max(best["peer"], peer_info["sim_seconds_per_wall_second"])
    rows = [{"solver": "flip (taichi-sph)", "particles": sim.n, "dt": sim.config["simulation"]["dt"],
             "threads": args.threads or "default", "sim_seconds_per_wall_second": best["flip"]}]
    if args.peer:
        rows.append({"solver": "Ten Minute Physics FLIP (Node, 1 thread)", "particles": peer_info["particles"],
                     "dt": peer_info["dt"], "threads": 1, "sim_seconds_per_wall_second": best["peer"]})
    print("| solver | particles | step | simulated s per wall s | × peer |\n| --- | --- | --- | --- | --- |")
    for r in rows:
        ratio = f"{r['sim_seconds_per_wall_second'] / best['peer']:.2f}×" if best["peer"] else "—"
        print(f"| {r['solver']} | {r['particles']:,} | {1e3 * r['dt']:.3g} ms | "
              f"{r['sim_seconds_per_wall_second']:.3g} | {ratio} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()

"""Taichi's CPU workers held to a core each, or left to the scheduler, on one scene.

    .venv/bin/python benchmarks/threads.py [CONFIG] [--rounds 4] [--steps 40] [--set KEY=VALUE ...]

runtime.init holds each of Taichi's CPU worker threads to a core of its own (runtime.pin_workers;
TAICHI_SPH_PIN_THREADS=0 leaves them to the scheduler). A process's workers keep the cores they were
given for a while after they are unpinned, so the two ways run in processes of their own, alternating
(`rounds` each, the order swapped every other round). Each process steps the scene (default
configs/dam_break_2d.toml) 60 steps untimed, then 5 blocks of --steps; its fastest block counts.
Printed: the median over the rounds of milliseconds a step and of cores used (CPU over wall time),
either way, and their ratio.
"""
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def child(args):
    import taichi as ti

    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    runtime.init("cpu")
    sim = Scene(load(args.config, args.set))
    sim.advance(60)
    ti.sync()
    best = None
    for _ in range(5):
        r0, t = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        sim.advance(args.steps)
        ti.sync()
        wall, r1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF)
        cores = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) / wall
        if best is None or wall < best[0]:
            best = (wall, cores)
    print(json.dumps({"ms": 1e3 * best[0] / args.steps, "cores": best[1], "n": sim.n,
                      "solver": sim.config["simulation"]["solver"]}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs" / "dam_break_2d.toml"))
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        return child(args)
    from taichi_sph.runtime import PIN_ENV

    cmd = [sys.executable, __file__, args.config, "--child", "--steps", str(args.steps)]
    cmd += [a for s in args.set for a in ("--set", s)]
    got = {"1": [], "0": []}
    for r in range(args.rounds):
        for pin in ("1", "0") if r % 2 == 0 else ("0", "1"):
            out = subprocess.run(cmd, capture_output=True, text=True, check=True,
                                 env={**os.environ, PIN_ENV: pin})
            got[pin].append(json.loads(out.stdout.strip().splitlines()[-1]))
    info = got["1"][0]
    print(f"{info['solver']}, {info['n']:,} particles, {args.rounds} processes each way, "
          f"fastest of 5 blocks of {args.steps} steps in each:")
    ms = {}
    for pin, name in (("1", "pinned  "), ("0", "unpinned")):
        ms[pin] = statistics.median(g["ms"] for g in got[pin])
        runs = ", ".join(f"{g['ms']:.3f}" for g in got[pin])
        print(f"  {name} {ms[pin]:.3f} ms a step (median of {runs}), "
              f"{statistics.median(g['cores'] for g in got[pin]):.2f} cores")
    print(f"  pinned is {ms['0'] / ms['1']:.2f}x as fast")


if __name__ == "__main__":
    main()

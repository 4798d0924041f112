"""Taichi's CPU workers held to a core each, or left to the scheduler: one scene, one process.

    .venv/bin/python benchmarks/threads.py [CONFIG] [--blocks 8] [--steps 30] [--set KEY=VALUE ...]

runtime.init holds each of Taichi's CPU worker threads to a core of its own (runtime.pin_workers).
Here the scene (default configs/dam_break_2d.toml) steps in blocks of --steps, its workers pinned
and unpinned by turns (the order swapped every other block), after 60 steps not timed. Printed: the
median milliseconds a step either way, their ratio, and how many cores the process used (its CPU
time over the wall time) either way.
"""
import argparse
import os
import resource
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs" / "dam_break_2d.toml"))
    ap.add_argument("--blocks", type=int, default=8)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()

    import taichi as ti

    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.simulation import Scene

    runtime.init("cpu")
    workers = runtime.pin_workers(os.cpu_count() or 1)
    if len(workers) < 2:
        sys.exit("error: needs Linux and two or more cores (no workers to pin here)")
    cpus = sorted(os.sched_getaffinity(0))
    sim = Scene(load(args.config, args.set))
    sim.advance(60)
    ti.sync()
    ms, cores = {True: [], False: []}, {True: [], False: []}
    for b in range(args.blocks):
        for pinned in (True, False) if b % 2 == 0 else (False, True):
            for k, tid in enumerate(workers):
                os.sched_setaffinity(tid, {cpus[k % len(cpus)]} if pinned else set(cpus))
            t, c = time.perf_counter(), cpu_seconds()
            sim.advance(args.steps)
            ti.sync()
            wall = time.perf_counter() - t
            ms[pinned].append(1e3 * wall / args.steps)
            cores[pinned].append((cpu_seconds() - c) / wall)
    a, b = statistics.median(ms[True]), statistics.median(ms[False])
    print(f"{sim.config['simulation']['solver']}, {sim.n:,} particles, {len(workers)} workers, "
          f"median of {args.blocks} blocks of {args.steps} steps:")
    print(f"  pinned   {a:.3f} ms a step, {statistics.median(cores[True]):.2f} cores")
    print(f"  unpinned {b:.3f} ms a step, {statistics.median(cores[False]):.2f} cores")
    print(f"  pinned is {b / a:.2f}x as fast")


if __name__ == "__main__":
    main()

"""Today's solvers against the reference revision, every solver in 2D and 3D, in one process.

    .venv/bin/python benchmarks/regression.py [--reference REV] [--solvers muller03,pbf,dfsph,flip]
                                              [--dims 2,3] [--reps 6] [--cpu-time]

The reference is benchmarks/REFERENCE: a tag name and the commit it names (a clone may not carry
tags, so the hash is what is used when the tag is missing). Per solver and dimension, the reference's
package (git archive, benchmarks/ab.py) and this checkout's build the same scene (configs/dam_break_2d.toml
at 10k particles, configs/dam_break_3d.toml at 30k, with simulation.solver set), step past the start,
and are timed in interleaved blocks, best of --reps. Printed: particle-steps/s of both and today's ratio
to the reference. Run it before a change to a solver, the grid or a kernel lands: a ratio under 0.95
(more than 5% lost) is explained or fixed first (README, Performance). --cpu-time times the process's
CPU time instead of the wall clock, for a loaded machine (with TI_CPU_MAX_NUM_THREADS=1).
"""
import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import ab  # noqa: E402

SCENES = {2: ROOT / "configs" / "dam_break_2d.toml", 3: ROOT / "configs" / "dam_break_3d.toml"}
# Steps per timed block and before timing, per solver: blocks of 50-860 ms each (a step on the 2-core
# EPYC, 2D / 3D: muller03 1 / 11 ms, pbf 10 / 144, dfsph 11 / 124, flip 2.4 / 14; flip's blocks of 3
# steps, 7 ms in 2D, read 1.57-1.63x in two runs); the warm-up covers the first steps of the collapse.
BLOCK = {"muller03": 50, "pbf": 6, "dfsph": 6, "flip": 20}
WARM = {"muller03": 100, "pbf": 15, "dfsph": 15, "flip": 20}


def reference() -> tuple[str, str]:
    """(tag, hash) from benchmarks/REFERENCE."""
    tag, commit = (ROOT / "benchmarks" / "REFERENCE").read_text().split()[:2]
    return tag, commit


def revision(name: str) -> str:
    """The tag if this clone has it (checked to name the recorded hash), else the recorded hash."""
    tag, commit = reference()
    if name not in (tag, commit):
        return name
    found = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", "-q", f"{tag}^{{commit}}"],
                           capture_output=True, text=True).stdout.strip()
    if found and not found.startswith(commit):
        sys.exit(f"error: tag {tag} names {found[:10]}, benchmarks/REFERENCE says {commit}")
    return found or commit


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reference", default=reference()[0], help="a revision (default: benchmarks/REFERENCE)")
    ap.add_argument("--solvers", default="muller03,pbf,dfsph,flip")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--cpu-time", action="store_true")
    args = ap.parse_args()
    rev = revision(args.reference)
    names = ab.load_packages([f"rev:{rev}", str(ROOT)])
    ab.init_taichi()
    clock = time.process_time if args.cpu_time else time.perf_counter
    print(f"reference {args.reference} ({rev[:10]}) against this checkout, best of {args.reps} interleaved blocks")
    print("| dim | solver | particles | reference particle-steps/s | today | today / reference |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for dim in map(int, args.dims.split(",")):
        for solver in args.solvers.split(","):
            sets = [f'simulation.solver="{solver}"']
            sims = [ab.build(name, str(SCENES[dim]), sets, WARM[solver]) for name in names]
            rates, _ = ab.interleave(sims, BLOCK[solver], args.reps, clock)
            print(f"| {dim}D | {solver} | {sims[1].n:,} | {rates[0]:.3g} | {rates[1]:.3g} | "
                  f"{rates[1] / rates[0]:.3f} |", flush=True)


if __name__ == "__main__":
    main()

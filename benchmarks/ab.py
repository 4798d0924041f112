"""A/B of checkouts in one process: each one's package is copied under its own name, all simulations
run in one Taichi runtime and are timed in interleaved blocks, best of REPS: particle-steps per
second, and simulated seconds per wall second (the two differ where a solver chooses its step).

    python benchmarks/ab.py REPO_A REPO_B [REPO_C ...] CONFIG WARMUP BLOCK REPS [--set KEY=VALUE ...] [--cpu-time]

On a shared machine, separate processes (even alternating) differ by more than most effects worth
measuring; blocks interleaved in one process see the same load. Ratios are to REPO_A.
    e.g. git worktree add /tmp/base HEAD~1; python benchmarks/ab.py /tmp/base . configs/dam_break_3d.toml 500 50 10
A checkout may be a revision (`rev:HASH`, `rev:TAG`): its package is taken from git (git archive),
without a worktree. benchmarks/regression.py runs every solver against the reference revision.
"""
import importlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def package_of(checkout: str, dest: str) -> None:
    """Copy the taichi_sph package of a checkout folder, or of `rev:REVISION` of this repository, to dest."""
    if checkout.startswith("rev:"):
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", checkout[4:], "taichi_sph"],
                             check=True, capture_output=True).stdout
        tmp = tempfile.mkdtemp()
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
        shutil.move(os.path.join(tmp, "taichi_sph"), dest)
    else:
        shutil.copytree(os.path.join(checkout, "taichi_sph"), dest)


# Until 35c183e (issue 22) solvers/spec.py imported each solver class by the absolute name taichi_sph.solvers.X,
# so every copy ran the installed package's solvers: comparisons of revisions from d414e8a on timed one
# solver code on two grids. A copy's import is made its own.
_ABSOLUTE = 'importlib.import_module(f"taichi_sph.solvers.{self.name}")'
_RELATIVE = 'importlib.import_module(f".{self.name}", __package__)'


def load_packages(checkouts) -> list[str]:
    """Import names (sph_0, sph_1, ...) of the checkouts' packages, each a copy of its own."""
    tmp = tempfile.mkdtemp()
    names = []
    for k, checkout in enumerate(checkouts):
        names.append(f"sph_{k}")
        package_of(checkout, os.path.join(tmp, names[-1]))
        spec = Path(tmp, names[-1], "solvers", "spec.py")
        if spec.exists():
            spec.write_text(spec.read_text().replace(_ABSOLUTE, _RELATIVE))
    sys.path.insert(0, tmp)
    return names


def build(name: str, cfg_path: str, sets, warm: int):
    """The scene of cfg_path in package `name`, stepped `warm` steps (compiled, not timed)."""
    import taichi as ti

    config = importlib.import_module(f"{name}.config")
    simulation = importlib.import_module(f"{name}.simulation")
    scene = getattr(simulation, "Scene", None) or simulation.Simulation  # the name before issue 22
    sim = scene(config.load(cfg_path, list(sets)))
    sim.advance(warm)
    ti.sync()
    return sim


def interleave(sims, block: int, reps: int, clock=time.perf_counter):
    """Best block of each sim over `reps` interleaved rounds: (particle-steps/s, simulated s per wall s).

    clock: wall time, or the process's CPU time (time.process_time), which on a loaded machine leaves
    out the time the process waited for a core; with one Taichi thread (TI_CPU_MAX_NUM_THREADS=1) it
    is the work itself."""
    import taichi as ti

    best, real = [1e9] * len(sims), [0.0] * len(sims)
    for _ in range(reps):
        for k, sim in enumerate(sims):
            t, t_sim = clock(), sim.time
            sim.advance(block)
            ti.sync()
            wall = clock() - t
            best[k] = min(best[k], wall)
            real[k] = max(real[k], (sim.time - t_sim) / wall)
    return [s.n * block / b for s, b in zip(sims, best)], real


def init_taichi():
    """Taichi as this checkout's runtime starts it (its CPU workers held to cores: runtime.py)."""
    sys.path.insert(0, str(ROOT))
    from taichi_sph import runtime

    runtime.init("cpu")


def split_sets(argv):
    """(positional arguments, the values of --set KEY=VALUE and --set=KEY=VALUE)."""
    pos, sets, it = [], [], iter(argv)
    for a in it:
        if a == "--set":
            sets.append(next(it))
        elif a.startswith("--set="):
            sets.append(a.split("=", 1)[1])
        else:
            pos.append(a)
    return pos, sets


def main(argv):
    cpu_time = "--cpu-time" in argv
    pos, sets = split_sets([a for a in argv if a != "--cpu-time"])
    *checkouts, cfg_path, warm, block, reps = pos
    warm, block, reps = int(warm), int(block), int(reps)
    names = load_packages(checkouts)
    init_taichi()
    sims = [build(name, cfg_path, sets, warm) for name in names]
    rates, real = interleave(sims, block, reps, time.process_time if cpu_time else time.perf_counter)
    labels = "ABCDEFGHIJ"
    print("particle-steps/s: " + "  ".join(f"{labels[k]} {r:.3g}" for k, r in enumerate(rates)) + "  "
          + "  ".join(f"{labels[k]}/A {r / rates[0]:.3f}" for k, r in enumerate(rates) if k))
    print("simulated s per wall s: " + "  ".join(f"{labels[k]} {r:.4f}" for k, r in enumerate(real)) + "  "
          + "  ".join(f"{labels[k]}/A {r / real[0]:.3f}" for k, r in enumerate(real) if k))


if __name__ == "__main__":
    main(sys.argv[1:])

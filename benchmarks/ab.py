"""A/B of two checkouts in one process: each one's package is copied under its own name, both
simulations run in one Taichi runtime and are timed in interleaved blocks, best of REPS: particle-steps
per second, and simulated seconds per wall second (the two differ where a solver chooses its step).

    python benchmarks/ab.py REPO_A REPO_B CONFIG WARMUP BLOCK REPS [--set KEY=VALUE ...]

On a shared machine, separate processes (even alternating) differ by more than most effects worth
measuring; blocks interleaved in one process see the same load.
    e.g. git worktree add /tmp/base HEAD~1; python benchmarks/ab.py /tmp/base . configs/dam_break_3d.toml 500 50 10
"""
import importlib
import os
import shutil
import sys
import tempfile
import time

a_repo, b_repo, cfg_path = sys.argv[1:4]
warm, block, reps = map(int, sys.argv[4:7])
sets = [s.split("=", 1)[1] if s.startswith("--set=") else s for s in sys.argv[7:] if s != "--set"]
tmp = tempfile.mkdtemp()
for name, repo in (("sph_a", a_repo), ("sph_b", b_repo)):
    shutil.copytree(os.path.join(repo, "taichi_sph"), os.path.join(tmp, name))
sys.path.insert(0, tmp)
import taichi as ti  # noqa: E402

ti.init(arch=ti.cpu, log_level=ti.ERROR)
sims = []
for name in ("sph_a", "sph_b"):
    config = importlib.import_module(f"{name}.config")
    simulation = importlib.import_module(f"{name}.simulation")
    sim = simulation.Simulation(config.load(cfg_path, sets))
    sim.advance(warm); ti.sync()
    sims.append(sim)
best, real = [1e9, 1e9], [0.0, 0.0]  # best block; best simulated seconds per wall second
for _ in range(reps):
    for k, sim in enumerate(sims):
        t, t_sim = time.perf_counter(), sim.time
        sim.advance(block); ti.sync()
        wall = time.perf_counter() - t
        best[k] = min(best[k], wall)
        real[k] = max(real[k], (sim.time - t_sim) / wall)
rates = [s.n * block / b for s, b in zip(sims, best)]
print(f"particle-steps/s: A {rates[0]:.3g}  B {rates[1]:.3g}  B/A {rates[1] / rates[0]:.3f}")
print(f"simulated s per wall s: A {real[0]:.4f}  B {real[1]:.4f}  B/A {real[1] / real[0]:.3f}")

"""`taichi-sph bench`: solver steps per second, JIT and warm-up excluded, rendering off."""
import json
import sys
import time

from . import runtime


def bench(cfg, arch: str, steps: int, warmup: int, as_json: bool, profile: bool = False) -> int:
    import taichi as ti

    actual = runtime.init(arch)
    if profile:
        ti.lang.impl.current_cfg().kernel_profiler = True
    from .simulation import Simulation

    sim = Simulation(cfg)
    sim.advance(warmup)  # compiles every kernel the step uses
    sim.check()
    ti.sync()
    if profile:
        ti.profiler.clear_kernel_profiler_info()
    start = time.perf_counter()
    sim.advance(steps)
    ti.sync()
    wall = time.perf_counter() - start
    sim.check()
    result = {
        "particles": sim.n,
        "steps": steps,
        "wall_seconds": wall,
        "particle_steps_per_second": sim.n * steps / wall,
        "steps_per_second": steps / wall,
        "dim": cfg.dim,
        "solver": cfg["simulation"]["solver"],
        "arch": actual,
        "config": cfg.source,
        "dt": cfg["simulation"]["dt"],
    }
    if as_json:
        print(json.dumps(result))
    else:
        print(f"{result['solver']} {result['dim']}D on {actual}: {sim.n:,} particles, {steps} steps in "
              f"{wall:.3f} s: {result['particle_steps_per_second']:.4g} particle-steps/s "
              f"({result['steps_per_second']:.1f} steps/s)")
    if profile:
        ti.profiler.print_kernel_profiler_info("trace")
        sys.stdout.flush()
    return 0

"""`taichi-sph bench`: solver steps per second, JIT and warm-up excluded, rendering off."""
import json
import sys
import time

from . import runtime


def peak_rss_bytes() -> int:
    """The process's peak resident memory (Linux), 0 where unknown: for bytes-per-particle slopes."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def bench(cfg, arch: str, steps: int, warmup: int, as_json: bool, profile: bool = False,
          repeat: int = 1) -> int:
    """Time `steps` steps after `warmup`; with `repeat` > 1, that many blocks of `steps` one after
    another, reporting the fastest (on a shared machine the fastest block is the least disturbed)."""
    import taichi as ti

    actual = runtime.init(arch, kernel_profiler=profile)
    from .simulation import Scene

    sim = Scene(cfg)
    sim.advance(warmup)  # compiles every kernel the step uses
    sim.check()
    ti.sync()
    if profile:
        ti.profiler.clear_kernel_profiler_info()
    walls, spans = [], []
    for _ in range(repeat):
        start, t0 = time.perf_counter(), sim.time
        sim.advance(steps)
        ti.sync()
        walls.append(time.perf_counter() - start)
        spans.append(sim.time - t0)  # an adaptive solver's blocks cover different times
    best = min(range(repeat), key=lambda k: walls[k])
    wall = walls[best]
    sim.check()
    result = {
        "particles": sim.n,
        "steps": steps,
        "wall_seconds": wall,
        "particle_steps_per_second": sim.n * steps / wall,
        "steps_per_second": steps / wall,
        "sim_seconds_per_wall_second": spans[best] / wall,
        "repeat": repeat,
        "block_rates": [sim.n * steps / w for w in walls],
        "dim": cfg.dim,
        "solver": cfg["simulation"]["solver"],
        "arch": actual,
        "config": cfg.source,
        "dt": cfg["simulation"]["dt"],
        "peak_rss_bytes": peak_rss_bytes(),
        "field_bytes": sim.field_bytes(),
        "field_bytes_per_particle": sim.field_bytes() / sim.n,
    }
    if as_json:
        print(json.dumps(result))
    else:
        print(f"{result['solver']} {result['dim']}D on {actual}: {sim.n:,} particles, {steps} steps in "
              f"{wall:.3f} s: {result['particle_steps_per_second']:.4g} particle-steps/s "
              f"({result['steps_per_second']:.1f} steps/s), {result['sim_seconds_per_wall_second']:.3g}x real time")
    if profile:
        # One line per offloaded task of the step kernel (grid rebuild, density, forces, ...).
        ti.profiler.print_kernel_profiler_info("count")
        sys.stdout.flush()
    return 0

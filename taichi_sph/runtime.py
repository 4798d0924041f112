"""Starting Taichi on the requested backend, quietly, saying so when it falls back, and on a CPU
holding each of its worker threads to a core of its own."""
import contextlib
import os
import sys
import threading

import taichi as ti

ARCHS = {"cpu": ti.cpu, "gpu": ti.gpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal}
_started: str | None = None
_thread: threading.Thread | None = None


def started() -> str | None:
    """The backend Taichi started on in this process, or None before the first init."""
    return _started


def thread() -> threading.Thread | None:
    """The thread Taichi started on (the only one that may use it), or None before the first init."""
    return _thread


def init(arch: str = "cpu", debug: bool = False, kernel_profiler: bool = False,
         threads: int | None = None) -> str:
    """ti.init once per process; returns the backend actually in use ("cpu", "cuda", ...).
    `threads`: the most CPU threads Taichi's kernels use (None: one per core)."""
    global _started, _thread
    if _started is not None:
        return _started
    _thread = threading.current_thread()
    # Taichi prints "Starting on arch=..." to stdout, where our JSON and TOML go.
    with contextlib.redirect_stdout(sys.stderr):
        ti.init(arch=ARCHS[arch], debug=debug, log_level=ti.ERROR, enable_fallback=True,
                default_fp=ti.f32, kernel_profiler=kernel_profiler,
                **({"cpu_max_num_threads": threads} if threads else {}))
    cfg = ti.lang.impl.current_cfg()
    # Report backends by the names `--arch` takes (docs/cli.md).
    _started = "cpu" if cfg.arch.name in ("x64", "arm64") else cfg.arch.name
    if _started == "cpu":
        pin_workers(cfg.cpu_max_num_threads)  # `threads`, TI_CPU_MAX_NUM_THREADS or one per core
    if arch != "cpu" and _started == "cpu":
        print(f"warning: the {arch} backend is not available here; running on the CPU", file=sys.stderr)
    return _started


def on_cpu() -> bool:
    """Whether Taichi runs on a CPU backend (x64, arm64)."""
    return ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64)


# Taichi 1.7.4's CPU backend hands a worker at least WORKER_GRAIN iterations of a parallel loop at a
# time: a loop of fewer than twice that runs on one worker whatever the thread count, and a loop that
# hands out a few large tasks gives each this many iterations, one of which does the work.
WORKER_GRAIN = 512


# --- CPU worker threads --------------------------------------------------------------------------
# Taichi's CPU backend runs a parallel loop on a pool of worker threads that sleep between loops.
# Left to the scheduler on the 2-core VM here, a loop's second worker was often woken on the core of
# the first and found the work done (a loop of 4 blocks, 3.8 ms: all of it on one worker), so flip's
# 2D step ran on 1.04 cores. Held to a core each (benchmarks/threads.py, alternating processes):
# flip 2D 3.59 -> 2.49 ms a step (1.44x, 1.41 cores), muller03 2D 1.14x, dfsph 2D 1.14x; in 3D,
# where a loop runs for milliseconds, 0.97-1.00x (README, Performance).
# Only with two or more workers: a one-thread runtime (the window's two processes) keeps its worker free.
PIN_ENV = "TAICHI_SPH_PIN_THREADS"  # "0": leave the workers to the scheduler


def _cpu_ns() -> dict[int, int]:
    """Each thread of this process: the nanoseconds it has run (Linux's schedstat)."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                out[int(tid)] = int(f.read().split()[0])
        except (OSError, ValueError, IndexError):
            pass
    return out


def worker_threads(count: int) -> list[int]:
    """The native ids of Taichi's `count` CPU worker threads (Linux only; [] elsewhere): the threads
    that run a parallel loop of busy work. One loop often runs on one worker only (the other is
    woken on the same core and finds the work done), so loops run until `count` have been seen."""
    if not os.path.isdir("/proc/self/task"):
        return []
    work = ti.field(ti.f32, 8192)

    @ti.kernel
    def busy():
        for i in range(8192):  # 16 blocks of Taichi's 512 iterations, ~1 ms in all
            s = work[i]
            for _ in range(40):
                s = ti.sin(s) + 0.5
            work[i] = s

    busy()  # compiled outside the measured loops
    me, seen = threading.get_native_id(), set()
    for _ in range(20):
        before = _cpu_ns()
        busy()
        ti.sync()
        after = _cpu_ns()
        seen |= {t for t, ns in after.items() if t != me and ns - before.get(t, ns) > 50_000}
        if len(seen) >= count:
            break
    return sorted(seen)


def pin_workers(threads: int) -> list[int]:
    """Hold each of Taichi's CPU worker threads to a core of its own (round robin over the cores this
    process may use); returns the workers pinned."""
    if threads < 2 or os.environ.get(PIN_ENV, "1") == "0" or not hasattr(os, "sched_setaffinity"):
        return []
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return []
    workers = worker_threads(threads)
    for k, tid in enumerate(workers):
        try:
            os.sched_setaffinity(tid, {cpus[k % len(cpus)]})
        except OSError:
            return []
    return workers

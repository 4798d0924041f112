"""Starting Taichi on the requested backend, quietly, and saying so when it falls back."""
import contextlib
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
    actual = ti.lang.impl.current_cfg().arch.name
    # Report backends by the names `--arch` takes (docs/cli.md).
    _started = "cpu" if actual in ("x64", "arm64") else actual
    if arch != "cpu" and _started == "cpu":
        print(f"warning: the {arch} backend is not available here; running on the CPU", file=sys.stderr)
    return _started

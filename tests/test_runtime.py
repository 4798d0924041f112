"""Starting Taichi: on a CPU with two or more cores, each of Taichi's worker threads runs on a core of
its own (runtime.pin_workers; left to the scheduler, both often ran on one). The suite's processes
leave theirs unpinned (conftest.py), so this runs in a process of its own."""
import json
import os
import subprocess
import sys

from conftest import skip_or_fail
from taichi_sph import runtime

PROBE = """
import json, os
import taichi as ti
from taichi_sph import runtime
runtime.init("cpu")
count = ti.lang.impl.current_cfg().cpu_max_num_threads
workers = runtime.worker_threads(count)  # the threads that run a parallel loop now
print(json.dumps({"count": count, "held": [sorted(os.sched_getaffinity(t)) for t in workers]}))
"""


def workers_cores(pin: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120,
                         env={**os.environ, runtime.PIN_ENV: pin})
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_each_cpu_worker_is_held_to_a_core_of_its_own():
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        skip_or_fail("needs two cores")
    got = workers_cores("1")
    assert len(got["held"]) == got["count"], got
    assert all(len(h) == 1 for h in got["held"]), got
    assert len({h[0] for h in got["held"]}) == min(got["count"], len(cores)), got
    # The control: left to the scheduler, a worker may run on any core.
    assert all(len(h) == len(cores) for h in workers_cores("0")["held"])

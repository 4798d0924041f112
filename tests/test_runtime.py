"""Starting Taichi: on a CPU with two or more cores, each of Taichi's worker threads runs on a core of
its own (runtime.pin_workers; left to the scheduler, both often ran on one)."""
import os

import taichi as ti

from conftest import skip_or_fail
from taichi_sph import runtime


def test_each_cpu_worker_is_held_to_a_core_of_its_own():
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        skip_or_fail("needs two cores")
    count = ti.lang.impl.current_cfg().cpu_max_num_threads
    workers = runtime.worker_threads(count)  # the threads that run a parallel loop now
    assert len(workers) == count
    held = [os.sched_getaffinity(t) for t in workers]
    assert all(len(h) == 1 for h in held), held
    assert len(set().union(*held)) == min(count, len(cores)), held

"""Run the core's invariants on one Taichi backend (a subprocess of test_backends.py).

    python tests/backend_check.py ARCH   ->  one JSON line
"""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from taichi_sph import runtime  # noqa: E402

arch = sys.argv[1]
actual = runtime.init(arch)

import taichi as ti  # noqa: E402

from taichi_sph.scan import PrefixSum  # noqa: E402
from test_grid import brute_force, grid_neighbours  # noqa: E402
from scenes import scene, simulation  # noqa: E402

result = {"arch": actual, "scan_ok": True, "grid_ok": True}
for n in (0, 1, 2, 7, 64, 1000, 4097):
    values = np.random.default_rng(n).integers(0, 50, size=n).astype(np.int32)
    a = ti.field(ti.i32, n + 1)
    a.from_numpy(np.append(values, np.int32(-1)))
    PrefixSum(n).scan(a)
    result["scan_ok"] &= bool(np.array_equal(a.to_numpy(), np.concatenate([[0], np.cumsum(values)])))
rng = np.random.default_rng(3)
for x in (rng.uniform(0, 1, (400, 2)), 0.5 + rng.uniform(0, 0.02, (300, 2))):
    result["grid_ok"] &= grid_neighbours(x.astype(np.float32), [0, 0], [1, 1], 0.1) == brute_force(x, 0.1)
sim = simulation(scene(2, [{"lower": [0.0, 0.0], "upper": [0.2, 0.4]}], fluid__spacing=0.01,
                       domain__upper=[0.8, 0.6]))
sim.advance(100)
state = sim.state()
result["x"] = state["x"].tolist()
result["stats"] = {k: v for k, v in sim.check().items() if k != "problem"}  # the reduction's return
# flip, the default solver: on a CPU its sweeps and scatter run serially, on a GPU in parallel.
sim = simulation(scene(2, [{"lower": [0.0, 0.0], "upper": [0.2, 0.4]}], fluid__spacing=0.01,
                       domain__upper=[0.8, 0.6], simulation__solver="flip"))
sim.advance(20)
result["x_flip"] = sim.state()["x"].tolist()
print(json.dumps(result))

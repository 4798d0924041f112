"""A scene, built from a resolved config: particles, grid, kernels, boundary, solver and diagnostics.

Scene is what `run`, the window, `bench` and `validate` step; the Python API's `taichi_sph.Simulation`
(api.py) wraps one as its `core`."""
import math

import numpy as np

from . import solvers
from .boundary import Boundary
from .diagnostics import Diagnostics
from .emitters import Emitters
from .errors import Diverged
from .forcing import Forcing
from .geometry import initial_particles, outside_all
from .grid import Grid
from .kernels import SmoothingKernels
from .particles import Particles
from .solvers.base import get_live, set_live


class Scene:
    def __init__(self, config):
        self.config = config
        sim, fluid, dom = config["simulation"], config["fluid"], config["domain"]
        self.dim = sim["dim"]
        x0, v0 = initial_particles(config)
        keep = outside_all(config["obstacle"], x0)  # no fluid is made inside an obstacle
        self.initial = (x0[keep], v0[keep])
        h = fluid["smoothing_radius"]
        self.emitters = Emitters(config["emitter"], self.dim, fluid["spacing"], fluid["rest_density"])
        self.particles = Particles(self.dim, int(keep.sum()) + self.emitters.capacity)
        self.kernels = SmoothingKernels(self.dim, h)
        self.grid = Grid(self.particles, dom["lower"], dom["upper"], h)
        self.boundary = Boundary(config, wall_margin(dom, fluid["spacing"]))
        self.emitters.bind(self.particles, self.boundary)
        if self.boundary.has_particles:
            self.grid.boundary = self.boundary.particles.grid  # the `wall` terms of every neighbour sum
            self.boundary.particles.attach(self.grid)  # and the fluid, the boundary's (no-slip)
        self.forcing = Forcing(self.dim)
        solver = solvers.spec(sim["solver"]).solver_class()
        self.solver = solver(self.particles, self.grid, self.kernels, self.boundary, self.forcing, config)
        self.solver.check_live()
        self.diagnostics = Diagnostics(self.particles, dom["lower"], dom["upper"],
                                       fluid["rest_density"], self.solver.mass)
        # Writing a field launches a kernel, and Taichi then puts fields made afterwards into a new
        # SNode tree. Fields of different trees read under a branch in a neighbour loop cost a pointer
        # load per neighbour (measured 2-4x slower), so every field above is allocated before the
        # first write, here.
        self.live = {**self.solver.live, **self.boundary.live}
        for key in self.live:
            self.set(key, config.get(key))
        self.boundary.prepare(self.solver)  # places the boundary particles (fields all exist now)
        self.reset()

    def set(self, key: str, value):
        """Change a `live` parameter (config/keys.py) between steps."""
        set_live(self.live[key], value)

    def get(self, key: str):
        return get_live(self.live[key])

    @property
    def n(self) -> int:
        return self.particles.count

    def reset(self):
        """Back to the initial state. Its densities are summed when something reads them (observe)
        or the solver's first step needs them (`refresh_to_step`): a scene built and stepped without
        a look at its first state never compiles refresh() (0.4-0.6 s of a small scene's compile)."""
        self.particles.set_state(*self.initial)
        self.emitters.reset()
        self.solver.reset()
        self.step_count = 0
        self.time = 0.0
        self._observed = False  # particles.density is of the current positions

    def observe(self):
        """Bring the density up to date with the positions, where the solver's step does not (flip)
        or no step has yet (after a reset): before statistics, states and frames. Idempotent
        between steps."""
        if not self._observed:
            self.solver.refresh()
            self._observed = True

    def advance(self, steps: int = 1):
        """Take `steps` solver steps; `time` adds up the step each one actually took."""
        solver = self.solver
        if steps > 0 and solver.refresh_to_step:
            self.observe()
        # Looked up once: each attribute of a Taichi data-oriented object costs 1-4 us from Python, a
        # few per cent of a 2 ms flip step.
        step, adaptive, in_step = solver.step, solver.adaptive, solver.density_in_step
        emitting = self.emitters.count > 0
        dt = float(solver.dt[None])
        for _ in range(steps):
            step()
            if adaptive:  # the solver chose this step's length (CFL)
                dt = float(solver.dt[None])
            self.step_count += 1
            self.time += dt
            self._observed = in_step
            if emitting and self.emitters.emit(self.time, dt):
                self.solver.refresh()  # the new particles need densities (and a place in the grid)
                self._observed = True

    def advance_to(self, t: float, last_step: int | None = None):
        """Step until `time` is t, or until step `last_step` if that comes first. An adaptive solver is
        told how far t is (`time_left`), and lands its last step on it (frames at exact times); a
        fixed-step solver takes the nearest whole number of steps."""
        if not self.solver.adaptive:
            steps = round((t - self.time) / float(self.solver.dt[None]))
            if last_step is not None:
                steps = min(steps, last_step - self.step_count)
            self.advance(max(0, steps))
            return
        dt = float(self.solver.dt[None])
        while t - self.time > 1e-6 * dt and (last_step is None or self.step_count < last_step):
            self.solver.time_left = t - self.time  # the solver lands its steps on t
            self.advance(1)
            dt = float(self.solver.dt[None])
        self.solver.time_left = math.inf

    @property
    def stats_columns(self) -> list[str]:
        """Columns beyond stats.csv's own (docs/cli.md) that this scene's stats() adds (the
        solver's, and the live particle count when emitters change it), for stats.csv."""
        return list(self.solver.stats_columns) + (["particles"] if self.emitters.count else [])

    def stats(self) -> dict:
        self.observe()
        stats = self.diagnostics.compute()
        stats.update(self.solver.stats())
        if self.emitters.count:
            stats["particles"] = self.n
        return stats

    def check(self, stats: dict | None = None) -> dict:
        """Statistics now; raises Diverged if the state has blown up."""
        stats = stats or self.stats()
        if stats["problem"]:
            raise Diverged(self.step_count, self.time, stats["problem"])
        return stats

    def field_bytes(self) -> int:
        """Bytes of every Taichi field the scene holds (its device memory, renderers aside)."""
        import taichi as ti

        seen, total = set(), 0
        parts = [self.particles, self.grid, self.grid.scan, self.solver, self.boundary,
                 self.boundary.container, self.forcing, self.diagnostics, self.emitters]
        if self.boundary.particles is not None:
            bp = self.boundary.particles
            parts += [bp, bp.store, bp.grid, bp.grid.scan]
        for part in parts:
            values = list(vars(part).values())
            values += [f for v in values if isinstance(v, (list, tuple)) for f in _flatten(v)]
            for value in values:
                if isinstance(value, ti.Field) and id(value) not in seen:
                    seen.add(id(value))
                    cells = int(np.prod(value.shape)) if value.shape else 1
                    total += cells * getattr(value, "n", 1) * getattr(value, "m", 1) * _dtype_bytes(value.dtype)
        return total

    def state(self) -> dict:
        """Host arrays in particle-id order, plus the time and step (the NPZ layout of docs/cli.md)."""
        self.observe()
        out = self.particles.state()
        out["time"] = np.float64(self.time)
        out["step"] = np.int64(self.step_count)
        return out


def _flatten(items):
    for item in items:
        if isinstance(item, (list, tuple)):
            yield from _flatten(item)
        else:
            yield item


def _dtype_bytes(dtype) -> int:
    import taichi as ti

    return 8 if dtype in (ti.f64, ti.i64, ti.u64) else 2 if dtype in (ti.f16, ti.i16, ti.u16) else 4


def wall_margin(domain: dict, spacing: float) -> float:
    """How far inside the box the walls keep particles: far enough that f32 round-off of a
    coordinate near the box never lands outside it, small enough not to matter physically."""
    extent = max(abs(a) for a in domain["lower"] + domain["upper"])
    return max(1e-3 * spacing, 8 * np.finfo(np.float32).eps * extent)

"""A scene, built from a resolved config: particles, grid, kernels, walls, solver and diagnostics."""
import math

import numpy as np

from .diagnostics import Diagnostics
from .emitters import Emitters
from .errors import Diverged
from .forcing import Forcing
from .grid import Grid
from .kernels import SmoothingKernels
from .obstacles import outside_all
from .particles import Particles
from .scene import initial_particles
from .solids import Solids
from .solvers import SOLVERS


class Simulation:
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
        self.emitters.bind(self.particles)
        self.kernels = SmoothingKernels(self.dim, h)
        self.grid = Grid(self.particles, dom["lower"], dom["upper"], h)
        self.walls = Solids(config, wall_margin(dom, fluid["spacing"]))
        self.forcing = Forcing(self.dim)
        self.solver = SOLVERS[sim["solver"]](self.particles, self.grid, self.kernels, self.walls,
                                             self.forcing, config)
        self.solver.live.update(self.walls.live)
        self.diagnostics = Diagnostics(self.particles, dom["lower"], dom["upper"],
                                       fluid["rest_density"], self.solver.mass)
        # Every field exists now: write the runtime parameters and place the boundary particles.
        for key in self.solver.live:
            self.solver.set(key, config.get(key))
        self.walls.prepare(self.solver)
        self.reset()

    @property
    def n(self) -> int:
        return self.particles.count

    def reset(self):
        self.particles.set_state(*self.initial)
        self.emitters.reset()
        self.solver.refresh()
        self.step_count = 0
        self.time = 0.0

    def advance(self, steps: int = 1):
        """Take `steps` solver steps; `time` adds up the step each one actually took."""
        dt = float(self.solver.dt[None])
        for _ in range(steps):
            self.solver.step()
            if self.solver.adaptive:  # the solver chose this step's length (CFL)
                dt = float(self.solver.dt[None])
            self.step_count += 1
            self.time += dt
            if self.emitters.emit(self.time, dt):
                self.solver.refresh()  # the new particles need densities (and a place in the grid)

    def advance_to(self, t: float):
        """Step until `time` is t. An adaptive solver is told how far t is (`time_left`), and lands its
        last step on it (frames at exact times); a fixed-step solver takes the nearest whole number of
        steps."""
        if not self.solver.adaptive:
            self.advance(max(0, round((t - self.time) / float(self.solver.dt[None]))))
            return
        dt = float(self.solver.dt[None])
        while t - self.time > 1e-6 * dt:
            self.solver.time_left = t - self.time  # the solver lands its steps on t
            self.advance(1)
            dt = float(self.solver.dt[None])
        self.solver.time_left = math.inf

    def advance_until(self, step: int, time: float):
        """To step `step` of a fixed-step run, or to `time` when the solver picks its own steps."""
        if self.solver.adaptive:
            self.advance_to(time)
        else:
            self.advance(step - self.step_count)

    @property
    def stats_columns(self) -> list[str]:
        """Columns beyond CONTRACT.md's that this scene's stats() adds (the solver's, and the live
        particle count when emitters change it), for stats.csv."""
        return list(self.solver.stats_columns) + (["particles"] if self.emitters.count else [])

    def stats(self) -> dict:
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

    def state(self) -> dict:
        """Host arrays in particle-id order, plus the time and step (the NPZ layout of CONTRACT.md)."""
        out = self.particles.state()
        out["time"] = np.float64(self.time)
        out["step"] = np.int64(self.step_count)
        return out


def wall_margin(domain: dict, spacing: float) -> float:
    """How far inside the box the walls keep particles: far enough that f32 round-off of a
    coordinate near the box never lands outside it, small enough not to matter physically."""
    extent = max(abs(a) for a in domain["lower"] + domain["upper"])
    return max(1e-3 * spacing, 8 * np.finfo(np.float32).eps * extent)

"""The 2D dam break of Martin & Moyce (1952): the scene, and the front and column height over time.

A column a wide and 2a high stands at the back wall (x = 0) of a tank 20a long. Everything else
(h, k, μ, dt) is left to the derived defaults, which scale with a, so the dimensionless problem is the
same at every a and the same for every solver's own derivation.
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import solvers
from ..config import resolve
from ..errors import Diverged
from . import experiment, measure

# The data run out to Z ≈ 14 at T ≈ 9.2, and SPH fronts run ahead of the experiment: at 20a the far
# wall stays out of the record.
TANK_LENGTH = 20.0
TANK_HEIGHT = 2.5  # above the column; the collapse never reaches it
SAMPLE_DT = 0.05  # the front is sampled every 0.05 in T
WALL_STRIP = 0.1  # the column height is read within 0.1a of the back wall
HEIGHT_TAUS = (1.0, 2.0)  # τ at which the residual column is tabulated (within the quick run's τ ≤ 2.7)


def walls(solver: str, boundary: str) -> dict:
    """The `[boundary]` of every case (dam break and tank): boundary particles are no-slip walls
    (friction 1, Adami et al. 2012) for each solver that reads `boundary.friction` (flip's walls are
    free-slip); the reflecting walls have no friction to set."""
    section = {"method": boundary}
    if boundary == "particles" and "boundary.friction" in solvers.spec(solver).reads:
        section["friction"] = 1.0
    return section


def scene(a: float, resolution: int, solver: str, boundary: str, dt: float | None = None) -> dict:
    """The raw config: a the column width in metres, resolution = a/Δx; dt the step, or None for the
    solver's derived one."""
    return {
        "simulation": {"dim": 2, "solver": solver, **({"dt": dt} if dt else {})},
        "fluid": {"spacing": a / resolution},
        "domain": {"lower": [0.0, 0.0], "upper": [TANK_LENGTH * a, TANK_HEIGHT * a]},
        "boundary": walls(solver, boundary),
        "block": [{"lower": [0.0, 0.0], "upper": [a, experiment.COLUMN_ASPECT * a]}],
    }


def build(a: float, resolution: int, solver: str, boundary: str, dt: float | None = None):
    from ..simulation import Scene

    raw = scene(a, resolution, solver, boundary, dt)
    return Scene(resolve(raw, source=f"<dam break: {solver}, {boundary}, a = {a} m, a/{resolution}>"))


@dataclass
class DamBreakRun:
    solver: str
    boundary: str
    a: float
    resolution: int
    particles: int
    dt: float
    steps: int = 0
    wall_seconds: float = 0.0
    diverged: str | None = None
    T: np.ndarray = field(default_factory=lambda: np.zeros(0))  # t·√(2g/a)
    Z: np.ndarray = field(default_factory=lambda: np.zeros(0))  # front / a
    tau: np.ndarray = field(default_factory=lambda: np.zeros(0))  # t·√(g/a)
    H: np.ndarray = field(default_factory=lambda: np.zeros(0))  # column height / a

    def height_at(self, tau: float) -> float:
        """H at τ (NaN beyond the run)."""
        return float(np.interp(tau, self.tau, self.H)) if len(self.tau) and self.tau[-1] >= tau else math.nan

    @property
    def label(self) -> str:
        return f"{self.solver} ({self.boundary}), a/{self.resolution}"


def sample(sim, a: float, until_T: float) -> DamBreakRun:
    """Run `sim` from its initial state to T = until_T, recording Z(T) and H(τ) every SAMPLE_DT."""
    cfg = sim.config
    g = math.hypot(*cfg["simulation"]["gravity"])
    dt, spacing = cfg["simulation"]["dt"], cfg["fluid"]["spacing"]
    run = DamBreakRun(solver=cfg["simulation"]["solver"], boundary=cfg["boundary"]["method"], a=a,
                      resolution=round(a / spacing), particles=sim.n, dt=dt)
    every = max(1, round(SAMPLE_DT / float(experiment.front_time(dt, a, g))))
    t, front, height = [], [], []
    start = time.perf_counter()
    sim.reset()
    k = 0
    while True:
        x = sim.state()["x"]
        t.append(sim.time)
        front.append(measure.surge_front(x, spacing) / a)
        height.append(measure.column_height(x, spacing, WALL_STRIP * a) / a)
        if experiment.front_time(sim.time, a, g) >= until_T:
            break
        k += 1
        sim.advance_to(k * every * dt)  # by time: dfsph picks its own (shorter) steps
        try:
            sim.check()
        except Diverged as e:
            run.diverged = str(e)
            break
    run.steps, run.wall_seconds = sim.step_count, time.perf_counter() - start
    run.T, run.tau = experiment.front_time(t, a, g), experiment.height_time(t, a, g)
    run.Z, run.H = np.array(front), np.array(height)
    return run


def run(a: float, resolution: int, solver: str, boundary: str, until_T: float,
        dt: float | None = None) -> DamBreakRun:
    start = time.perf_counter()
    sim = build(a, resolution, solver, boundary, dt)
    result = sample(sim, a, until_T)
    result.wall_seconds = time.perf_counter() - start  # the kernels' compilation included
    return result

"""The hydrostatic tank: fluid D deep at rest must carry p = ρ0·g·depth.

A square tank of fluid (D by D, in a box 1.5 D tall) starts on the lattice at ρ0 and no pressure, so
it first sinks and rings with sound waves. Viscosity does nothing to a fluid at rest, so muller03's
tank is settled with ten times the derived viscosity (the derived one is an artificial viscosity sized
for flows, and barely damps its acoustic mode), for SETTLE_TIME √(D/g); the incompressible solvers
have no such mode and settle with their own (dfsph: max speed 0.1% of √(gD) after the settling). Then the pressure of
every particle, averaged over the last stretch, is compared with ρ0·g·depth, in layers h thick, away
from the free surface and the floor (within 2h of either the kernel support is cut off).

Depth is the weight's (measure.weight_depth): the fluid at ρ0 above the particle, per unit width,
which is what the pressure there must carry at rest. Measured from the settled surface instead (the
median top particle plus Δx/2, still reported), it read dfsph's tank up to 5% high in its shallowest
layer (2h deep at every resolution): its top row sinks 0.2–0.4 Δx into the next, and the column is
0.3% compressed (its density tolerance), which moves the surface by a fixed fraction of Δx and so
the shallowest layer's depth by a fixed fraction that refinement never shrinks.
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..config import resolve
from ..errors import Diverged
from .. import lattice
from . import measure
from .dam_break import walls

DEPTH = 1.0  # metres; the problem scales with D like the dam break (derived defaults)
SETTLE_TIME = 20.0  # in √(D/g)
SETTLE_VISCOSITY_FACTOR = {"muller03": 10.0}  # per solver; 1 where not named
SAMPLES = 400  # density error samples while settling (often enough not to alias its ringing)
# The settled tank still rings faintly (its sound waves are barely damped): the profile is averaged
# per particle over the last tenth of the settling, many periods of that ringing, at every step of it
# (weighted by the step's length). dfsph's mean pressure at rest moves by up to 5% from one step to
# the next (its warm-started Jacobi solve stops at a tolerance), not at random: sampled every 4th step,
# as the samples fell at D/20, every layer read 2.8-3.3% high, every 3rd or 5th step 0.7%, every step 1.0%.
AVERAGE_FRACTION = 0.1
TARGET = 0.02  # the target: within 2% of ρ0·g·depth


def scene(resolution: int, solver: str, boundary: str) -> dict:
    D = DEPTH
    return {
        "simulation": {"dim": 2, "solver": solver},
        "fluid": {"spacing": D / resolution},
        "domain": {"lower": [0.0, 0.0], "upper": [D, 1.5 * D]},
        "boundary": walls(solver, boundary),
        "block": [{"lower": [0.0, 0.0], "upper": [D, D]}],
    }


def settling_config(resolution: int, solver: str, boundary: str):
    raw = scene(resolution, solver, boundary)
    source = f"<hydrostatic tank: {solver}, {boundary}, D/{resolution}>"
    mu = resolve(raw, source)["fluid"].get("viscosity")
    if mu and solver in SETTLE_VISCOSITY_FACTOR:
        raw["fluid"]["viscosity"] = SETTLE_VISCOSITY_FACTOR[solver] * mu
    return resolve(raw, source)


# What each solver's pressure is expected to be at rest, as a multiple of ρ0·g·depth, when it is not
# the physical 1 (drawn in the plot beside the physical line).
def predicted_ratio(cfg) -> float | None:
    if cfg["simulation"]["solver"] == "muller03":
        fluid = cfg["fluid"]
        return 1.0 / lattice.pressure_gradient_factor(cfg.dim, fluid["spacing"], fluid["smoothing_radius"])
    return None


@dataclass
class TankRun:
    solver: str
    boundary: str
    resolution: int
    particles: int
    dt: float
    steps: int = 0
    wall_seconds: float = 0.0
    diverged: str | None = None
    settled_speed: float = math.nan  # max speed / √(g D) at the end
    surface: float = math.nan  # the free surface at the end / D
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # in √(D/g)
    mean_density_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_density_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    height: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per particle above the floor, in m
    depth: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per particle: its weight's, in m
    pressure: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per particle, in Pa
    layer_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the compared layers
    layer_pressure: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reference: float = 0.0  # ρ0·g, Pa/m
    predicted_ratio: float | None = None
    # The particles next to the side walls (the outermost column at each), in layers h thick: the
    # pressure the wall carries, where a wall model errs first.
    wall_depth: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wall_pressure: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def layer_ratio(self) -> np.ndarray:
        """p / (ρ0·g·depth) per layer."""
        return self.layer_pressure / (self.reference * self.layer_depth)

    @property
    def max_error(self) -> float:
        """The largest |p / (ρ0·g·depth) − 1| over the layers."""
        return self.max_error_against(1.0)

    @property
    def wall_max_error(self) -> float:
        """The largest |p / (ρ0·g·depth) − 1| over the wall's layers."""
        if not len(self.wall_depth):
            return math.nan
        return float(np.max(np.abs(self.wall_pressure / (self.reference * self.wall_depth) - 1.0)))

    def max_error_against(self, ratio: float) -> float:
        """The largest |p / (ratio·ρ0·g·depth) − 1| over the layers: against a solver's own prediction."""
        return float(np.max(np.abs(self.layer_ratio / ratio - 1.0))) if len(self.layer_depth) else math.nan

    @property
    def slope_ratio(self) -> float:
        """The least-squares slope of p = s·depth over the layers, over ρ0·g."""
        d, p = self.layer_depth, self.layer_pressure
        return float(np.sum(d * p) / np.sum(d * d) / self.reference) if len(d) else math.nan

    @property
    def passed(self) -> bool:
        return self.diverged is None and self.max_error <= TARGET


def run(resolution: int, solver: str, boundary: str) -> TankRun:
    from ..simulation import Scene

    start = time.perf_counter()
    cfg = settling_config(resolution, solver, boundary)
    sim = Scene(cfg)
    fluid, g = cfg["fluid"], math.hypot(*cfg["simulation"]["gravity"])
    spacing, h, rho0 = fluid["spacing"], fluid["smoothing_radius"], fluid["rest_density"]
    dt, unit = cfg["simulation"]["dt"], math.sqrt(DEPTH / g)
    result = TankRun(solver=solver, boundary=boundary, resolution=resolution, particles=sim.n, dt=dt,
                     reference=rho0 * g, predicted_ratio=predicted_ratio(cfg))
    every = max(1, round(SETTLE_TIME * unit / dt / SAMPLES))
    t, mean_err, max_err, x_sum, p_sum, averaged = [], [], [], 0.0, 0.0, 0.0
    for k in range(SAMPLES):
        until = (k + 1) * every * dt  # by time: dfsph picks its own (shorter) steps
        if k < SAMPLES * (1 - AVERAGE_FRACTION):
            sim.advance_to(until)
        else:  # averaging: one step at a time up to the sample
            while True:
                last = sim.step_count + 1
                sim.advance_to(until, last_step=last)
                if sim.step_count < last:  # at the sample: no step was left
                    break
                state, w = sim.state(), float(sim.solver.dt[None])
                x_sum, p_sum, averaged = x_sum + w * state["x"], p_sum + w * state["pressure"], averaged + w
        try:
            stats = sim.check()
        except Diverged as e:
            result.diverged = str(e)
            break
        t.append(sim.time / unit)
        mean_err.append(stats["mean_density_error"])
        max_err.append(stats["max_density_error"])
    result.t, result.mean_density_error, result.max_density_error = map(np.array, (t, mean_err, max_err))
    result.steps = sim.step_count
    if result.diverged is None:
        result.settled_speed = stats["max_speed"] / math.sqrt(g * DEPTH)
        x, p = x_sum / averaged, p_sum / averaged
        result.surface = measure.free_surface(x, spacing) / DEPTH  # the floor is at y = 0
        result.height, result.pressure = x[:, 1], p
        result.depth = measure.weight_depth(x, spacing, DEPTH)
        level = sim.n * spacing * spacing / DEPTH  # the whole column's weight depth
        result.layer_depth, result.layer_pressure = measure.layer_means(
            result.depth, result.pressure, h, 2 * h, level - 2 * h)
        wall = (x[:, 0] < spacing) | (x[:, 0] > DEPTH - spacing)
        result.wall_depth, result.wall_pressure = measure.layer_means(
            result.depth[wall], result.pressure[wall], h, 2 * h, level - 2 * h)
    result.wall_seconds = time.perf_counter() - start
    return result

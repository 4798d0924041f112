"""The standard cases, run for every solver and boundary method asked for, in-process.

Per (solver, boundary): the dam break at each resolution a/N (a = 0.057 m, the experiment's
a = 2.25 in), the same dam break at a = 1 m at the coarsest resolution (scale independence), and the
hydrostatic tank at D/min(40, finest N). Once per convergence study: the converged front that every
case's fronts are measured against beside the experiment (reference_run).
"""
import math
from dataclasses import dataclass, field

import numpy as np

from . import dam_break, experiment, hydrostatic, metrics

A_EXPERIMENT = 0.057  # m: the 2.25 in column of Martin & Moyce
A_LARGE = 1.0  # m: the same scene at another scale
RESOLUTIONS = (20, 40, 80)  # a/Δx
TANK_RESOLUTION = 40  # D/Δx, or the finest dam-break resolution if coarser
UNTIL_T = 9.5  # covers the whole record (its last point is at T = 9.24)
# A convergence study also compares every front with a converged one: the default solver's, with
# reflecting walls, at this resolution. Its own front against the experiment is the same at every
# resolution from a/20 to a/160 (README, Validation), so the experiment's gap is no measure of how far a
# solver is from converged; this is.
REFERENCE_RESOLUTION = 160


@dataclass
class ScaleCheck:
    """Z(T) and H(τ) of the dam break at a = 0.057 m against a = 1 m, on the small one's samples."""

    small: dam_break.DamBreakRun
    large: dam_break.DamBreakRun
    max_dz: float = math.nan
    mean_dz: float = math.nan
    max_dh: float = math.nan
    mean_dh: float = math.nan


def same_step(dt_small: float) -> float:
    """The step at a = A_LARGE that is dt_small at A_EXPERIMENT in units of √(a/g): the same
    dimensionless problem. (The derived steps of pbf and dfsph are snapped to a whole number per
    1/60 s, 10% apart in those units at the two scales: a different problem, whose fronts part by
    0.06a by T = 3.8, against 0.006a with this step.)"""
    return dt_small * math.sqrt(A_LARGE / A_EXPERIMENT)


def compare_scales(small, large) -> ScaleCheck:
    if small.diverged or large.diverged:
        return ScaleCheck(small, large)
    keep = small.T <= min(small.T[-1], large.T[-1])
    dz = np.abs(small.Z[keep] - np.interp(small.T[keep], large.T, large.Z))
    dh = np.abs(small.H[keep] - np.interp(small.tau[keep], large.tau, large.H))
    return ScaleCheck(small, large, float(dz.max()), float(dz.mean()), float(dh.max()), float(dh.mean()))


@dataclass
class Case:
    solver: str
    boundary: str
    fronts: list = field(default_factory=list)  # [(DamBreakRun, FrontErrors | None)], by resolution
    scale: ScaleCheck | None = None
    tank: hydrostatic.TankRun | None = None

    @property
    def name(self) -> str:
        return f"{self.solver} ({self.boundary})"

    @property
    def diverged(self) -> list[str]:
        runs = [r for r, _ in self.fronts] + ([self.scale.large] if self.scale else []) + [self.tank]
        return [f"{r.solver}, {r.boundary}: {r.diverged}" for r in runs if r is not None and r.diverged]


def reference_run(resolutions, log=print) -> dam_break.DamBreakRun | None:
    """The converged front (REFERENCE_RESOLUTION), to T just past the error window; None unless the
    runs are a convergence study (two resolutions or more, all coarser than it)."""
    if len(resolutions) < 2 or max(resolutions) >= REFERENCE_RESOLUTION:
        return None
    run = dam_break.run(A_EXPERIMENT, REFERENCE_RESOLUTION, metrics.DEFAULT_SOLVER, "reflect",
                        metrics.FRONT_T_MAX + dam_break.SAMPLE_DT)
    log(f"converged front: {run.label}: {run.particles} particles, {run.steps} steps, "
        f"{run.wall_seconds:.1f} s" + (f", {run.diverged}" if run.diverged else ""))
    return None if run.diverged else run


def covers(run, until_T: float) -> bool:
    return run.diverged is None and run.T[-1] >= until_T - 1e-9


def run_case(solver: str, boundary: str, resolutions=RESOLUTIONS, until_T: float = UNTIL_T,
             log=print) -> Case:
    data = experiment.martin_moyce_front()
    case = Case(solver, boundary)
    for n in sorted(resolutions):
        run = dam_break.run(A_EXPERIMENT, n, solver, boundary, until_T)
        errors = metrics.front_errors(run, data) if covers(run, metrics.FRONT_T_MAX) else None
        case.fronts.append((run, errors))
        log(f"  dam break {case.name}, a/{n}: {run.particles} particles, {run.steps} steps, "
            f"{run.wall_seconds:.1f} s" + (f", mean |ΔZ| = {errors.mean_abs_dz:.3f}" if errors else
                                           f", {run.diverged or 'too short'}"))
    small = case.fronts[0][0]
    large = dam_break.run(A_LARGE, small.resolution, solver, boundary, until_T, dt=same_step(small.dt))
    case.scale = compare_scales(small, large)
    log(f"  scale check {case.name}, a/{small.resolution}: a = {A_EXPERIMENT} m vs {A_LARGE} m, "
        f"max |ΔZ| = {case.scale.max_dz:.4f}, mean |ΔH| = {case.scale.mean_dh:.4f}, "
        f"{large.wall_seconds:.1f} s")
    tank_n = min(TANK_RESOLUTION, max(resolutions))
    case.tank = hydrostatic.run(tank_n, solver, boundary)
    t = case.tank
    log(f"  hydrostatic {case.name}, D/{tank_n}: {t.particles} particles, {t.steps} steps, "
        f"{t.wall_seconds:.1f} s, max |p/(ρ0 g d) − 1| = {t.max_error:.3f}")
    return case

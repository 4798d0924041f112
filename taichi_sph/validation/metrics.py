"""Errors as numbers: the front against the experiment, and the tank against ρ0·g·depth.

The front error is mean |ΔZ| over the experiment's points with T ≤ 3.3 (both column widths), the
simulated Z interpolated at each point's T. A time shift s compares Z_sim(T − s) with Z_exp(T) (s > 0:
the simulation runs ahead of the experiment by s).

The simulated column is free at t = 0; the experiment's was held by a gate, which took a finite time
to clear (Koshizuka & Oka's MPS front, digitised in PySPH, leads the data by ΔT ≈ 0.25; Lethe adds a
fixed 0.175 to T). So a case's fronts are judged in three ways (judge):
- converged: their distance from the converged front falls with resolution (falls);
- release offset: one offset T0 per case (a solver with its walls), common to all its resolutions,
  fitted within RELEASE_OFFSETS (0 ≤ T0 ≤ 0.35) to minimise their mean |ΔZ| at T0 (every resolution
  weighing the same); met where every resolution is within RELEASE_TARGET and the error does not
  grow. Fitted instead to the worst resolution's error, T0 would be chosen by the criterion itself and
  would level a growing error out (measured, pbf with boundary particles: T0 = 0.14 and 0.053-0.054
  at a/20-a/80 that way, T0 = 0.13 and 0.050, 0.049, 0.061 by the mean);
- unshifted: mean |ΔZ| within FRONT_TARGET at every resolution, not growing.
Beside them each run's own shift s is fitted in [−0.5, 0.5], a diagnostic of how its timing moves
with the resolution; nothing is judged on it.
"""
from dataclasses import dataclass

import numpy as np

from . import experiment

FRONT_T_MAX = 3.3  # the target's window
FRONT_TARGET = 0.10  # the target for the best solver: mean |ΔZ| ≤ 0.10 over T ≤ 3.3
# "The error does not grow with resolution": each finer spacing's mean |ΔZ| at most this above the
# coarser one's. The front is located to a spacing (last particle + Δx/2), so the coarsest run
# (a/20, Δx = 0.05a) reads it to ±Δx/2 = 0.025; muller03 grows by 0.06 per halving of Δx.
REFINEMENT_TOLERANCE = 0.025
# The solver the targets are judged on: the default demo's (configs/dam_break_2d.toml).
DEFAULT_SOLVER = "flip"
SHIFTS = np.round(np.arange(-0.5, 0.5001, 0.01), 2)
# The release offset T0 (the docstring): from a gate that clears at once (0) to 0.35 (19 ms at
# a = 0.057 m), above the published corrections (0.175, ≈ 0.25) and the converged flip front's lead.
RELEASE_OFFSETS = np.round(np.arange(0.0, 0.3501, 0.01), 2)
RELEASE_TARGET = 0.06  # mean |ΔZ| at T0, at every resolution
# Front speed dZ/dT: least-squares slopes over an early window (the surge accelerating, within the
# target's T ≤ 3.3) and a late one (the run-out, where only the 2.25 in series has points).
SPEED_WINDOWS = ((0.8, FRONT_T_MAX), (FRONT_T_MAX, 9.3))


def mean_abs_dz(T_sim, Z_sim, T_exp, Z_exp, shift: float = 0.0, t_max: float = FRONT_T_MAX) -> float:
    keep = T_exp <= t_max
    Z = np.interp(T_exp[keep] - shift, T_sim, Z_sim)
    return float(np.mean(np.abs(Z - Z_exp[keep])))


def best_shift(T_sim, Z_sim, T_exp, Z_exp, t_max: float = FRONT_T_MAX) -> tuple[float, float]:
    """(s, mean |ΔZ| at s): the shift that fits best, among those the run covers."""
    covered = [s for s in SHIFTS if T_sim[-1] >= t_max - s]
    errors = [mean_abs_dz(T_sim, Z_sim, T_exp, Z_exp, s, t_max) for s in covered]
    k = int(np.argmin(errors))
    return float(covered[k]), float(errors[k])


def front_speed(T, Z, window) -> float | None:
    """dZ/dT, the least-squares slope of the points inside `window`; None with fewer than 3."""
    keep = (T >= window[0]) & (T <= window[1])
    if keep.sum() < 3:
        return None
    return float(np.polyfit(T[keep], Z[keep], 1)[0])


@dataclass
class FrontErrors:
    mean_abs_dz: float  # unshifted
    shift: float  # fitted s
    mean_abs_dz_shifted: float
    speeds: list  # [(window, dZ/dT simulated, dZ/dT experiment)]


def front_errors(run, data) -> FrontErrors:
    speeds = []
    for w in SPEED_WINDOWS:
        sim = front_speed(run.T, run.Z, w) if run.T[-1] >= w[1] else None
        speeds.append((w, sim, front_speed(data.T, data.Z, w)))
    shift, shifted = best_shift(run.T, run.Z, data.T, data.Z)
    return FrontErrors(mean_abs_dz(run.T, run.Z, data.T, data.Z), shift, shifted, speeds)


def to_reference(run, reference, t_max: float = FRONT_T_MAX) -> float | None:
    """mean |Z − Z_ref| over the run's samples with T ≤ t_max: how far the front is from the converged
    one (suite.REFERENCE_RESOLUTION), the part of its error that is the discretisation's, where the
    experiment also holds what the model leaves out. None for a run that stops short of t_max."""
    if run.diverged or reference is None or min(run.T[-1], reference.T[-1]) < t_max - 1e-9:
        return None
    keep = run.T <= t_max
    return float(np.mean(np.abs(run.Z[keep] - np.interp(run.T[keep], reference.T, reference.Z))))


def distances_to_reference(fronts, reference) -> list[tuple[int, float]]:
    """(a/Δx, distance from the converged front) for each of a case's fronts [(run, errors)] that
    covers the error window, from the coarsest spacing to the finest."""
    distances = [(run.resolution, to_reference(run, reference)) for run, _ in fronts]
    return [(n, d) for n, d in distances if d is not None]


def falls(distances: list[tuple[int, float]]) -> bool:
    """Whether the distances from the converged front, [(a/Δx, distance)] from the coarsest spacing
    to the finest, fall at every halving of Δx, or are already within the finer front's reading
    (±Δx/2: 0.006 at a/80)."""
    return all(d < d_coarse or d <= 0.5 / n for (_, d_coarse), (n, d) in zip(distances, distances[1:]))


def grows(errors: list[float], tolerance: float = REFINEMENT_TOLERANCE) -> bool:
    """Whether an error, listed from the coarsest spacing to the finest, grows with resolution."""
    return any(fine > coarse + tolerance for coarse, fine in zip(errors, errors[1:]))


@dataclass
class ReleaseFit:
    """A case's release offset T0 and its fronts' errors at it."""

    offset: float  # T0, in T
    milliseconds: float  # T0 at the experiment's scale (the runs' a)
    errors: list  # [(a/Δx, mean |ΔZ| at T0)], from the coarsest spacing to the finest

    @property
    def met(self) -> bool:
        values = [v for _, v in self.errors]
        return max(values) <= RELEASE_TARGET and not grows(values)


def release_fit(fronts, data) -> ReleaseFit | None:
    """The offset T0 in RELEASE_OFFSETS, common to a case's fronts [(run, errors)] that cover the error
    window, that minimises the mean over them of mean |ΔZ| of Z_sim(T − T0) against Z_exp(T); None
    without such a front."""
    runs = [run for run, errors in fronts if errors is not None]
    if not runs:
        return None
    at = {T0: [mean_abs_dz(r.T, r.Z, data.T, data.Z, T0) for r in runs] for T0 in RELEASE_OFFSETS}
    T0 = min(RELEASE_OFFSETS, key=lambda s: sum(at[s]))  # the first, so the smallest, on a tie
    seconds = float(T0) / float(experiment.front_time(1.0, runs[0].a, experiment.G))
    return ReleaseFit(float(T0), 1e3 * seconds, [(r.resolution, e) for r, e in zip(runs, at[T0])])


@dataclass
class FrontJudgement:
    """Which of the three ways (the docstring) a case's fronts meet; None where it cannot be judged
    (no converged front, or fewer than two resolutions for it; no front covering the window)."""

    distances: list  # [(a/Δx, distance from the converged front)]
    converged: bool | None
    release: ReleaseFit | None
    unshifted: list  # [(a/Δx, mean |ΔZ|)]
    unshifted_met: bool | None

    @property
    def ways(self) -> dict:
        return {"converged": self.converged, "release offset": self.release and self.release.met,
                "unshifted": self.unshifted_met}

    @property
    def meets(self) -> list[str]:
        return [name for name, met in self.ways.items() if met]


def judge(fronts, reference, data) -> FrontJudgement:
    distances = distances_to_reference(fronts, reference)
    unshifted = [(run.resolution, e.mean_abs_dz) for run, e in fronts if e is not None]
    values = [v for _, v in unshifted]
    return FrontJudgement(
        distances, falls(distances) if len(distances) >= 2 else None, release_fit(fronts, data), unshifted,
        (max(values) <= FRONT_TARGET and not grows(values)) if values else None)

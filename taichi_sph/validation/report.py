"""The error tables (printed, and in report.md) and results.json."""
import json
import math

from . import dam_break, experiment, hydrostatic, measure, metrics

# What limits a solver or a boundary method, in the report when it is in it (with measured numbers).
LIMITS = {
    "muller03": (
        "`muller03`: its symmetrised pressure force is −κ∇p with κ = {kappa:.3f} on the h = 2Δx lattice "
        "(the average (p_i + p_j)/2 halves the gradient, the spiky sum loses 11% more), so a tank at "
        "rest carries p = ρ0·g·depth/κ = {ratio:.2f} ρ0·g·depth, and its density ρ − ρ0 = p/k with "
        "it. That is the method, not a bug: it cannot meet the 2% target."
    ),
    # An SPH solver's (flip's cells do not see the walls as missing neighbours).
    "reflect": (
        "`reflect` walls (SPH solvers) have no friction and no particles beyond them: a particle at a "
        "wall lacks neighbours there, so its density and pressure are low and it is pressed into a "
        "layer flat against the wall (the settled tank's surface is at {surface} D, not D). The "
        "dam-break front runs ahead of the experiment at finer spacings (see the fitted shift): a "
        "frictionless floor, and less artificial viscosity (it scales with h)."
    ),
    "particles": (
        "`particles` walls are no-slip (`boundary.friction` = 1) for the SPH solvers, and each applies its "
        "whole viscosity against the wall (`pbf`: its XSPH), an artificial one included (`muller03`'s "
        "only one, `dfsph`'s stabilising term beside water's), hundreds of times water's. The run-out's "
        "dZ/dT against the experiment's at a/{resolution}: {runout}: that artificial viscosity as wall "
        "friction slows it, less as h and with it that viscosity shrink."
    ),
}


def _limits(cases) -> list[str]:
    """LIMITS' notes for the solvers and the SPH solvers' wall models in the report, with their numbers."""
    notes = [LIMITS["muller03"].format(kappa=1 / c.tank.predicted_ratio, ratio=c.tank.predicted_ratio)
             for c in cases if c.solver == "muller03" and c.tank.diverged is None][:1]
    sph = [c for c in cases if c.solver != "flip"]
    surfaces = sorted(c.tank.surface for c in sph if c.boundary == "reflect" and c.tank.diverged is None)
    if surfaces:
        notes.append(LIMITS["reflect"].format(surface=_span(surfaces[0], surfaces[-1], 2)))
    coarsest = [(c.solver, *c.fronts[0]) for c in sph if c.boundary == "particles" and c.fronts]
    runout = [f"`{solver}` {errors.speeds[-1][1] / errors.speeds[-1][2]:.2f}" for solver, _, errors in coarsest
              if errors and errors.speeds[-1][1] is not None]
    if runout:
        notes.append(LIMITS["particles"].format(runout=", ".join(runout), resolution=coarsest[0][1].resolution))
    return notes


def _span(lo: float, hi: float, digits: int) -> str:
    return f"{lo:.{digits}f}" if f"{lo:.{digits}f}" == f"{hi:.{digits}f}" else f"{lo:.{digits}f}–{hi:.{digits}f}"


def _f(value, digits=3) -> str:
    return "—" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def _table(head: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def front_table(cases) -> str:
    data = experiment.martin_moyce_front()
    head = ["solver", "boundary", "a/Δx", "particles", "mean abs ΔZ", "fitted shift s", "mean abs ΔZ at s"]
    head += [f"dZ/dT, T {lo:g}–{hi:g} (exp. {metrics.front_speed(data.T, data.Z, (lo, hi)):.2f})"
             for lo, hi in metrics.SPEED_WINDOWS]
    rows = []
    for c in cases:
        for run, e in c.fronts:
            row = [c.solver, c.boundary, run.resolution, run.particles]
            if e is None:
                row += [run.diverged or "too short"] + [""] * (2 + len(metrics.SPEED_WINDOWS))
            else:
                row += [f"{e.mean_abs_dz:.3f}", f"{e.shift:+.2f}", f"{e.mean_abs_dz_shifted:.3f}"]
                row += [_f(sim, 2) for _, sim, _ in e.speeds]
            rows.append(row + [f"{run.wall_seconds:.0f}"])
    return _table(head + ["wall s"], rows)


def resolutions(cases) -> list[int]:
    return sorted({r.resolution for c in cases for r, _ in c.fronts})


def convergence_table(cases, reference=None) -> str:
    """Per case and resolution: the front error unshifted and at the fitted shift, its distance from
    the converged front (with a reference), the residual column height and the wall time, side by
    side so that the trend reads along a row."""
    ns = resolutions(cases)
    head = ["solver", "boundary"] + [f"mean abs ΔZ, a/{n}" for n in ns] + ["grows?"]
    if reference is not None:
        head += [f"from converged, a/{n}" for n in ns] + ["falls?"]
    head += ["release T0 (ms)"] + [f"at T0, a/{n}" for n in ns] + [f"within {metrics.RELEASE_TARGET:g}?"]
    head += [f"s; at s, a/{n}" for n in ns]
    head += [f"H(τ={tau:g}), a/{n}" for tau in dam_break.HEIGHT_TAUS for n in ns]
    head += [f"wall s, a/{n}" for n in ns] + ["meets"]
    rows = []
    data = experiment.martin_moyce_front()
    for c in cases:
        judged = metrics.judge(c.fronts, reference, data)
        by_n = {r.resolution: (r, e) for r, e in c.fronts}
        cell = lambda n, f: f(*by_n[n]) if n in by_n else "—"  # noqa: E731
        errors = [e.mean_abs_dz for r, e in c.fronts if e]
        row = [c.solver, c.boundary]
        row += [cell(n, lambda r, e: f"{e.mean_abs_dz:.3f}" if e else (r.diverged and "diverged" or "too short"))
                for n in ns]
        row += ["yes" if metrics.grows(errors) else "no" if len(errors) > 1 else "—"]
        if reference is not None:
            near = metrics.distances_to_reference(c.fronts, reference)
            row += [_f(dict(near).get(n)) for n in ns] + [_falls(near)]
        release = judged.release
        at = dict(release.errors) if release else {}
        row += [f"{release.offset:.2f} ({release.milliseconds:.1f})" if release else "—"]
        row += [_f(at.get(n)) for n in ns] + [_yes(release and release.met)]
        row += [cell(n, lambda r, e: f"{e.shift:+.2f}; {e.mean_abs_dz_shifted:.3f}" if e else "—") for n in ns]
        row += [cell(n, lambda r, e: _f(r.height_at(tau), 2)) for tau in dam_break.HEIGHT_TAUS for n in ns]
        row += [cell(n, lambda r, e: f"{r.wall_seconds:.0f}") for n in ns]
        rows.append(row + [", ".join(judged.meets) or "none"])
    return _table(head, rows)


def scale_table(cases) -> str:
    head = ["solver", "boundary", "a/Δx", "a (m)", "abs ΔZ: max / mean", "abs ΔH: max / mean", "wall s"]
    rows = [[c.solver, c.boundary, s.small.resolution, f"{s.small.a:g} vs {s.large.a:g}",
             f"{_f(s.max_dz, 4)} / {_f(s.mean_dz, 4)}", f"{_f(s.max_dh, 4)} / {_f(s.mean_dh, 4)}",
             f"{s.large.wall_seconds:.0f}"] for c in cases for s in [c.scale]]
    return _table(head, rows)


def tank_table(cases) -> str:
    head = ["solver", "boundary", "D/Δx", "max abs(p/(ρ0 g d) − 1)", "at the walls", "slope / ρ0 g",
            "predicted p/(ρ0 g d); layers' max error against it", "free surface / D", "max speed / √(gD)",
            "density error: mean / max", "wall s"]
    rows = []
    for c in cases:
        t = c.tank
        row = [c.solver, c.boundary, t.resolution]
        if t.diverged:
            row += [t.diverged] + [""] * 6
        else:
            predicted = t.predicted_ratio or 1.0
            row += [f"{t.max_error:.3f}", _f(t.wall_max_error), f"{t.slope_ratio:.3f}",
                    f"{predicted:.3f}; {t.max_error_against(predicted):.3f}", f"{t.surface:.3f}",
                    f"{t.settled_speed:.3f}",
                    f"{t.mean_density_error[-1]:.4f} / {t.max_density_error[-1]:.4f}"]
        rows.append(row + [f"{t.wall_seconds:.0f}"])
    return _table(head, rows)


def _falls(distances: list[tuple[int, float]]) -> str:
    return "—" if len(distances) < 2 else "yes" if metrics.falls(distances) else "no"


def _yes(met: bool | None) -> str:
    return "—" if met is None else "yes" if met else "no"


def _met(value: float, target: float) -> str:
    return "met" if value <= target else f"missed by {value - target:.3f}"


def verdicts(cases, reference=None) -> list[str]:
    """One line per target: met or missed, and by how much. The front is judged at the finest
    resolution each solver ran, where the solution has converged most. With the converged front,
    a line on which cases approach it."""
    data = experiment.martin_moyce_front()
    lines = [_front_verdict(c, metrics.judge(c.fronts, reference, data)) for c in cases]
    finest = [(c, r, e) for c in cases for r, e in c.fronts[-1:] if e]
    if finest:
        c, r, e = min(finest, key=lambda f: f[2].mean_abs_dz)
        lines.append(f"front: best is {c.name} at a/{r.resolution}, mean |ΔZ| = {e.mean_abs_dz:.3f} unshifted "
                     f"(target ≤ {metrics.FRONT_TARGET:.2f}: {_met(e.mean_abs_dz, metrics.FRONT_TARGET)}); "
                     f"{e.mean_abs_dz_shifted:.3f} with the fitted shift s = {e.shift:+.2f}")
    if reference is not None:
        falling = [c.name for c in cases if _falls(metrics.distances_to_reference(c.fronts, reference)) == "yes"]
        lines.append(f"front against the converged one ({reference.label}, itself {_reference_error(reference):.3f} "
                     f"from the experiment unshifted): the distance falls with each halving of Δx for "
                     f"{len(falling)} of {len(cases)} cases" + (f" ({', '.join(falling)})" if falling else ""))
    for c in cases:
        t = c.tank
        if t.diverged is None:
            lines.append(f"hydrostatic: {c.name} at D/{t.resolution}, max |p/(ρ0 g d) − 1| = "
                         f"{t.max_error:.3f} (target ≤ {hydrostatic.TARGET:.2f}: "
                         f"{_met(t.max_error, hydrostatic.TARGET)})")
    return lines


def _listed(errors: list[tuple[int, float]]) -> str:
    return ", ".join(f"{v:.3f}" for _, v in errors) + " at " + ", ".join(f"a/{n}" for n, _ in errors)


def _trend(values: list[float]) -> str:
    return "" if len(values) < 2 else ", GROWS" if metrics.grows(values) else ", does not grow"


def _front_verdict(c, judged) -> str:
    """Which of the three ways (metrics.judge) the case's fronts meet, and the numbers of each."""
    default = "the default solver " if c.solver == metrics.DEFAULT_SOLVER else ""
    parts = []
    if judged.converged is None:
        parts.append("converged front: not judged (it needs the converged front and two resolutions)")
    else:
        parts.append(f"converged front: distance {_listed(judged.distances)}, "
                     f"{'falls: met' if judged.converged else 'does not fall: missed'}")
    release = judged.release
    if release is not None:
        values = [v for _, v in release.errors]
        parts.append(f"release offset T0 = {release.offset:.2f} ({release.milliseconds:.1f} ms at "
                     f"a = {c.fronts[0][0].a:g} m): {_listed(release.errors)} (≤ {metrics.RELEASE_TARGET:g} at "
                     f"each: {_met(max(values), metrics.RELEASE_TARGET)}{_trend(values)})")
    if judged.unshifted:
        values = [v for _, v in judged.unshifted]
        parts.append(f"unshifted: {_listed(judged.unshifted)} (≤ {metrics.FRONT_TARGET:.2f} at each: "
                     f"{_met(max(values), metrics.FRONT_TARGET)}{_trend(values)})")
    meets = f" ({', '.join(judged.meets)})" if judged.meets else ""
    return f"front, {default}{c.name}: {len(judged.meets)} of the 3 ways met{meets}; " + "; ".join(parts)


def _reference_error(reference) -> float:
    return metrics.front_errors(reference, experiment.martin_moyce_front()).mean_abs_dz


def _lead(cases) -> list[str]:
    """What the finest spacings agree on: how far ahead of the experiment the fronts run."""
    finest = [(c, r, e) for c in cases for r, e in c.fronts[-1:] if e]
    if not finest:
        return []
    shifts = [e.shift for _, _, e in finest]
    shaped = [e.mean_abs_dz_shifted for _, _, e in finest]
    return [f"At the finest spacing run the fitted shifts lie between {min(shifts):+.2f} and {max(shifts):+.2f}, "
            f"and the errors at them between {min(shaped):.3f} and {max(shaped):.3f}: the fronts' shape "
            "agrees with the experiment, and its timing is what differs (compare the shifts along each "
            "row: as the numerical dissipation falls with Δx the fronts run further ahead). What the "
            "models leave out (the gate's removal, the floor's friction, the real flow's "
            "three-dimensionality) is discussed in the README's Validation section.", ""]


def _reference_note(reference) -> list[str]:
    if reference is None:
        return []
    return [f"\"from converged\": mean |ΔZ| over T ≤ {metrics.FRONT_T_MAX} against the converged front, "
            f"{reference.label} ({reference.particles} particles), which is itself "
            f"{_reference_error(reference):.3f} from the experiment unshifted: the part of each error that "
            "is the discretisation's. A solver that converges approaches it as Δx falls (\"falls?\": at "
            "every halving, or to within the finer front's reading, Δx/2), whatever the experiment holds "
            "that the model leaves out.", ""]


def markdown(cases, command: str, plots: list[str], note: str = "", reference=None) -> str:
    n_points = int((experiment.martin_moyce_front().T <= metrics.FRONT_T_MAX).sum())
    a, a_large = cases[0].fronts[0][0].a, cases[0].scale.large.a
    limits = _limits(cases)
    parts = [
        "# Validation: the dam break of Martin & Moyce (1952) and the hydrostatic tank", "",
        f"Produced by `{command}`.", "",
        "## Verdicts", "", *[f"- {v}" for v in verdicts(cases, reference)], "",
        "## Dam break: the surge front", "",
        f"A column a = {a:g} m wide and 2a high at the back wall of a tank {dam_break.TANK_LENGTH:g}a "
        f"long, 2D, with the solver's derived defaults. mean |ΔZ| is over the experiment's {n_points} "
        f"points with T ≤ {metrics.FRONT_T_MAX} (both column widths). The simulated column is free at t = 0; "
        "the experiment's was held by a gate that took a finite time to clear. Each run's own time shift s "
        f"is fitted beside the error, a diagnostic of its timing: the s in [{metrics.SHIFTS[0]:g}, "
        f"{metrics.SHIFTS[-1]:g}] minimising mean |ΔZ| of Z_sim(T − s) against Z_exp(T) (s > 0: the "
        "simulation runs ahead by s). What is judged, per case (the verdicts and the convergence table): "
        "the distance from the converged front; the error at one release offset T0 common to all the "
        f"case's resolutions, fitted in [{metrics.RELEASE_OFFSETS[0]:g}, {metrics.RELEASE_OFFSETS[-1]:g}]; and "
        "the error unshifted. The front is the leading edge of the fluid connected to the column "
        f"(no gap wider than {measure.GAP_SPACINGS:g}Δx), plus Δx/2.", "",
        front_table(cases), "",
        "## Convergence", "",
        f"The same numbers by resolution, one row per solver and wall model. \"grows?\": whether mean |ΔZ| "
        f"rises by more than {metrics.REFINEMENT_TOLERANCE:g} (half a spacing at a/20) from one spacing to "
        "the next finer. Release T0: the one offset, common to the row's resolutions and within "
        f"[{metrics.RELEASE_OFFSETS[0]:g}, {metrics.RELEASE_OFFSETS[-1]:g}], that minimises the mean over "
        "them of mean |ΔZ| of Z_sim(T − T0) against Z_exp(T), in T and in milliseconds at the experiment's "
        f"scale; \"within {metrics.RELEASE_TARGET:g}?\": every resolution within it at T0 and not growing. "
        "s is each run's own fitted shift and the error at it; H the residual column height at the back "
        "wall (/a; 2 at the start) at two times. \"meets\": which of the three ways (the distance from "
        f"the converged front falls; within {metrics.RELEASE_TARGET:g} at T0; within "
        f"{metrics.FRONT_TARGET:.2f} unshifted, each not growing) the case meets.", "",
        convergence_table(cases, reference), "",
        *_reference_note(reference),
        *_lead(cases),
        f"The column height H(τ) at the back wall (the connected fluid within {dam_break.WALL_STRIP:g}a of "
        "it) is plotted for the simulations only: the reference data (Fig. 3 of the paper) hold the "
        "front, not the height.", "",
        "## Scale independence", "",
        f"The same dam break at a = {a_large:g} m. With derived defaults (h = 2Δx, c = 10 √(2g·2a), "
        "k = c², an artificial μ ∝ ρ0 h c, dt ∝ h/c) the dimensionless problem is the same but for the "
        "rounding of dt (three significant digits) and float32. The flow amplifies those (the curves "
        "agree to 1e-4 until T ≈ 1.4, then single particles part ways): the fronts agree to a fraction "
        "of a spacing Δx/a, the column height, where voids open at chaotic times, to a spacing or two.", "",
        scale_table(cases), "",
        "## Hydrostatic tank", "",
        f"Fluid D = {hydrostatic.DEPTH:g} m deep, settled for {hydrostatic.SETTLE_TIME:g} √(D/g) with "
        f"{hydrostatic.SETTLE_VISCOSITY_FACTOR['muller03']:g}× the derived viscosity for muller03, whose "
        "sound waves it damps (viscosity does nothing at rest; the others settle as they are), "
        "then the pressure in layers h thick, more than 2h from the free surface and the floor, against "
        "ρ0·g·depth, depth being the fluid at ρ0 above the particle per unit width (the weight its "
        "pressure carries at rest), and against what the solver's own discretisation predicts where that is not "
        "physical; \"at the walls\" is the same over the particles within Δx of the side walls. "
        "Surface, speed and density errors are at the end of the settling.", "",
        tank_table(cases), "",
    ]
    if limits:
        parts += ["## What limits each solver", "", *[f"- {text}" for text in limits], ""]
    if note:
        parts += [note, ""]
    parts += ["## Plots", "", *[f"![{p}]({p})" for p in plots], ""]
    return "\n".join(parts)


def results_json(cases, reference=None) -> str:
    out = []
    for c in cases:
        t, s = c.tank, c.scale
        out.append({
            "solver": c.solver, "boundary": c.boundary,
            "dam_break": [{
                "a": r.a, "resolution": r.resolution, "particles": r.particles, "dt": r.dt,
                "steps": r.steps, "wall_seconds": r.wall_seconds, "diverged": r.diverged,
                "mean_abs_dz": e and e.mean_abs_dz, "shift": e and e.shift,
                "mean_abs_dz_shifted": e and e.mean_abs_dz_shifted,
                "from_converged": metrics.to_reference(r, reference),
                "height": {f"{tau:g}": _num(r.height_at(tau)) for tau in dam_break.HEIGHT_TAUS},
                "front_speed": e and [{"window": w, "simulated": sim, "experiment": x} for w, sim, x in e.speeds],
                "T": r.T.tolist(), "Z": r.Z.tolist(), "tau": r.tau.tolist(), "H": r.H.tolist(),
            } for r, e in c.fronts],
            "front": _judgement_json(metrics.judge(c.fronts, reference, experiment.martin_moyce_front())),
            "scale": {"a": [s.small.a, s.large.a], "resolution": s.small.resolution,
                      **{k: _num(getattr(s, k)) for k in ("max_dz", "mean_dz", "max_dh", "mean_dh")}},
            "hydrostatic": {
                "resolution": t.resolution, "particles": t.particles, "steps": t.steps,
                "wall_seconds": t.wall_seconds, "diverged": t.diverged, "max_error": _num(t.max_error),
                "slope_ratio": _num(t.slope_ratio), "predicted_ratio": t.predicted_ratio,
                "settled_speed": _num(t.settled_speed), "surface": _num(t.surface),
                "layer_depth": t.layer_depth.tolist(), "layer_pressure": t.layer_pressure.tolist(),
                "wall_max_error": _num(t.wall_max_error), "wall_depth": t.wall_depth.tolist(),
                "wall_pressure": t.wall_pressure.tolist(),
                "t": t.t.tolist(), "mean_density_error": t.mean_density_error.tolist(),
                "max_density_error": t.max_density_error.tolist(),
            },
        })
    return json.dumps(out, indent=1)


def _judgement_json(judged) -> dict:
    """Which of the three ways (metrics.judge) the fronts meet (null: not judged), with the numbers."""
    release = judged.release
    return {
        "meets": judged.meets,
        "converged": {"met": judged.converged, "distances": dict(judged.distances)},
        "release_offset": release and {
            "met": release.met, "T0": release.offset, "milliseconds": release.milliseconds,
            "bounds": [float(metrics.RELEASE_OFFSETS[0]), float(metrics.RELEASE_OFFSETS[-1])],
            "target": metrics.RELEASE_TARGET, "mean_abs_dz": dict(release.errors)},
        "unshifted": {"met": judged.unshifted_met, "target": metrics.FRONT_TARGET,
                      "mean_abs_dz": dict(judged.unshifted)},
    }


def _num(x):
    return None if x is None or math.isnan(x) else x

"""`taichi-sph validate` at the CI size, checked against the experiment and against physics.

One validation run per (solver, boundary) (the dam break at a/20 to T = 3.8 for a = 0.057 m and
a = 1 m, the tank at D/20: 10-15 s for muller03 on 2 busy cores, kernels compiled cold) is shared by
every test of this module; the default solver runs once more, at a/40 (about 10 s), for the
refinement pair.
"""
import json
import math

import numpy as np
import pytest

from taichi_sph.config import resolve
from taichi_sph.config.keys import SOLVER_NAMES
from taichi_sph.solvers.dfsph_spec import viscous_terms
from taichi_sph.validation import (QUICK_UNTIL_T, NO_PLOTS, boundary_names, dam_break, experiment,
                                   hydrostatic, measure, metrics, plots, suite, validate, write)

from conftest import skip_or_fail

RESOLUTION = 20  # a/Δx and D/Δx: the coarsest of the report's three
# CI validates each solver with the walls it is meant for (the seed's reflecting walls for muller03,
# boundary particles for the others): each case costs three scenes' compilation and runs. The other
# combinations were measured with `taichi-sph validate --quick`; their numbers stay in EXPECTED.
CASES = [("muller03", "reflect"), ("pbf", "particles"), ("dfsph", "particles"), ("flip", "reflect")]
assert {s for s, _ in CASES} == set(SOLVER_NAMES) and {b for _, b in CASES} == set(boundary_names())

# What every solver must show at a/20, unless EXPECTED records otherwise for it.
TARGETS = {
    "front": metrics.FRONT_TARGET,  # the issue's: mean |ΔZ| against Martin & Moyce over T ≤ 3.3, unshifted
    "release": metrics.RELEASE_TARGET,  # the same at the fitted release offset T0 (issue 22)
    "front_speed": 0.10,  # ours: |dZ/dT / experiment − 1| over 0.8 ≤ T ≤ 3.3 (experiment: 1.14)
    "hydrostatic": hydrostatic.TARGET,  # the issue's: max over layers of |p / (ρ0 g depth) − 1|
    "pressure_ratio": 1.0,  # p / (ρ0 g depth) at rest: physical
}
# Per solver (or (solver, boundary)): where it differs from TARGETS, with where the number comes from.
EXPECTED = {
    "muller03": {
        # Front, measured at a/20 (taichi-sph validate --quick): mean |ΔZ| 0.039, dZ/dT 1.18 vs 1.14
        # (+3.5%): the targets hold here. NOT at the finer spacings, which CI does not run: 0.098 at
        # a/40 and 0.177 at a/80, where the front runs ahead (README, Validation).
        # Its pressure force is −κ∇p, κ = 0.443 at h = 2Δx (lattice.pressure_gradient_factor):
        # at rest p = ρ0 g d/κ = 2.26 ρ0 g d, so the physical 2% cannot hold (README, "Notes on the
        # seed's method"). Checked instead: every layer within 15% of ρ0 g d/κ. Measured (depth: the
        # fluid's weight above): 13% at D/20 and 6.8% at D/40, the slope 3% below at D/40: κ is the
        # ideal lattice's, and the settled particles are compressed and disordered, pressed flat
        # against the reflecting walls (tests/test_physics.py: 3.5% in a tank without walls' effect).
        "hydrostatic": 0.15,
        "pressure_ratio": "kappa",
    },
    # pbf and dfsph measured at a/20 and D/20 with boundary particles (`taichi-sph validate --quick`,
    # README, Validation): bounds are the measurement plus about 10%, so that a regression shows.
    "pbf": {
        # Since issue 22 a wall pushes with its share of λ_i once, not mirrored (solvers/pbf.py; the
        # 3D tank at rest stopped sloshing). Measured then (`taichi-sph validate --quick --solver pbf
        # --boundary particles`): front 0.107, shift +0.09, with the shift 0.070 (mirrored: 0.121,
        # +0.11, 0.047; no-slip walls); the release offset T0 = 0.09 leaves 0.070, past the 0.06 it met
        # (at the edge) before.
        "front": 0.13,
        "release": 0.077,
        # Its pressure is a by-product (−ρ0 Σλ/Δt², the corrections' stand-in): layers up to 1.185
        # ρ0 g d at D/20, slope 1.13 (mirrored: 0.98-1.14, max error 0.130): with the wall pushing
        # once, the floor's λ carries more of the column.
        "hydrostatic": 0.205,
    },
    # flip measured (`taichi-sph validate`, media/validation): its front is converged in the resolution
    # (0.336, 0.331, 0.321 at a/20, a/40, a/80) and runs ahead of the experiment by a fitted shift of
    # +0.29 to +0.31 (with it 0.035-0.041), 12% fast (dZ/dT 1.28): the converged 2D, inviscid, free-slip
    # front against what the experiment has and the model lacks (README, Validation). The tank meets
    # the physical 2% (0.0000 at D/20, D/40 and D/80, on grids off the lattice too: tests/test_flip.py).
    "flip": {
        "front": 0.35,  # 0.336 (0.312 before issue 20's separation)
        "front_speed": 0.15,  # 0.12
    },
    "dfsph": {
        # No-slip walls (boundary.friction = 1, with the artificial viscosity against the wall too):
        # 0.112, shift −0.01, dZ/dT 1.00 (−13%), with the shift 0.111 (taichi-sph validate, a/20).
        "front": 0.125,
        "release": 0.125,  # its own shift is −0.01: T0 = 0 (0 ≤ T0), the unshifted 0.112
        "front_speed": 0.15,
        # The tank meets the physical 2%: layers 1.005-1.010 ρ0 g d at D/20, 0.85% at the side walls
        # (averaged over every step of the last tenth; hydrostatic.AVERAGE_FRACTION says why).
    },
}


def expected(solver: str, boundary: str) -> dict:
    return {**TARGETS, **EXPECTED.get(solver, {}), **EXPECTED.get((solver, boundary), {})}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("validation")


@pytest.fixture(scope="module")
def run(out):
    return validate(str(out), resolutions=[RESOLUTION], until_T=QUICK_UNTIL_T, log=lambda *a: None,
                    pairs=CASES)


@pytest.fixture(scope="module")
def cases(run):
    return run[0]


def case_of(cases, solver, boundary):
    found = [c for c in cases if (c.solver, c.boundary) == (solver, boundary)]
    assert found, f"{solver} ({boundary}) was not run: the config refused it"
    return found[0]


def test_every_combination_runs(run):
    assert not run[1], run[1]


@pytest.mark.parametrize("solver,boundary", CASES)
def test_front_against_martin_moyce(cases, solver, boundary):
    c = case_of(cases, solver, boundary)
    assert not c.diverged, c.diverged
    run, errors = c.fronts[0]
    want = expected(solver, boundary)
    # The surge front moved (a solver that left the column standing is 2-3 off by T = 3.3)...
    assert run.Z[-1] > 4.0
    # ...and it follows the experiment, unshifted.
    assert errors.mean_abs_dz <= want["front"], errors
    (_, sim_speed, exp_speed), _ = errors.speeds
    assert abs(sim_speed / exp_speed - 1) <= want["front_speed"], (sim_speed, exp_speed)
    # A fitted shift can only improve the fit, and it is reported with its error.
    assert errors.mean_abs_dz_shifted <= errors.mean_abs_dz
    # The offset form: a release offset T0 within its bounds (0 among them, so never worse than
    # unshifted), the front within the target at it, and T0 in milliseconds at the experiment's a.
    release = metrics.release_fit(c.fronts, experiment.martin_moyce_front())
    assert metrics.RELEASE_OFFSETS[0] == 0.0 <= release.offset <= metrics.RELEASE_OFFSETS[-1] == 0.35
    (n, at_T0), = release.errors
    assert n == RESOLUTION and at_T0 <= errors.mean_abs_dz and at_T0 <= want["release"], release
    assert release.milliseconds == pytest.approx(1e3 * release.offset * math.sqrt(run.a / (2 * 9.81)))


@pytest.mark.parametrize("solver,boundary", CASES)
def test_hydrostatic_tank(cases, solver, boundary):
    tank = case_of(cases, solver, boundary).tank
    assert tank.diverged is None, tank.diverged
    assert tank.settled_speed < 0.05, "the tank has not settled: the comparison is void"
    assert len(tank.layer_depth) >= 3, "too few layers away from the surface and the floor"
    want = expected(solver, boundary)
    if want["pressure_ratio"] == "kappa":
        ratio = tank.predicted_ratio
        assert ratio == pytest.approx(2.26, abs=0.01)
    else:
        ratio = want["pressure_ratio"]
    assert tank.max_error_against(ratio) <= want["hydrostatic"], (tank.layer_ratio, ratio)
    if want["hydrostatic"] <= hydrostatic.TARGET:  # a solver that meets the target does so at the walls too
        assert tank.wall_max_error <= hydrostatic.TARGET, (tank.wall_depth, tank.wall_pressure)


# The refinement pair: the default solver's dam break again at a/40 (the a/20 run is the module's),
# to the same T. Measured: flip 0.312 at a/20, 0.311 at a/40 (0.314 at a/80, `taichi-sph validate`).
REFINED = 2 * RESOLUTION


@pytest.fixture(scope="module")
def refined(cases):
    c = case_of(cases, metrics.DEFAULT_SOLVER, "reflect")
    run = dam_break.run(suite.A_EXPERIMENT, REFINED, c.solver, c.boundary, QUICK_UNTIL_T)
    return c.fronts[0], (run, metrics.front_errors(run, experiment.martin_moyce_front()))


def test_the_default_solvers_front_error_does_not_grow_with_resolution(refined):
    (coarse, e_coarse), (fine, e_fine) = refined
    assert fine.resolution == 2 * coarse.resolution and fine.diverged is None
    # Unshifted, within the front's reading at a/20 (metrics.REFINEMENT_TOLERANCE: ±Δx/2).
    assert not metrics.grows([e_coarse.mean_abs_dz, e_fine.mean_abs_dz]), (e_coarse, e_fine)
    # The shape too: at its fitted shift the finer front is no worse (to the same tolerance).
    assert not metrics.grows([e_coarse.mean_abs_dz_shifted, e_fine.mean_abs_dz_shifted]), (e_coarse, e_fine)
    # And the two resolutions tell the same story: the curves agree to a spacing at a/20.
    assert metrics.to_reference(coarse, fine) <= 1.0 / RESOLUTION


def test_the_default_solver_meets_the_front_with_one_release_offset(refined):
    # Issue 22's target: flip within 0.06 of the experiment at every resolution at one offset T0
    # common to them, not growing (measured with `taichi-sph validate`: T0 = 0.29, 15.6 ms; 0.041,
    # 0.039, 0.036 at a/20, a/40, a/80). Unshifted (T0 = 0, the control) the same fronts miss it.
    data = experiment.martin_moyce_front()
    release = metrics.release_fit(list(refined), data)
    assert release.met and [n for n, _ in release.errors] == [RESOLUTION, REFINED], release
    assert release.offset > 0.0
    unshifted = [metrics.mean_abs_dz(run.T, run.Z, data.T, data.Z) for run, _ in refined]
    assert max(unshifted) > metrics.RELEASE_TARGET, unshifted


def test_the_release_offset_is_one_bounded_fit_common_to_the_resolutions():
    # Fronts that are the experiment's curve run ahead by 0.16, 0.24 and 0.2 (a/20, a/40, a/80): each
    # run's own shift differs, the common T0 (least mean error over the three) is the median lead, and
    # all three are within the target at it, not growing.
    T = np.linspace(0, 4, 401)
    curve = lambda t: 1 + 0.3 * t**2  # noqa: E731
    T_exp = np.array([0.8, 1.2, 1.6, 2.3, 2.9, 3.3, 3.6])
    data = experiment.FrontData(np.full(len(T_exp), 2.25), T_exp, curve(T_exp))

    def fronts(*curves):
        runs = [dam_break.DamBreakRun("flip", "reflect", 0.057, n, 0, 0.0, T=T, Z=z)
                for n, z in zip((20, 40, 80), curves)]
        return [(r, metrics.front_errors(r, data)) for r in runs]

    ahead = fronts(curve(T + 0.16), curve(T + 0.24), curve(T + 0.2))
    assert [e.shift for _, e in ahead] == [pytest.approx(s) for s in (0.16, 0.24, 0.2)]
    release = metrics.release_fit(ahead, data)
    assert release.offset == pytest.approx(0.2) and release.met, release
    assert 0.0 < release.errors[0][1] <= metrics.RELEASE_TARGET and release.errors[2][1] < 1e-9
    assert release.milliseconds == pytest.approx(1e3 * 0.2 * math.sqrt(0.057 / (2 * 9.81)))
    # Bounded: a front 0.5 ahead gets T0 = 0.35 and misses; one behind gets 0 (no negative release).
    assert metrics.release_fit(fronts(curve(T + 0.5)), data).offset == pytest.approx(0.35)
    assert not metrics.release_fit(fronts(curve(T + 0.5)), data).met
    assert metrics.release_fit(fronts(curve(T - 0.2)), data).offset == 0.0
    # Controls: an error that grows with resolution, or a shape no offset fixes, is not met.
    growing = metrics.release_fit(fronts(curve(T + 0.2), curve(T + 0.2), curve(T + 0.2) + 0.05), data)
    assert [e for _, e in growing.errors] == [pytest.approx(0), pytest.approx(0), pytest.approx(0.05)]
    assert not growing.met
    assert not metrics.release_fit(fronts(curve(T + 0.2) + 0.2 * np.sin(4 * T)), data).met
    # A front that covers no error window is not judged.
    short = dam_break.DamBreakRun("flip", "reflect", 0.057, 20, 0, 0.0, T=T[:20], Z=curve(T[:20]))
    assert metrics.release_fit([(short, None)], data) is None


def test_the_report_gives_each_fronts_distance_from_the_converged_one(cases, refined, tmp_path, monkeypatch):
    # The a/40 front stands in for the converged one (suite.REFERENCE_RESOLUTION) here.
    monkeypatch.setattr(plots, "available", lambda: False)
    _, (fine, _) = refined
    lines = []
    write(cases, str(tmp_path), "test", log=lines.append, reference=fine)
    text = (tmp_path / "report.md").read_text()
    assert "from converged, a/20" in text and f"against the converged front, {fine.label}" in text
    results = json.loads((tmp_path / "results.json").read_text())
    for c, r in zip(cases, results):
        distance = metrics.to_reference(c.fronts[0][0], fine)
        assert r["dam_break"][0]["from_converged"] == pytest.approx(distance)
        assert f"| {c.solver} | {c.boundary} | " in text and f" | {distance:.3f} | " in text
        # Which of the three ways each case meets, with the release offset's numbers.
        judged = metrics.judge(c.fronts, fine, experiment.martin_moyce_front())
        assert r["front"]["meets"] == judged.meets
        assert r["front"]["release_offset"]["T0"] == judged.release.offset
        assert r["front"]["release_offset"]["milliseconds"] == pytest.approx(judged.release.milliseconds)
        assert r["front"]["unshifted"]["met"] == judged.unshifted_met
        verdict = [line for line in lines if line.startswith("front, ") and f" {c.name}: " in line]
        assert len(verdict) == 1 and f"{len(judged.meets)} of the 3 ways met" in verdict[0], verdict
        assert f"release offset T0 = {judged.release.offset:.2f} ({judged.release.milliseconds:.1f} ms" in verdict[0]
    assert "release T0 (ms)" in text
    assert any(line.startswith("front against the converged one") for line in lines)


def test_approach_to_the_converged_front_is_seen_where_it_happens():
    # validate's numbers (README, Validation): dfsph's distances fall; flip's reach the reading at a/40.
    assert metrics.falls([(20, 0.249), (40, 0.143), (80, 0.085)])
    assert metrics.falls([(20, 0.013), (40, 0.0043), (80, 0.0044)])  # a/80 reads the front to 0.006
    assert not metrics.falls([(20, 0.10), (40, 0.12)]) and not metrics.falls([(20, 0.2), (40, 0.1), (80, 0.11)])


def test_distance_from_the_converged_front_is_over_the_error_window():
    T = np.arange(0, 4.0001, 0.05)
    ref = dam_break.DamBreakRun("flip", "reflect", 0.057, 160, 0, 0.0, T=T, Z=1 + T)
    run = dam_break.DamBreakRun("dfsph", "reflect", 0.057, 20, 0, 0.0, T=T, Z=1 + T + 0.1 * (T > 0))
    inside = (T <= metrics.FRONT_T_MAX).sum()
    assert metrics.to_reference(run, ref) == pytest.approx(0.1 * (inside - 1) / inside)  # Z(0) = 1 in both
    run.Z[T > metrics.FRONT_T_MAX] += 5.0  # beyond the window: not counted
    assert metrics.to_reference(run, ref) == pytest.approx(0.1 * (inside - 1) / inside)
    short = dam_break.DamBreakRun("dfsph", "reflect", 0.057, 20, 0, 0.0, T=T[:20], Z=1 + T[:20])
    assert metrics.to_reference(short, ref) is None and metrics.to_reference(run, None) is None
    # Only a convergence study, coarser than the converged front, runs it.
    assert suite.reference_run([RESOLUTION]) is None and suite.reference_run([20, suite.REFERENCE_RESOLUTION]) is None


def test_growth_is_seen_where_it_happens():
    # muller03's fronts (README, Validation: 0.039, 0.098, 0.177 at a/20, a/40, a/80) grow; a flat
    # series with noise under the front's reading does not.
    assert metrics.grows([0.039, 0.098, 0.177])
    assert not metrics.grows([0.312, 0.311, 0.314])
    assert metrics.grows([0.30, 0.30 + 1.5 * metrics.REFINEMENT_TOLERANCE])


def dimensionless(cfg) -> dict:
    """The derived values in units of a, g and ρ0."""
    a, g, rho0 = cfg["block"][0]["upper"][0], 9.81, cfg["fluid"]["rest_density"]
    fluid = cfg["fluid"]
    out = {"h": fluid["smoothing_radius"] / a, "dt": cfg["simulation"]["dt"] * math.sqrt(g / a)}
    out["substeps"] = round(1.0 / (60.0 * cfg["simulation"]["dt"]))  # per 1/60 s (not scale-free)
    if "stiffness" in fluid:
        out["k"] = fluid["stiffness"] / (g * a)
    if cfg["simulation"]["solver"] == "dfsph":
        # Its μ is water's, a physical constant (the Reynolds number grows with a, as it must); its
        # stabilising viscosity is the derived, scale-free one.
        assert fluid["viscosity"] == 1e-3
        out["nu_stabilising"] = viscous_terms(cfg.values)["monaghan"] / (a * math.sqrt(g * a))
    elif "viscosity" in fluid:
        out["mu"] = fluid["viscosity"] / (rho0 * a * math.sqrt(g * a))
    return out


@pytest.mark.parametrize("solver,boundary", CASES)
def test_derived_defaults_are_free_of_the_length_scale(solver, boundary):
    # The derived h, k, μ and dt in units of a, g and ρ0 are the same at a = 0.057 m and 1 m, up to
    # their rounding (params shown with 4 significant digits, dt with 3: at most 0.5%).
    small, large = (dimensionless(resolve(dam_break.scene(a, RESOLUTION, solver, boundary)))
                    for a in (suite.A_EXPERIMENT, suite.A_LARGE))
    assert small.keys() == large.keys()
    for key in small.keys() - {"substeps"}:
        rel = 5e-3
        if key == "dt" and solver in ("pbf", "dfsph"):
            # Their step is snapped to a whole number n of steps per 1/60 s (config.scales.frame_substep),
            # which moves it by up to 1/n: n = 7 at a = 1 m. The scale-free step before snapping is
            # what must agree; the snapped one within that rounding.
            rel = max(rel, 1.0 / large["substeps"])
        assert large[key] == pytest.approx(small[key], rel=rel), key


# The curves at a = 0.057 m and a = 1 m (a/20, T ≤ 3.8), the large one at the small one's step in
# units of √(a/g) (suite.same_step): the same dimensionless problem but for float32, and SPH amplifies
# such differences once single particles part ways at the front (T ≈ 2). So the check is in two parts:
# - the collapse (T ≤ COLLAPSE_T), where the two runs are the same flow to rounding: max |ΔZ| within
#   0.2 Δx/a. Measured (AMD EPYC): muller03 0.0019, pbf 0.00005, dfsph 0.00024, flip 0 (0.2 Δx/a = 0.01);
# - the whole run, by means, which average over the chaotic part rather than pick its worst instant:
#   mean |ΔZ| within 0.5 Δx/a (muller03 0.011, pbf 0.007, dfsph 0.002, flip 0: 0.025), mean |ΔH|
#   within 2 Δx/a (muller03 0.051: voids open in the column at the wall at chaotic times, nothing holds
#   the fluid together; the others ≤ 0.006: 0.1).
# With their own derived steps pbf's and dfsph's runs were another problem (snapped to a whole number
# of steps per 1/60 s, 10% apart): pbf's fronts parted by mean 0.057-0.063, past any bound that would
# catch a leak. The next test is the control: a scale that leaks in fails both parts.
COLLAPSE_T = 1.5
SCALE_BOUNDS = {"collapse_max_dz": 0.2, "mean_dz": 0.5, "mean_dh": 2.0}


def collapse_max_dz(s) -> float:
    """max |ΔZ| of a suite.ScaleCheck over T ≤ COLLAPSE_T."""
    early = s.small.T <= COLLAPSE_T
    assert s.large.T[-1] >= COLLAPSE_T and early.sum() >= 10
    return float(np.abs(s.small.Z[early] - np.interp(s.small.T[early], s.large.T, s.large.Z)).max())


def scale_measures(s) -> dict:
    return {"collapse_max_dz": collapse_max_dz(s), "mean_dz": s.mean_dz, "mean_dh": s.mean_dh}


@pytest.mark.parametrize("solver,boundary", CASES)
def test_results_do_not_depend_on_the_length_scale(cases, solver, boundary):
    s = case_of(cases, solver, boundary).scale
    assert s.small.a != s.large.a and s.small.resolution == s.large.resolution
    assert s.large.dt == pytest.approx(suite.same_step(s.small.dt), rel=1e-6)
    measured = scale_measures(s)
    for key, spacings in SCALE_BOUNDS.items():
        assert measured[key] <= spacings / RESOLUTION, (key, measured)


def test_the_scale_check_sees_a_scale_that_leaks_in(cases):
    # The a = 1 m dam break given the a = 0.057 m stiffness (not rescaled: a sound speed 4.2 times
    # too low) must fail both parts of the check above (measured: max |ΔZ| 0.083 over the collapse,
    # mean |ΔZ| 0.095).
    small = case_of(cases, "muller03", "reflect").scale.small
    k_small = resolve(dam_break.scene(suite.A_EXPERIMENT, RESOLUTION, "muller03", "reflect"))["fluid"]["stiffness"]
    sim = dam_break.build(suite.A_LARGE, RESOLUTION, "muller03", "reflect", suite.same_step(small.dt))
    sim.set("fluid.stiffness", k_small)
    leaked = scale_measures(suite.compare_scales(small, dam_break.sample(sim, suite.A_LARGE, QUICK_UNTIL_T)))
    assert leaked["collapse_max_dz"] > SCALE_BOUNDS["collapse_max_dz"] / RESOLUTION, leaked
    assert leaked["mean_dz"] > SCALE_BOUNDS["mean_dz"] / RESOLUTION, leaked


def test_the_column_starts_exactly_a_by_2a(cases):
    # The lattice is cell-centred: the edges are half a spacing beyond the outer particles.
    run = cases[0].fronts[0][0]
    assert run.Z[0] == pytest.approx(1.0, abs=1e-6) and run.H[0] == pytest.approx(2.0, abs=1e-6)
    assert run.T[0] == 0.0 and run.T[-1] >= QUICK_UNTIL_T


def test_front_ignores_spray_but_follows_the_fluid():
    dx = 0.01
    body = np.stack(np.meshgrid(np.arange(0.5, 30) * dx, np.arange(0.5, 5) * dx), -1).reshape(-1, 2)
    assert measure.surge_front(body, dx) == pytest.approx(0.30)
    last = 0.295  # the outermost particle; the edge is half a spacing beyond it
    near = np.vstack([body, [[last + 2.5 * dx, 0.005]]])  # within the gap of 3 spacings: fluid
    assert measure.surge_front(near, dx) == pytest.approx(last + 3 * dx)
    droplet = np.vstack([body, [[last + 4 * dx, 0.005]]])  # 4 spacings ahead: spray
    assert measure.surge_front(droplet, dx) == pytest.approx(0.30)
    # The column height is read at the back wall only.
    strip = 2 * dx
    assert measure.column_height(np.vstack([body, [[0.2, 0.2]]]), dx, strip) == pytest.approx(0.05)
    assert measure.column_height(np.vstack([body, [[0.005, 0.2]]]), dx, strip) == pytest.approx(0.05)
    assert measure.column_height(np.vstack([body, [[0.005, 0.07]]]), dx, strip) == pytest.approx(0.075)


def test_time_shift_is_found_and_reported_separately():
    # A simulation that is the experiment's curve delayed by 0.2: unshifted it is off, the fitted
    # shift is −0.2 (s > 0 would mean the simulation runs ahead) and then it matches.
    T = np.linspace(0, 4, 401)
    curve = lambda t: 1 + 0.3 * t**2  # noqa: E731
    T_exp = np.array([0.8, 1.2, 1.6, 2.3, 2.9, 3.3, 3.6])
    shift, err = metrics.best_shift(T, curve(T - 0.2), T_exp, curve(T_exp))
    assert shift == pytest.approx(-0.2) and err < 1e-3
    assert metrics.mean_abs_dz(T, curve(T - 0.2), T_exp, curve(T_exp)) > 0.2


def test_experiment_data_are_the_reference():
    data = experiment.martin_moyce_front()
    assert len(data.T) == 25 and set(data.width_inch) == {1.125, 2.25}
    assert int((data.T <= metrics.FRONT_T_MAX).sum()) == 9
    assert data.Z.max() == pytest.approx(13.97)


def test_report_holds_the_numbers(cases, out):
    text = (out / "report.md").read_text()
    results = json.loads((out / "results.json").read_text())
    for c, r in zip(cases, results):
        run, errors = c.fronts[0]
        row = f"| {c.solver} | {c.boundary} | {run.resolution} | {run.particles} | {errors.mean_abs_dz:.3f} | "
        assert row in text
        assert r["dam_break"][0]["mean_abs_dz"] == pytest.approx(errors.mean_abs_dz)
        assert r["hydrostatic"]["max_error"] == pytest.approx(c.tank.max_error)
        assert len(r["dam_break"][0]["T"]) == len(run.T)
    assert "hydrostatic:" in text and "front: best is" in text


def test_plots_are_drawn(cases, out):
    if not plots.available():
        skip_or_fail("matplotlib is not installed (the `validate` extra)")
    import imageio.v3 as iio

    for name in ("dam_break.png", "dam_break_convergence.png", "hydrostatic.png"):
        image = iio.imread(out / name)
        assert image.shape[0] > 300 and image.shape[1] > 600
        assert image[..., :3].std() > 10, f"{name} is blank"
        assert f"]({name})" in (out / "report.md").read_text()


def test_without_matplotlib_the_numbers_are_still_written(cases, tmp_path, monkeypatch):
    monkeypatch.setattr(plots, "available", lambda: False)
    lines = []
    assert write(cases, str(tmp_path), "test", log=lines.append) == []
    assert NO_PLOTS in (tmp_path / "report.md").read_text()
    assert any(NO_PLOTS in line for line in lines)
    assert json.loads((tmp_path / "results.json").read_text())[0]["solver"] == cases[0].solver
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("flags,message", [
    (["--solver", "nosuch"], "error: --solver: expected one of muller03"),
    (["--boundary", "nosuch"], "error: --boundary: expected one of reflect"),
    (["--resolution", "2"], "error: --resolution: expected a resolution a/Δx ≥ 4"),
    (["--resolution", "100000000"], "error: --resolution: expected a resolution a/Δx ≥ 4 and ≤ 2000"),
    (["--until", "nan"], "error: --until: expected a dimensionless time T ≥ 0.001"),
    (["--until", "inf"], "error: --until: expected a dimensionless time T ≥ 0.001"),
])
def test_bad_flags_are_one_error_line(capsys, tmp_path, flags, message):
    from taichi_sph.cli import main

    assert main(["validate", *flags, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message), err
    assert not (tmp_path / "out").exists(), "nothing is written before the flags are checked"


def test_front_error_is_measured_on_the_window(cases):
    # The table's number is the mean over the experiment's 9 points with T ≤ 3.3, recomputed here.
    run, errors = cases[0].fronts[0]
    data = experiment.martin_moyce_front()
    keep = data.T <= 3.3
    manual = np.mean([abs(np.interp(t, run.T, run.Z) - z) for t, z in zip(data.T[keep], data.Z[keep])])
    assert errors.mean_abs_dz == pytest.approx(manual)
    assert math.isfinite(errors.shift) and abs(errors.shift) <= 0.5


@pytest.mark.parametrize("solver,boundary", [("dfsph", "particles")])  # pbf's pressure is a by-product
def test_pressure_next_to_the_floor_is_hydrostatic_with_boundary_particles(cases, solver, boundary):
    # Issue 6: with boundary particles the pressure next to the wall is within 5% of ρ0·g·depth
    # (measured 0.9% at D/20). The bottom row of particles, time-averaged over the last tenth.
    tank = case_of(cases, solver, boundary).tank
    floor = tank.height < hydrostatic.DEPTH / RESOLUTION
    assert floor.sum() >= RESOLUTION - 2
    assert tank.pressure[floor].mean() == pytest.approx(tank.reference * tank.depth[floor].mean(), rel=0.05)

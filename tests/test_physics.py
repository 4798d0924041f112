"""What must hold for every solver: momentum, containment; and muller03's hydrostatics, in 2D and 3D."""
import math

import numpy as np
import pytest

from taichi_sph.config import resolve
from taichi_sph.lattice import pressure_gradient_factor

from scenes import scene, settled_pressure, simulation

SOLVERS = ("muller03", "pbf", "dfsph")
# How much of the impulse the particles exchanged may be left over in the total momentum. muller03 and
# dfsph exchange pairwise-antisymmetric forces: what is left is f32 round-off. pbf's corrections are
# pairwise antisymmetric too, over the pairs the grid finds; but it finds them once per step (as the
# paper does), so a pair at distance ≈ h that the corrections move across a cell boundary is seen from
# one side only, and its tiny ∇W there is not returned: measured 4e-6 in 2D. (Its vorticity
# confinement is an external force and is switched off here.)
MOMENTUM_DRIFT = {"muller03": 1e-6, "dfsph": 1e-6, "pbf": 2e-5}


def blob_raw(dim, solver="muller03"):
    lo, hi = [0.4] * dim, [0.6] * dim
    spacing = 0.01 if dim == 2 else 0.02
    raw = scene(dim, [{"lower": lo, "upper": hi}], simulation__gravity=[0.0] * dim,
                fluid__spacing=spacing, domain__upper=[1.0] * dim, simulation__solver=solver)
    if solver == "pbf":
        raw["pbf"] = {"vorticity": 0.0}
    return raw


def blob(dim, solver="muller03"):
    """A disturbed blob in zero gravity, far from every wall."""
    spacing = 0.01 if dim == 2 else 0.02
    sim = simulation(blob_raw(dim, solver))
    rng = np.random.default_rng(dim)
    x0, v0 = sim.initial
    x0 = x0 + rng.uniform(-0.25, 0.25, x0.shape).astype(np.float32) * spacing
    v0 = rng.normal(0.0, 0.5, v0.shape).astype(np.float32)
    sim.initial = (x0, v0)
    sim.reset()
    return sim


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("dim", [2, 3])
def test_momentum_is_conserved(dim, solver):
    # Newton's third law: the pair forces cancel, so with no gravity and no wall touched the total
    # momentum stays what it was, up to float round-off (MOMENTUM_DRIFT). Every solver covers the
    # time muller03 covers in 200 steps.
    sim = blob(dim, solver)
    m = sim.solver.mass
    v0 = sim.initial[1].astype(np.float64)
    p0 = m * v0.sum(0)
    sim.advance_to(200 * resolve(blob_raw(dim), source="<test>")["simulation"]["dt"])
    state = sim.state()
    v1 = state["v"].astype(np.float64)
    x = state["x"]
    assert x.min() > 0.05 and x.max() < 0.95, "the blob touched a wall: the test is void"
    # Internal forces did act (a solver without forces would pass the momentum check trivially)...
    impulse = m * np.abs(v1 - v0).sum()
    assert impulse > 0.5 * m * np.abs(v0).sum()
    # ...and they summed to nothing: the drift is a millionth of the impulse they exchanged.
    drift = np.abs(m * v1.sum(0) - p0).max()
    assert drift < MOMENTUM_DRIFT[solver] * impulse, (drift, impulse)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("dim,steps", [(2, 4000), (3, 1500)])
def test_violent_splash_stays_in_the_box(dim, steps, solver):
    # A block thrown at a corner at 4 m/s, under gravity, for thousands of muller03 steps (the other
    # solvers cover the same time, in their own steps).
    up = [1.0, 0.6, 0.5][:dim]
    block = {"lower": [0.5 * u for u in up], "upper": [0.5 * u + 0.15 for u in up],
             "velocity": [4.0, 3.0, -2.0][:dim]}
    spacing = 0.006 if dim == 2 else 0.015
    raw = scene(dim, [block], fluid__spacing=spacing, domain__upper=up, boundary__restitution=0.8)
    duration = steps * resolve(raw, source="<test>")["simulation"]["dt"]
    raw["simulation"]["solver"] = solver
    sim = simulation(raw)
    lower, upper = np.array([0.0] * dim), np.array(up)
    travelled = 0.0
    start = sim.state()["x"]
    for k in range(steps // 100):
        sim.advance_to((k + 1) * duration / (steps // 100))
        sim.check()  # raises Diverged on a non-finite value or a particle outside
        x = sim.state()["x"]
        assert len(x) == len(start), "a particle was lost"
        assert np.all(x >= lower) and np.all(x <= upper)
        travelled = max(travelled, np.abs(x - start).max())
    assert travelled > 0.3 * min(up), "the splash never happened"


# The tank after `settle` seconds still rings: its pressure swings ±25% (2D) about the hydrostatic
# one with a period of about 0.5 s, and its surface sloshes. One instant of that is one phase of
# the swing, and which phase a run lands on moves from one CPU to another (6.2% on an AMD EPYC
# against 3.5% on a Xeon). What does not move: each particle's pressure averaged over the second half
# of the settling (every 5 ms), and its slope against height (a fit, so the sloshing surface is not
# the depth's zero). Measured: the fitted κ·slope 2.1-2.6% above ρ0 g (2D, with and without
# TI_FAST_MATH=0, and over 1.5-3 s), 2.6% (3D); layers within 4.2% of the fitted line.
HYDROSTATIC_CASES = [(2, 0.01, 0.4, 2.0, 1.0), (3, 0.0125, 0.2, 1.2, 1.0),
                     # The control: a weight 12% short (as a pressure force 12% too strong would
                     # give) must fail the check.
                     pytest.param(2, 0.01, 0.4, 2.0, 0.88, id="control-light-weight")]


def hydrostatic_errors(dim, spacing, h, p, y):
    """κ·(−dp/dy)/(ρ0 g) − 1 of the interior's fitted line, and each layer's κ p/(ρ0 g d) − 1, d the
    depth below the line's zero."""
    g, rho0 = 9.81, 1000.0
    depth = y.max() - y
    interior = (depth > 2 * h) & (depth < depth.max() - 2 * h)  # away from surface and floor
    kappa = pressure_gradient_factor(dim, spacing, h)
    b, a = np.polyfit(y[interior], p[interior], 1)  # p = a + b y
    slope_error = -kappa * b / (rho0 * g) - 1
    d = -a / b - y
    # Linear, layer by layer: single particles scatter by ~10% (SPH density noise), layers one h thick
    # do not.
    edges = np.arange(2 * h, depth.max() - 2 * h, h)
    layers = [float(kappa * p[L].mean() / (rho0 * g * d[L].mean()) - 1)
              for L in ((depth >= lo) & (depth < hi) for lo, hi in zip(edges[:-1], edges[1:]))]
    return float(slope_error), layers


@pytest.mark.parametrize("dim,spacing,tank,settle,weight", HYDROSTATIC_CASES)
def test_hydrostatic_pressure(dim, spacing, tank, settle, weight):
    # A tank at rest: p must grow linearly with depth, with the slope the seed's method predicts.
    #
    # The seed's symmetric force −Σ V_j (p_i + p_j)/2 ∇W_ij is −½∇p in the continuum (the average
    # halves the gradient of Σ V_j p_j ∇W_ij), and on the h = 2Δx lattice the spiky gradient sum
    # falls short by another 11% (2D) or 4% (3D). So at rest κ ∇p = ρ0 g with κ ≈ 0.44 (2D) / 0.48
    # (3D): the seed's p = k(ρ − ρ0) is about 2.2× the physical ρ0 g d. The test checks κ·p against
    # ρ0 g d within 6%: the settled particles are ~1% compressed and no longer on the ideal lattice
    # on which κ is computed (measured above).
    h = 2 * spacing
    up = [tank, 1.5 * tank, tank][:dim]
    box = {"lower": [0.0] * dim, "upper": [tank] * dim}
    # Ten times the default viscosity damps the sloshing so the tank settles within a second or two.
    sim = simulation(scene(dim, [box], fluid__spacing=spacing, domain__upper=up))
    sim.solver.set("fluid.viscosity", 10 * sim.config["fluid"]["viscosity"])
    if weight != 1.0:
        sim.solver.set("simulation.gravity", [0.0, -9.81 * weight, 0.0][:dim])
    p, y = settled_pressure(sim, settle)
    assert sim.check()["max_speed"] < 0.05 * math.sqrt(9.81 * tank), "the tank has not settled"
    slope_error, layers = hydrostatic_errors(dim, spacing, h, p, y)
    holds = abs(slope_error) < 0.06 and all(abs(e) < 0.06 for e in layers)
    assert holds == (weight == 1.0), (slope_error, layers)

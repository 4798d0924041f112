"""pbf and dfsph: a tank at rest is (nearly) incompressible, and dfsph's pressure is hydrostatic.

(Momentum and containment for every solver: tests/test_physics.py.)
"""
import numpy as np
import pytest

from scenes import scene, simulation

SPACING, TANK = 0.01, 0.4  # 40 particles deep
RHO0, G = 1000.0, 9.81


@pytest.fixture(scope="module", params=["pbf", "dfsph"])
def resting_tank(request):
    """A tank on boundary particles, settled for 1 s, then sampled for 1 s: per-sample density
    errors, and the time-averaged pressure and height of every particle."""
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [TANK, TANK]}], fluid__spacing=SPACING,
                domain__upper=[TANK, 1.5 * TANK], boundary__method="particles",
                simulation__solver=request.param)
    sim = simulation(raw)
    sim.advance_to(1.0)
    errors, speeds, p, y = [], [], 0.0, 0.0
    samples = 50
    for k in range(samples):
        sim.advance_to(1.0 + (k + 1) / samples)
        stats = sim.check()
        errors.append((stats["mean_density_error"], stats["max_density_error"]))
        state = sim.state()
        speed = np.linalg.norm(state["v"], axis=1)
        speeds.append((np.sqrt((speed ** 2).mean()), speed.max()))
        p, y = p + state["pressure"] / samples, y + state["x"][:, 1] / samples
    return request.param, np.array(errors), p, y, np.array(speeds)


def test_tank_at_rest_stays_at_rest_density(resting_tank):
    # The CONTRACT's density error (compression only), at the derived dt and the default iterations.
    solver, errors, _, _, speeds = resting_tank
    assert errors[:, 0].max() < 0.01, solver
    assert errors[:, 1].max() < 0.03, solver
    # At rest: the bulk barely moves (rms), and no particle is thrown (max, over every sample). PBF's
    # few Jacobi iterations leave a flicker of single particles at up to ~0.2 m/s (measured 0.21,
    # rms 0.02); a sloshing or exploding tank moves at ~sqrt(g D) = 2 m/s.
    scale = np.sqrt(G * TANK)
    assert speeds[:, 0].max() < 0.02 * scale, f"{solver}: the tank is not at rest"
    assert speeds[:, 1].max() < 0.15 * scale, f"{solver}: a particle was thrown"


@pytest.mark.parametrize("resting_tank", ["dfsph"], indirect=True)  # pbf's pressure is a by-product
def test_dfsph_pressure_next_to_the_floor_is_hydrostatic(resting_tank):
    # DFSPH's pressure is what holds the fluid up: next to the floor it must be ρ0 g d, d the depth
    # below the free surface. Particles stand for cells of side Δx, so the surface is Δx/2 above the
    # top row. Time-averaged over 1 s: a single step's pressure is only converged to the tolerance.
    _, _, p, y, _ = resting_tank
    surface = y.max() + 0.5 * SPACING
    floor_row = y < SPACING
    depth = surface - y[floor_row].mean()
    assert p[floor_row].mean() == pytest.approx(RHO0 * G * depth, rel=0.05)
    # And so is the pressure all the way down, layer by layer (one h thick): not only at the floor.
    h = 2 * SPACING
    for lo in np.arange(2 * h, TANK - h, h):
        layer = (surface - y >= lo) & (surface - y < lo + h)
        assert p[layer].mean() == pytest.approx(RHO0 * G * (surface - y[layer]).mean(), rel=0.05), lo

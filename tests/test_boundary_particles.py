"""Boundary particles (Akinci et al. 2012): volumes, neighbour search, density and pressure at a wall."""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_sph.boundary.particles import BoundaryParticles, sample
from taichi_sph.config import resolve
from taichi_sph.kernels import SmoothingKernels
from taichi_sph.lattice import poly6_host

from scenes import scene, settled_pressure, simulation

SPACING = 0.01
SOLVERS = ("muller03", "pbf", "dfsph")


def tank(solver, method="particles", dim=2, **sections):
    up = [0.3, 0.4, 0.2][:dim]
    raw = scene(dim, [{"lower": [0.0] * dim, "upper": [0.2, 0.2, 0.2][:dim]}], fluid__spacing=SPACING,
                domain__upper=up, boundary__method=method, simulation__solver=solver, **sections)
    return simulation(raw)


@pytest.fixture(scope="module", params=SOLVERS)
def lattice_tank(request):
    """A block of fluid in a corner of its container, not yet moved: the initial lattice."""
    return request.param, tank(request.param), tank(request.param, method="reflect")


def test_flat_wall_particles_weigh_a_fluid_particle(lattice_tank):
    # Ψ_b = m Σ_flat / Σ_k W_bk: a particle of a flat wall stands for exactly one fluid particle; where
    # the sampling is crowded (the corners of the box) each weighs less, never nothing.
    solver, sim, _ = lattice_tank
    bp = sim.boundary.particles
    psi, x = bp.psi.to_numpy(), bp.x.to_numpy()
    m = sim.solver.mass
    mid_floor = (np.abs(x[:, 1] + 0.5 * SPACING) < 1e-6) & (x[:, 0] > 0.05) & (x[:, 0] < 0.25)
    assert mid_floor.sum() > 10
    np.testing.assert_allclose(psi[mid_floor], m, rtol=1e-5)
    assert psi.min() > 0.5 * m and psi.max() < m * (1 + 1e-5)
    near_corner = np.linalg.norm(x - [-0.5 * SPACING, -0.5 * SPACING], axis=1) < 2 * SPACING
    assert psi[near_corner].min() < 0.99 * m


def test_density_next_to_a_wall_is_rest_density(lattice_tank):
    # The missing half of a wall particle's neighbourhood is made up by the wall: the lattice rows
    # touching the floor and the side wall have ρ0 within 0.3% (the corner particle: 2%), where
    # reflecting walls leave them 16% short or more.
    solver, sim, reflect = lattice_tank
    for s, wanted in ((sim, "exact"), (reflect, "short")):
        state = s.state()
        x, rho = state["x"], state["density"]
        # Rows on a wall, more than h from the block's free top and side.
        next_to_wall = ((x[:, 1] < SPACING) | (x[:, 0] < SPACING)) & (x[:, 0] < 0.17) & (x[:, 1] < 0.17)
        assert next_to_wall.sum() > 30
        if wanted == "exact":
            np.testing.assert_allclose(rho[next_to_wall], 1000.0, rtol=0.02)
            not_corner = next_to_wall & ((x[:, 0] > SPACING) | (x[:, 1] > SPACING))
            np.testing.assert_allclose(rho[not_corner], 1000.0, rtol=3e-3)
        else:
            assert rho[next_to_wall].max() < 0.85 * 1000.0


@ti.data_oriented
class Probe:
    """The boundary particles (by position) that BoundaryParticles.for_each_neighbor finds."""

    def __init__(self, bp, points):
        self.bp = bp
        self.q = ti.Vector.field(bp.dim, ti.f32, len(points))
        self.q.from_numpy(points.astype(np.float32))
        self.count = ti.field(ti.i32, len(points))
        self.found = ti.Vector.field(bp.dim, ti.f32, (len(points), 64))

    @ti.func
    def _record(self, i, b, rib, r2, row: ti.template()):
        k = self.count[row]
        self.found[row, k] = self.bp.x[b]
        self.count[row] = k + 1

    @ti.kernel
    def collect(self):
        for i in range(self.q.shape[0]):
            self.count[i] = 0
            self.bp.for_each_neighbor(i, self.q[i], self._record, i)


def test_boundary_neighbour_search_equals_brute_force():
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.2, 0.2]}], fluid__spacing=SPACING,
                domain__upper=[0.3, 0.4], boundary__method="particles")
    raw["obstacle"] = [{"shape": "sphere", "center": [0.2, 0.3], "radius": 0.04}]
    config = resolve(raw, source="<test>")
    bp = BoundaryParticles(config.values)
    h = config["fluid"]["smoothing_radius"]
    bp.build(SmoothingKernels(2, h), "poly6", poly6_host(2, h), 1.0)
    rng = np.random.default_rng(3)
    points = rng.uniform([0.0, 0.0], [0.3, 0.4], size=(400, 2))
    points[:100, 0] = 0.0  # on the walls themselves, where neighbour cells fall off the fluid grid
    points[100:200, 1] = 0.4
    probe = Probe(bp, points)
    probe.collect()
    count, found = probe.count.to_numpy(), probe.found.to_numpy()
    xb = bp.x.to_numpy().astype(np.float64)
    for i, q in enumerate(points.astype(np.float32).astype(np.float64)):
        expected = {tuple(p) for p in xb[((xb - q) ** 2).sum(1) < h * h].astype(np.float32)}
        assert {tuple(p) for p in found[i, : count[i]]} == expected
    assert count.sum() > 200  # not trivially empty


def test_every_wall_and_obstacle_is_sampled_half_a_spacing_behind_its_surface():
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.1, 0.1]}], fluid__spacing=SPACING,
                domain__upper=[0.5, 0.4], boundary__method="particles")
    raw["obstacle"] = [{"shape": "sphere", "center": [0.3, 0.2], "radius": 0.05},
                       {"shape": "box", "lower": [0.2, 0.0], "upper": [0.26, 0.1]}]
    pts = sample(resolve(raw, source="<test>").values)
    on_walls = (np.isclose(pts[:, 0], -0.005) | np.isclose(pts[:, 0], 0.505)
                | np.isclose(pts[:, 1], -0.005) | np.isclose(pts[:, 1], 0.405))
    sphere = np.isclose(np.linalg.norm(pts - [0.3, 0.2], axis=1), 0.045, atol=1e-6)
    box = (np.isclose(pts[:, 0], 0.205) | np.isclose(pts[:, 0], 0.255) | np.isclose(pts[:, 1], 0.095)
           | np.isclose(pts[:, 1], 0.005)) & (pts[:, 0] > 0.2) & (pts[:, 0] < 0.26) & (pts[:, 1] < 0.1)
    assert np.all(on_walls | sphere | box)
    assert sphere.sum() == round(2 * math.pi * 0.045 / SPACING)
    # About one particle per Δx of perimeter on the container.
    assert on_walls.sum() == pytest.approx(2 * (0.5 + 0.4) / SPACING, rel=0.05)


@pytest.mark.parametrize("friction,sticks", [(0.0, False), (1.0, True)])
def test_fluid_slides_down_a_wall_without_sticking_or_bouncing(friction, sticks):
    # A column falling along the left wall, clear of the floor. Without friction the particles that
    # touch the wall fall as fast as the rest (nothing sticks) and stay Δx/2 from it (nothing bounces
    # away, nothing gets in); with full (no-slip) friction they lag: the test can tell the two apart.
    raw = scene(2, [{"lower": [0.0, 0.5], "upper": [0.08, 0.7]}], fluid__spacing=SPACING,
                domain__upper=[0.3, 0.8], boundary__method="particles", boundary__friction=friction,
                simulation__solver="muller03")
    sim = simulation(raw)
    t = 0.1
    sim.advance_to(t)
    state = sim.state()
    x, v = state["x"], state["v"]
    wall = x[:, 0] < SPACING
    inner = x[:, 0] > 0.03
    assert wall.sum() >= 15 and inner.sum() > 50
    lag = 1.0 - v[wall, 1].mean() / v[inner, 1].mean()
    if sticks:
        assert lag > 0.05
    else:
        assert abs(lag) < 0.01
        assert v[inner, 1].mean() == pytest.approx(-9.81 * t, rel=0.02)
        assert 0.4 * SPACING < x[wall, 0].mean() < 0.6 * SPACING


@pytest.mark.parametrize("method", ["particles", "reflect"])
def test_muller03_pressure_is_linear_in_depth_down_to_the_floor(method):
    # The seed's method's pressure is not physical (its force is −κ∇p, see
    # test_physics.test_hydrostatic_pressure), so what it predicts is checked: p grows linearly
    # with depth, with one slope, from below the surface down to the floor. Fitted in the bulk, the
    # line must predict the layer on the floor within 6% too. Reflecting walls fail that (their
    # floor row carries half: it is pinned to the wall, with half a neighbourhood). The tank still
    # rings after 2 s (±25% in pressure, scenes.settled_pressure): one instant read the floor row
    # 4.6% off the line, the second second's average 2.5% (reflect: −55%).
    spacing, depth = 0.01, 0.3
    h = 2 * spacing
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [depth, depth]}], fluid__spacing=spacing,
                domain__upper=[depth, 1.5 * depth], boundary__method=method)
    sim = simulation(raw)
    sim.solver.set("fluid.viscosity", 10 * sim.config["fluid"]["viscosity"])
    p, y = settled_pressure(sim, 2.0)
    assert sim.check()["max_speed"] < 0.05 * math.sqrt(9.81 * depth), "the tank has not settled"
    bulk = (y.max() - y > 2 * h) & (y > 2 * h)
    b, a = np.polyfit(y[bulk], p[bulk], 1)  # p = a + b y
    floor_row = y < spacing
    on_the_line = p[floor_row].mean() == pytest.approx(a + b * y[floor_row].mean(), rel=0.06)
    assert on_the_line == (method == "particles"), (p[floor_row].mean(), a + b * y[floor_row].mean())


# pbf's resting tank in 3D on boundary particles (issue 6's target, issue 22): 12³ particles, 0.24 m
# deep, settled 1 s and sampled 50 times over the next second, in one scene (one compile): first at
# the defaults, then, reset, as the control at half the iterations.
PBF_TANK = 0.24


@pytest.fixture(scope="module")
def pbf_tank_3d():
    raw = scene(3, [{"lower": [0.0] * 3, "upper": [PBF_TANK] * 3}], fluid__spacing=0.02,
                domain__upper=[PBF_TANK, 1.5 * PBF_TANK, PBF_TANK], boundary__method="particles",
                simulation__solver="pbf")
    return simulation(raw)


def resting_errors(sim):
    """Per sample over the second second: (mean density error, max density error, rms speed)."""
    sim.advance_to(1.0)
    rows = []
    for k in range(50):
        sim.advance_to(1.0 + (k + 1) / 50)
        stats = sim.check()
        speed = np.linalg.norm(sim.state()["v"], axis=1)
        rows.append((stats["mean_density_error"], stats["max_density_error"], np.sqrt((speed ** 2).mean())))
    return np.array(rows)


@pytest.mark.parametrize("iterations,holds", [(None, True), (2, False)], ids=["defaults", "control-2-iterations"])
def test_pbf_keeps_a_3d_tank_at_rest_within_3_percent(pbf_tank_3d, iterations, holds):
    # Issue 6: in a resting tank pbf keeps the mean density error (stats.csv's compression) under 1%
    # and the max under 3%, and the tank is at rest. Measured at the defaults (5 iterations in 3D):
    # max 2.0%, mean 0.31%, rms speed at most 0.053 √(gD); at 4 iterations 2.5%; before issue 22 (4
    # iterations, the wall mirrored as fluid carrying λ_i: solvers/pbf.py) 3.2%, 0.58%, 0.12 √(gD).
    # The control, at 2 iterations: max 5.9%, mean 1.0%.
    sim = pbf_tank_3d
    sim.reset()
    sim.set("pbf.iterations", iterations or sim.config["pbf"]["iterations"])
    errors = resting_errors(sim)
    rest = errors[:, 2].max() < 0.08 * math.sqrt(9.81 * PBF_TANK)
    within = errors[:, 0].max() < 0.01 and errors[:, 1].max() <= 0.03
    assert (within and rest) == holds, errors.max(axis=0)

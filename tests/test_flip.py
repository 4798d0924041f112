"""flip, the real-time solver: what must hold on the default demo and in a tank at rest.

The default demo (configs/dam_break_2d.toml) is the issue's measure: its whole dam break keeps the
fluid incompressible to 1% on average and 5% in the worst frame, with either wall model, at a step of
at most 8 per √(Δx/g). The tank at rest has the hydrostatic pressure ρ0 g d.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from taichi_sph import solvers
from taichi_sph.config import load, resolve
from taichi_sph.simulation import Scene

from scenes import scene

DEMO = Path(__file__).resolve().parent.parent / "configs" / "dam_break_2d.toml"


def steps_per_free_fall(cfg) -> float:
    """S: steps per simulated second over √(g/Δx), the issue's measure of a step's size."""
    g = math.hypot(*cfg["simulation"]["gravity"])
    return 1.0 / (cfg["simulation"]["dt"] * math.sqrt(g / cfg["fluid"]["spacing"]))


def energy(sim) -> float:
    """Kinetic plus potential energy (above y = 0) of the fluid."""
    state, g = sim.state(), -sim.config["simulation"]["gravity"][1]
    return sim.solver.mass * float(0.5 * (state["v"] ** 2).sum() + g * state["x"][:, 1].sum())


def run_frames(sim, seconds: float, fps: float = 10.0) -> list[dict]:
    """Stats every 1/fps s; check() raises if a particle is lost, outside the box or not finite.
    No frame may hold more energy than the start: a solver that adds energy is blowing up (the
    drift compensation as a velocity did: +6% at the demo's impact)."""
    frames, start = [], energy(sim)
    for k in range(1, round(seconds * fps) + 1):
        sim.advance_to(k / fps)
        frames.append(sim.check())
        assert energy(sim) <= start * 1.001, (sim.time, energy(sim), start)
    return frames


def test_the_demo_uses_flip_with_a_large_derived_step():
    cfg = load(DEMO)
    assert cfg["simulation"]["solver"] == "flip" and "simulation.dt" in cfg.derived
    assert steps_per_free_fall(cfg) <= 8.0


def test_the_derived_step_has_the_same_size_at_every_scale():
    sizes = []
    for height in (0.05, 0.5, 5.0):  # one scene at three scales
        raw = scene(2, [{"lower": [0.0, 0.0], "upper": [height / 2, height]}], simulation__solver="flip",
                    fluid__spacing=height / 100, domain__upper=[2 * height, 1.2 * height])
        cfg = resolve(raw, source="<test>")
        assert cfg["simulation"]["dt"] <= solvers.spec("flip").stability_bound(cfg.values)[0]
        sizes.append(steps_per_free_fall(cfg))
    assert max(sizes) / min(sizes) < 1.01  # dt is rounded to three digits


@pytest.mark.parametrize("walls", ["reflect", "particles"])
def test_the_demo_dam_break_stays_incompressible(walls):
    sim = Scene(load(DEMO, [f'boundary.method="{walls}"']))
    n = sim.n
    frames = run_frames(sim, 3.0)
    assert sim.n == n
    mean = [f["mean_density_error"] for f in frames]
    assert np.mean(mean) <= 0.01, mean
    assert max(mean) <= 0.05, mean


def small_3d_dam_break(walls: str) -> dict:
    return scene(3, [{"lower": [0.0, 0.0, 0.0], "upper": [0.3, 0.4, 0.25]}], simulation__solver="flip",
                 fluid__spacing=0.025, domain__upper=[1.0, 0.6, 0.4], boundary__method=walls)


@pytest.mark.parametrize("walls", ["reflect", "particles"])
def test_a_3d_dam_break_runs_through_without_diverging(walls):
    sim = Scene(resolve(small_3d_dam_break(walls), source="<test>"))
    frames = run_frames(sim, 1.5, fps=5.0)
    assert frames[-1]["kinetic_energy"] < max(f["kinetic_energy"] for f in frames)  # it settles
    # Coarse (1,900 particles, sheets one or two cells thick) and so compressed by up to 15% (the
    # 30,000-particle configs/dam_break_3d.toml: 3%), but never collapsing.
    assert max(f["mean_density_error"] for f in frames) <= 0.20


# 0.01: the cell faces fall on the lattice's; 0.4/23: they do not (0.6 m holds 17 cells of 2.03 Δx,
# the surface a third into a cell), where filling every cell that held a particle read 7% high.
@pytest.mark.parametrize("spacing", [0.01, 0.4 / 23])
def test_a_tank_at_rest_has_the_hydrostatic_pressure(spacing):
    depth = 0.4
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.4, depth]}], simulation__solver="flip",
                fluid__spacing=spacing, domain__upper=[0.4, 0.6])
    sim = Scene(resolve(raw, source="<test>"))
    frames = run_frames(sim, 1.0, fps=5.0)
    state = sim.state()
    y, p = state["x"][:, 1], state["pressure"]
    interior = (y > 0.1 * depth) & (y < 0.8 * depth)
    # p = 0 on the surface itself, not half a cell above it (the ghost-fluid surface fraction).
    assert np.abs(p[interior] / (1000.0 * 9.81 * (depth - y[interior])) - 1.0).max() < 0.02
    assert frames[-1]["mean_density_error"] <= 0.01
    # At rest, surface particles included, from the first frame on (0.2 s): a tank that boils from
    # round-off (the drift compensation without its dead band: +2.5% energy in 1 s) fails here.
    assert max(f["max_speed"] for f in frames) < 0.01 * math.sqrt(9.81 * depth)


def test_water_thrown_against_the_lid_falls_off_it():
    """The pressure is kept ≥ 0: water pushes on a wall but cannot pull on it. A slab 6 particles
    deep thrown up at 2 m/s strikes the lid at about 1.2 m/s and falls away from it at once; with the
    pressure free to go negative, suction held its upper layers against the lid for 0.4 s (the
    demo's water hung from the lid so and fell in drips: its spray columns)."""
    raw = scene(2, [{"lower": [0.0, 0.2], "upper": [0.3, 0.26], "velocity": [0.0, 2.0]}],
                simulation__solver="flip", fluid__spacing=0.01, domain__upper=[0.3, 0.4])
    sim = Scene(resolve(raw, source="<test>"))

    def at_the_lid(seconds: float) -> int:
        """Particles within 3 spacings of the lid, `seconds` after the throw."""
        sim.reset()
        sim.advance_to(seconds)
        return int((sim.state()["x"][:, 1] > 0.4 - 0.03).sum())

    assert at_the_lid(0.1) >= 0.3 * sim.n  # it strikes the lid
    assert at_the_lid(0.25) == 0
    # The control: the same throw with the pressure allowed below zero.
    sim.solver.pressure_floor[None] = -1e30
    assert at_the_lid(0.25) >= 0.3 * sim.n


def test_a_saved_state_carries_the_density_of_its_positions():
    """flip's step sums densities before it moves the particles; a state, its statistics and its
    frames must read those of the positions they show (Scene.observe)."""
    from taichi_sph import lattice

    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.3, 0.6]}], simulation__solver="flip",
                fluid__spacing=0.02, domain__upper=[1.0, 0.8])
    sim = Scene(resolve(raw, source="<test>"))
    sim.advance(40)  # the column is collapsing: each step moves particles by ~1/10 of h
    state = sim.state()
    h = sim.config["fluid"]["smoothing_radius"]
    w = lattice.poly6_host(2, h)
    r = np.linalg.norm(state["x"][:, None, :] - state["x"][None, :, :], axis=-1)
    brute = sim.solver.mass * np.where(r < h, w(r), 0.0).sum(axis=1)  # reflecting walls: fluid only
    error = np.abs(state["density"] / brute - 1.0)
    assert np.percentile(error, 99) < 0.01, np.percentile(error, 99)
    # The control: the density the step summed, before it moved the particles, is a step old.
    sim.advance(1)
    stale = sim.particles.density.to_numpy()[: sim.n]
    order = np.argsort(sim.particles.id.to_numpy()[: sim.n])
    x = sim.particles.x.to_numpy()[: sim.n][order]
    r = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    brute = sim.solver.mass * np.where(r < h, w(r), 0.0).sum(axis=1)
    assert np.percentile(np.abs(stale[order] / brute - 1.0), 99) > 0.01


def test_the_scatters_stripes_of_one_parity_never_write_the_same_node():
    """On a CPU the scatter to the grid runs by stripes of the SPH grid's cells (along x), in
    parallel without atomics, the even stripes adding into one copy of the sums and the odd ones into
    another: two stripes of one parity must never write the same face or cell. Here the particles
    are thrown at random into a clump (the separation's pushes are largest), and each stripe's
    written x-range is derived from where its particles are scattered: the cells c − 1 to c + 1
    around each one's cell c."""
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.4, 0.3]}], simulation__solver="flip",
                fluid__spacing=0.01, domain__upper=[1.0, 0.5])
    sim = Scene(resolve(raw, source="<test>"))
    solver, grid, n = sim.solver, sim.grid, sim.n
    x = sim.particles.x.to_numpy()
    rng = np.random.default_rng(1)
    x[:n] = [0.3, 0.01] + rng.random((n, 2)) * [0.25, 0.25]  # half the area at random: pairs overlap
    sim.particles.x.from_numpy(x)
    solver._init_solid()
    solver._to_grid()  # the grid's build, the separation's push, the scatter (from where the push left them)
    x = sim.particles.x.to_numpy()[:n]  # where they were scattered
    slot_cell = np.searchsorted(grid.cell_start.to_numpy(), np.arange(n), side="right") - 1
    column = slot_cell % grid.res[0]  # each slot's cell when the stripes were cut
    flip_cell = np.clip(np.floor((x[:, 0] - solver.lower[0]) / solver.dx[0]).astype(int), 0, solver.res[0] - 1)

    def overlaps(width: int) -> int:
        stripe = column // width
        lo = {k: flip_cell[stripe == k].min() - 1 for k in np.unique(stripe)}
        hi = {k: flip_cell[stripe == k].max() + 1 for k in lo}
        return sum(hi[k] >= lo[k + 2] for k in lo if k + 2 in lo)

    assert np.abs(solver.dp.to_numpy()[:n]).max() > 0.4 * solver.gap  # the pushes are large
    assert overlaps(solver.stripe) == 0
    assert overlaps(1) > 0  # the control: stripes one cell wide would write the same nodes

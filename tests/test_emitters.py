"""Emitters: exactly the particles the rate says, never more than the capacity, ids after the last."""
import math

import numpy as np
import pytest

from taichi_sph.config import resolve
from taichi_sph.geometry import nozzle, signed_distance
from taichi_sph.errors import Diverged, UserError

from scenes import scene, simulation

SPACING = 0.01
NOZZLE = {"position": [0.3, 0.3], "direction": [0.0, -1.0], "speed": 1.0, "size": 0.04}
START, STOP, RATE = 0.05, 0.35, 300.0


def owed(t, start=0.0, stop=math.inf, rate=RATE):
    """floor(rate × the time the emitter has run by t), t as the simulation added it up."""
    return math.floor(rate * min(max(t - start, 0.0), stop - start) + 1e-6)


def pool(solver, **emitter):
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.6, 0.05]}], fluid__spacing=SPACING,
                domain__upper=[0.6, 0.5], simulation__solver=solver, boundary__method="particles")
    raw["emitter"] = [dict(NOZZLE, **emitter)]
    return raw


@pytest.fixture(scope="module", params=["pbf", "dfsph"])
def emitting(request):
    """A jet falling into a shallow pool, sampled every 0.05 s over 0.5 s (dfsph picks its own steps;
    its refresh after an emission is exercised too)."""
    sim = simulation(pool(request.param, rate=RATE, start=START, stop=STOP))
    n0 = sim.n
    samples = []
    for k in range(10):
        sim.advance_to(0.05 * (k + 1))
        sim.check()
        samples.append((sim.time, sim.n, sim.state()))
    return sim, n0, samples


def test_an_emitter_adds_exactly_what_its_rate_says(emitting):
    sim, n0, samples = emitting
    emitter = sim.config["emitter"][0]
    assert emitter["capacity"] == math.floor(RATE * (STOP - START))  # derived: rate × its time
    assert sim.particles.capacity == n0 + emitter["capacity"]
    for t, n, _ in samples:
        assert n - n0 == owed(t, START, STOP), t
    assert samples[-1][1] == n0 + emitter["capacity"]  # and then it stops


def test_new_particles_leave_the_nozzle_with_ids_after_the_last(emitting):
    sim, n0, samples = emitting
    t, n, state = samples[2]  # at 0.15 s: about 30 particles out
    assert n - n0 == owed(t, START, STOP) >= 29
    # Rows are in id order; the pool's rows never move in it, the new ones come after.
    assert len(state["x"]) == n
    x, v = state["x"][n0:], state["v"][n0:]
    newest = x[-1]
    points = nozzle(NOZZLE["position"], NOZZLE["direction"], NOZZLE["size"], SPACING)
    assert np.linalg.norm(points - newest, axis=1).min() < 0.01  # within a step's travel of its point
    assert np.all(x[:, 1] < 0.3 + 1e-4)  # and all went down the jet
    # At the jet's speed, along its direction (the solver's first corrections may turn it a little).
    speed = np.linalg.norm(v[-1])
    assert speed == pytest.approx(1.0, rel=0.1)
    assert v[-1] @ np.array([0.0, -1.0]) / speed > 0.99


def test_capacity_caps_an_emitter_and_the_window_can_switch_it():
    sim = simulation(pool("pbf", rate=RATE, capacity=40))
    n0 = sim.n
    sim.advance_to(0.05)
    first = sim.n - n0
    assert first == owed(sim.time) >= 14
    from taichi_sph.gui.controls import Requests, handle_keys
    from taichi_sph.replay import apply_frame

    def press_e():  # the window's key, through the frame record its input log replays
        req = Requests()
        handle_keys(["e"], False, None, req)
        apply_frame(sim, {"steps": 0, "emitters": req.emitters})

    press_e()  # off
    assert sim.emitters.enabled[0] == 0
    t_off = sim.time
    sim.advance_to(0.2)
    assert sim.n - n0 == first
    press_e()  # on again: it owes only for the time it was on
    assert sim.emitters.enabled[0] == 1
    t_on = sim.time
    sim.advance_to(0.25)
    assert sim.n - n0 == owed(t_off + sim.time - t_on) >= 29
    sim.advance_to(0.5)
    assert sim.n - n0 == 40  # never more than its capacity
    sim.reset()
    assert sim.n == n0 and sim.emitters.emitted == [0]


def test_the_default_rate_is_a_continuous_jet():
    cfg = resolve(pool("pbf"), source="<test>")
    emitter = cfg["emitter"][0]
    across = len(nozzle(NOZZLE["position"], NOZZLE["direction"], NOZZLE["size"], SPACING))
    assert across == 4
    assert emitter["rate"] == pytest.approx(NOZZLE["speed"] * across / SPACING)  # one Δx apart
    assert emitter["stop"] == cfg["simulation"]["duration"]
    assert "emitter.0.rate" in cfg.derived


def test_a_3d_nozzle_is_a_disc_across_the_jet():
    pts = nozzle([0.5, 0.5, 0.5], [1.0, 1.0, 0.0], 0.05, SPACING)
    d = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    offsets = pts - [0.5, 0.5, 0.5]
    np.testing.assert_allclose(offsets @ d, 0.0, atol=1e-9)  # normal to the jet
    assert np.linalg.norm(offsets, axis=1).max() <= 0.025 + 1e-9
    assert len(pts) == 21  # the 5×5 lattice within the disc


@pytest.mark.parametrize("emitter,key,expected", [
    ({"position": [0.59, 0.3]}, "emitter.0.position", "inside the domain"),
    ({"direction": [0.0, 0.0]}, "emitter.0.direction", "non-zero"),
    ({"start": 0.5, "stop": 0.2}, "emitter.0.stop", "stop > start"),
    ({"start": 0.5, "stop": 0.5}, "emitter.0.stop", "stop > start"),
    ({"start": 2.0}, "emitter.0.start", "at or after the end of the run"),
    ({"capacity": 0}, "emitter.0.capacity", "≥ 1"),
    ({"rate": 1.0, "stop": 0.5}, "emitter.0.rate", "emits no particle"),
    ({"rate": 5000.0}, "emitter.0.rate", "the container holds about 3,000"),
    ({"rate": 5000.0, "capacity": 4000}, "emitter.0.capacity", "the container holds about 3,000"),
    ({"speed": 4.0}, "emitter.0.rate", "the container holds about 3,000"),
    ({"speed": 0.0}, "emitter.0.speed", "> 0"),
    ({"nozzle": 1.0}, "emitter.nozzle", "unknown key"),
])
def test_bad_emitters_are_refused(emitter, key, expected):
    with pytest.raises(UserError) as e:
        resolve(pool("pbf", **emitter), source="scene.toml")
    assert e.value.key == key and expected in str(e.value)


@pytest.mark.parametrize("position,where", [([0.3, 0.15], "inside"), ([0.3, 0.204], "0.00423 m from")])
def test_a_nozzle_inside_or_against_an_obstacle_is_refused(position, where):
    raw = pool("pbf", position=position)
    raw["obstacle"] = [dict(BALL)]
    with pytest.raises(UserError) as e:
        resolve(raw, source="scene.toml")
    assert e.value.key == "emitter.0.position" and f"lies {where} obstacle 0" in str(e.value)


BALL = {"shape": "sphere", "center": [0.3, 0.15], "radius": 0.05}


def test_no_particle_is_ever_inside_an_obstacle_with_an_emitter_running():
    """A jet from a nozzle as close to a ball as the config allows, aimed at it: every particle, the
    ones just made included, is outside the ball after every step. Its new particles are placed
    through the walls: even a nozzle moved inside the ball (which the config refuses) makes none
    there. Then the scene squeezed to four times its density ends as diverged, as an overfilled
    container would."""
    raw = pool("pbf", position=[0.3, 0.2051], speed=3.0, rate=900.0, capacity=300)
    raw["obstacle"] = [dict(BALL)]
    sim = simulation(raw)
    n0, closest = sim.n, np.inf

    def run_jet(count):
        nonlocal closest
        while sim.n < n0 + count:
            sim.advance(1)
            x = sim.state()["x"]
            closest = min(closest, signed_distance(BALL, x[n0:]).min())
            assert signed_distance(BALL, x).min() > -1e-6, sim.step_count

    run_jet(300)
    assert closest < 0.2 * SPACING  # the jet did reach the ball: the test is not void
    sim.check()
    sim.emitters.points = [p - [0.0, 0.08] for p in sim.emitters.points]  # now inside the ball
    assert signed_distance(BALL, sim.emitters.points[0]).max() < 0
    sim.reset()
    run_jet(100)
    x, v = sim.state()["x"], sim.state()["v"]
    centre = x.mean(axis=0)
    sim.particles.set_state(centre + 0.5 * (x - centre), v)  # 4 times as dense in 2D
    sim.solver.refresh()
    with pytest.raises(Diverged, match="mean density .* past the bound of 2"):
        sim.check()

"""The Python API's fault sweep, as tests/test_faults.py's is the command line's: every public function
× wrong types, edge values, NaN and inf, huge integers, empty and nested containers. Whatever the
input, the call either works or raises TypeError or ValueError (UserError is one), in one line that
names where it was refused, and the scene works afterwards. A call from a thread other than Taichi's
raises UserError before it touches Taichi, and leaves the process working.

One tiny 2D scene serves the whole sweep (compiles are slow); calls that change it are undone.
"""
import math
import threading
from fractions import Fraction

import numpy as np
import pytest

import taichi_sph
from cli_helpers import tiny_2d
from taichi_sph.config import tomllib

SCENE = tiny_2d(render__renderer="software", output__video=False)

DEEP = [1.0]
for _ in range(100):
    DEEP = [DEEP]

EDGES = {
    "empty str": "", "zero": 0, "minus one": -1, "a half": 0.5, "true": True, "none": None,
    "nan": math.nan, "inf": math.inf, "-inf": -math.inf, "10**400": 10**400, "-10**400": -10**400,
    "2**63": 2**63, "1e308": 1e308, "text": "text", "null byte": "a\0b", "bytes": b"bytes",
    "empty list": [], "list of empty": [[]], "nested list": [[[1.0]]], "deep list": DEEP,
    "empty dict": {}, "int keys": {1: 2}, "nested dict": {"a": {"b": [1, {2: 3}]}}, "tuple": (1.0, 2.0),
    "set": {1, 2}, "object": object(), "numpy nan": np.float32("nan"),
    "numpy array": np.array([1.0, np.nan]), "numpy matrix": np.zeros((3, 3)),
    "huge fraction": Fraction(10**400, 3), "complex": 1 + 1j, "megabyte str": "x" * 2**20,
    "long list": [0.0] * 200_000,
}


def calls(sim):
    """(name, function of one value) for every public function and argument of the API."""
    return [
        ("load(source)", lambda v: taichi_sph.load(v)),
        ("Simulation(cfg)", lambda v: taichi_sph.Simulation(v, "cpu")),
        ("load(overrides)", lambda v: taichi_sph.load(tomllib.loads(SCENE), v)),
        ("load(override value)", lambda v: taichi_sph.load(tomllib.loads(SCENE), {"fluid.viscosity": v})),
        ("load(override key)", lambda v: taichi_sph.load(tomllib.loads(SCENE), {v: 1.0})),
        ("load(arch)", lambda v: taichi_sph.load(tomllib.loads(SCENE), arch=v)),
        ("step(n)", lambda v: sim.step(v)),
        ("advance_to(t)", lambda v: sim.advance_to(v)),
        ("set(key)", lambda v: sim.set(v, 1.0)),
        ("set(float value)", lambda v: sim.set("fluid.viscosity", v)),
        ("set(vector value)", lambda v: sim.set("simulation.gravity", v)),
        ("get(key)", lambda v: sim.get(v)),
        ("render(sim)", lambda v: taichi_sph.render(v)),
        ("render(width)", lambda v: taichi_sph.render(sim, v, 80)),
        ("render(height)", lambda v: taichi_sph.render(sim, 160, v)),
        ("render(key value)", lambda v: taichi_sph.render(sim, 160, 80, color_by=v)),
        ("render(key name)", lambda v: taichi_sph.render(sim, 160, 80, **{v: 1})),
    ]


def outcome(call, value):
    """'ok', or the exception's class name; anything but TypeError or ValueError fails the test."""
    try:
        result = call(value)
    except (TypeError, ValueError) as e:
        text = str(e)
        assert text and "\n" not in text and len(text) < 600, text[:300]
        return type(e).__name__
    if isinstance(result, taichi_sph.Simulation):
        result.close()
    return "ok"


@pytest.fixture(scope="module")
def sim():
    scene = taichi_sph.load(tomllib.loads(SCENE))
    yield scene
    scene.close()


def test_every_public_function_fails_as_python_callers_expect(sim):
    saved = {key: sim.get(key) for key in sim.live_keys}
    table, loads = {}, 0
    for name, call in calls(sim):
        for label, value in EDGES.items():
            if name == "render(key name)" and not isinstance(value, str):
                continue  # **kwargs names are strings in Python itself
            table[name, label] = outcome(call, value)
            loads += name.startswith("load") and table[name, label] == "ok"
            sim.reset()
            for key, v in saved.items():
                sim.set(key, v)
    # Every case ended in a result or a TypeError/ValueError (else outcome() failed above), and the
    # cases that are right inputs are the only ones that worked.
    worked = sorted(k for k, v in table.items() if v == "ok")
    assert worked == sorted([
        ("load(overrides)", "empty dict"), ("load(overrides)", "none"), ("load(arch)", "none"),
        ("load(override value)", "zero"),
        ("load(override value)", "a half"), ("advance_to(t)", "zero"), ("advance_to(t)", "minus one"),
        ("advance_to(t)", "a half"), ("set(float value)", "zero"), ("set(float value)", "a half"),
        ("set(vector value)", "tuple"),
    ]), worked
    assert loads == 5
    # Wrong types are TypeErrors where Python would raise one.
    for name, label in [("load(source)", "none"), ("load(source)", "int keys"), ("load(source)", "bytes"),
                        ("step(n)", "a half"), ("step(n)", "true"), ("advance_to(t)", "text"),
                        ("set(key)", "zero"), ("get(key)", "nested list"), ("render(sim)", "zero"),
                        ("load(override value)", "set"), ("load(override key)", "zero")]:
        assert table[name, label] == "TypeError", (name, label, table[name, label])
    sim.step(2)
    assert sim.step_count == 2 and np.isfinite(sim.state()["x"]).all()
    assert {key: sim.get(key) for key in sim.live_keys} == saved


def test_a_call_from_another_thread_is_refused_and_the_process_keeps_working(sim):
    sim.reset()
    raw = tomllib.loads(SCENE)
    refused = {}

    def other_thread():
        for name, call in [("load", lambda: taichi_sph.load(raw)), ("step", lambda: sim.step(1)),
                           ("advance_to", lambda: sim.advance_to(0.01)), ("state", sim.state),
                           ("stats", sim.stats), ("check", sim.check), ("reset", sim.reset),
                           ("get", lambda: sim.get("fluid.viscosity")), ("n", lambda: sim.n),
                           ("dt", lambda: sim.dt), ("set", lambda: sim.set("fluid.viscosity", 1.0)),
                           ("render", lambda: taichi_sph.render(sim, 160, 80)), ("close", sim.close)]:
            try:
                call()
                refused[name] = "worked"
            except taichi_sph.UserError as e:
                refused[name] = str(e)
            except Exception as e:  # pragma: no cover (the failure this test is for)
                refused[name] = f"{type(e).__name__}: {e}"

    thread = threading.Thread(target=other_thread, name="worker")
    thread.start()
    thread.join(120)
    assert len(refused) == 13
    for name, text in refused.items():
        assert "called from thread 'worker'" in text and "one-thread rule" in text, (name, text)
    sim.step(3)  # the process, and a scene built after, still work
    assert sim.step_count == 3 and np.isfinite(sim.state()["x"]).all()
    with taichi_sph.load(raw) as again:
        again.step(1)
        assert again.n == sim.n

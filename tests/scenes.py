"""Small scenes for the tests, built through the real config path."""
import numpy as np

from taichi_sph.config import resolve
from taichi_sph.simulation import Scene


def scene(dim=2, blocks=(), **sections) -> dict:
    raw = {"simulation": {"dim": dim}, "block": [dict(b) for b in blocks]}
    for key, value in sections.items():
        section, name = key.split("__")
        raw.setdefault(section, {})[name] = value
    return raw


def simulation(raw: dict) -> Scene:
    return Scene(resolve(raw, source="<test>"))


def settled_pressure(sim, settle: float):
    """Each particle's pressure and height, averaged (every 5 ms) over the second half of `settle`
    seconds from the start: a tank at rest still rings, and one instant is one phase of it."""
    dt = sim.config["simulation"]["dt"]
    steps, every = int(settle / dt), max(1, int(0.005 / dt))
    sim.advance(steps // 2)
    p = y = 0.0
    samples = 0
    while sim.step_count < steps:
        sim.advance(min(every, steps - sim.step_count))
        state = sim.state()
        p, y, samples = p + state["pressure"].astype(np.float64), y + state["x"][:, 1].astype(np.float64), samples + 1
    return p / samples, y / samples

"""Small scenes for the tests, built through the real config path."""
from taichi_sph.config import resolve
from taichi_sph.simulation import Simulation


def scene(dim=2, blocks=(), **sections) -> dict:
    raw = {"simulation": {"dim": dim}, "block": [dict(b) for b in blocks]}
    for key, value in sections.items():
        section, name = key.split("__")
        raw.setdefault(section, {})[name] = value
    return raw


def simulation(raw: dict) -> Simulation:
    return Simulation(resolve(raw, source="<test>"))

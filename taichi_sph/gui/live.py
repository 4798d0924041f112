"""The parameters a running scene can change between steps: the solver's, plus the walls'.

Which ones exist comes from the solver (`Solver.live`), so a new solver brings its own sliders.
"""
from ..params import PARAMS


def _fields(sim) -> dict:
    return {**sim.solver.live, "boundary.restitution": sim.walls.restitution}


def keys(sim) -> list[str]:
    """The live keys of this scene, in the order params.py declares them."""
    fields = _fields(sim)
    return [p.key for p in PARAMS if p.live and p.key in fields]


def get(sim, key: str):
    value = _fields(sim)[key][None]
    return float(value) if isinstance(value, float) else [float(a) for a in value]


def set(sim, key: str, value):  # noqa: A001 (the module is used as live.set)
    field = _fields(sim)[key]
    field[None] = value if isinstance(value, (int, float)) else list(value)

"""taichi-sph: particle-based fluids (Müller et al. 2003 and beyond) in Taichi.

The Python API (api.py): `load`, `render` and the `Simulation` they work on. They are imported on
first use, so that `import taichi_sph` (and the command line's start) stays cheap, and Taichi
starts only with the first `load`. (The renderers' package is `rendering`, so that nothing else
holds the name `taichi_sph.render`.)
"""
import os

# Taichi prints a banner on import; our stdout carries TOML and JSON, so keep it quiet.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .errors import Diverged, UserError  # noqa: E402 (cheap: no Taichi)

__version__ = "0.1.0"
__all__ = ["load", "render", "Simulation", "UserError", "Diverged"]
_API = ("load", "render", "Simulation")


def __getattr__(name):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))

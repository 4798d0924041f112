"""Rendering: GGUI (Vulkan) drawing shared with the live window, and offscreen frames for `run`.

`taichi_sph.render(sim, width=1280, height=720, **render_keys)` is the Python API's frame (see
api.render): the API's function and this package share the name `taichi_sph.render`, and an
attribute of a package cannot be both, so this package is callable and calls api.render.
"""
import sys
import types


class _CallablePackage(types.ModuleType):
    def __call__(self, sim, width: int = 1280, height: int = 720, **render_keys):
        from ..api import render

        return render(sim, width, height, **render_keys)


sys.modules[__name__].__class__ = _CallablePackage

"""Rendering: GGUI (Vulkan) drawing shared with the live window (ggui.py), the software rasterizer
(software.py), and the offscreen frames of `run` and of the Python API's `taichi_sph.render`
(offscreen.py). Render settings travel one way: render.* keys by their short names, the scene's
config giving those not passed (ggui.render_settings).

Its own name, not `render`: `taichi_sph.render` is the API's function (api.py), and a package of that
name would take the attribute over as soon as one of its modules was imported.
"""

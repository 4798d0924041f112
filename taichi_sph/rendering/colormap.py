"""Colour maps as Taichi functions: a scalar in [0, 1] to RGB."""
import taichi as ti

# Deep water to foam: the colour of slow fluid is dark blue, fast fluid turns cyan, then white.
WATER = ((0.02, 0.10, 0.35), (0.05, 0.35, 0.75), (0.25, 0.70, 0.95), (0.95, 0.98, 1.00))
_SEGMENTS = len(WATER) - 1


@ti.func
def water(t):
    t = ti.min(ti.max(t, 0.0), 1.0) * _SEGMENTS
    c = ti.Vector(WATER[0])
    for k in ti.static(range(_SEGMENTS)):
        if k <= t <= k + 1:
            c = ti.Vector(WATER[k]) * (k + 1 - t) + ti.Vector(WATER[k + 1]) * (t - k)
    return c

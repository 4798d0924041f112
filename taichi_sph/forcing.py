"""Mouse forcing: an external acceleration every solver adds while integrating.

Inside a radius R around the cursor (2D), or around the ray from the camera through the cursor (3D),
particles are pulled towards the cursor (mode +1) or pushed away (mode −1) with the peak acceleration
`strength`, and their velocity relative to the cursor is damped, so fluid is grabbed and carried
rather than blown apart:

    a = w(d/R) · (mode · strength · (c − x)/max(d, R/4) − damping · (v − v_cursor)),  d = |c − x|,

with c the cursor (or the nearest point of the ray). w is 1 out to R/2 (the grab holds its fluid
firmly) and then falls by a smoothstep to 0, with zero slope, at the ring; inside R/4 the pull is a
spring, so fluid gathered at the cursor is not flung back and forth across its centre.

The state lives in fields set between steps (by the window, or by a replay), so it costs one branch
per particle when inactive and needs no recompilation when it changes.
"""
import taichi as ti

FULL = 0.5  # full strength out to this fraction of the radius, then a smooth fade to zero at the ring
CORE = 0.25  # inside this fraction the pull is a spring (no flip of direction at the very centre)


@ti.func
def fade(q):
    """1 for q ≤ FULL, then smoothstep down to 0 at q = 1 (zero slope at both ends)."""
    s = ti.min(ti.max((q - FULL) / (1.0 - FULL), 0.0), 1.0)
    return 1.0 - s * s * (3.0 - 2.0 * s)


@ti.data_oriented
class Forcing:
    def __init__(self, dim: int):
        self.dim = dim
        self.active = ti.field(ti.i32, ())
        self.mode = ti.field(ti.f32, ())  # +1 pull, −1 push
        self.origin = ti.Vector.field(dim, ti.f32, ())  # 2D: the cursor; 3D: the camera
        self.direction = ti.Vector.field(dim, ti.f32, ())  # 3D: unit ray through the cursor
        self.velocity = ti.Vector.field(dim, ti.f32, ())  # the cursor's velocity (fluid is carried)
        self.radius = ti.field(ti.f32, ())
        self.strength = ti.field(ti.f32, ())  # peak acceleration, m/s²
        self.damping = ti.field(ti.f32, ())  # 1/s, on the velocity relative to the cursor

    def set(self, active: bool, origin=None, direction=None, velocity=None, mode: float = 1.0,
            radius: float | None = None, strength: float | None = None, damping: float | None = None):
        self.active[None] = int(bool(active))
        self.mode[None] = mode
        for field, value in ((self.origin, origin), (self.direction, direction), (self.velocity, velocity)):
            if value is not None:
                field[None] = list(value)
        for field, value in ((self.radius, radius), (self.strength, strength), (self.damping, damping)):
            if value is not None:
                field[None] = value

    @ti.func
    def acceleration(self, x, v):
        a = ti.Vector.zero(ti.f32, self.dim)
        if self.active[None]:
            centre = self.origin[None]
            if ti.static(self.dim == 3):
                d = self.direction[None]
                centre = centre + ti.max((x - centre).dot(d), 0.0) * d
            offset = centre - x
            dist = offset.norm()
            radius = self.radius[None]
            if dist < radius:
                w = fade(dist / radius)
                toward = offset / ti.max(dist, CORE * radius)
                a = w * (self.mode[None] * self.strength[None] * toward
                         - self.damping[None] * (v - self.velocity[None]))
        return a

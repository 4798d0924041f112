"""The mouse: which drag owns it (the panel, the 3D camera, or the fluid), and the force it asks for.

Left button pulls fluid towards the cursor, right button pushes it away. In 3D the force acts around
the ray from the camera through the cursor, and the camera has its own buttons: middle drag or
Shift + left drag orbits, Shift + right drag zooms. A drag belongs to whatever it started on until
every button is released, so a slider dragged off the panel never stirs the fluid and an orbit never
turns into a push.

The force is described per frame in world coordinates (replay.py records exactly this): the centre at
the start and the end of the frame (the solver interpolates it across the frame's steps), the
cursor's velocity in simulated time, and the law's radius, strength and damping.

The grab point chases the cursor at most at the speed the force carries fluid (the scene's free-fall
speed, in simulated time). A hand moves in wall time; where the window runs in slow motion (a slow
solver, few steps a frame) a cursor moved straight would outrun the fluid it holds and drop it.
"""
import numpy as np
import taichi as ti

from ..config.scales import reference_speed
from . import camera as cam
from .overlay import circle

RESIZE_FACTOR = 1.15  # per key press (Up / Down: radius; Shift + Up / Down: strength)
# The cursor's velocity is averaged over this much simulated time: a mouse is sampled once a frame,
# and a cursor that moves in one frame and rests in the next must not jerk the fluid to a stop.
VELOCITY_TIME = 0.03  # s
# The grab point moves at most this fraction of the speed the force carries fluid at: at the full
# speed a pool's grab (tests/test_forcing.py) came up with 0.74-0.96 of its inner half, at half of it
# with all of it.
CHASE = 0.5


class Pointer:
    def __init__(self, sim, view, orbit=None):
        self.sim, self.view, self.orbit = sim, view, orbit
        self.dim = sim.dim
        inter = sim.config["interaction"]
        self.radius = float(inter["radius"])
        self.strength = float(inter["strength"])
        self.damping = float(inter["damping"])
        # Fluid is carried at most at the scene's free-fall speed, the speed its time step allows for.
        self.max_speed = reference_speed(sim.config.values)
        dom = sim.config["domain"]
        self.centre_of_box = 0.5 * (np.array(dom["lower"], float) + np.array(dom["upper"], float))
        self.owner = None  # "panel", "camera", "pull", "push" or "none" while buttons are held
        self.cursor = None  # (u, v) of the previous frame
        self.previous = None  # the forcing centre of the previous frame, while forcing
        self.velocity = None  # the cursor's averaged velocity, while forcing
        self.hover = None  # the centre under the cursor now (for the ring); None over the panel

    # --- keys ----------------------------------------------------------------------------------
    def resize(self, up: bool, strength: bool):
        factor = RESIZE_FACTOR if up else 1.0 / RESIZE_FACTOR
        if strength:
            self.strength *= factor
        else:
            self.radius *= factor

    # --- per frame -----------------------------------------------------------------------------
    def update(self, window, panel, steps: int, dt: float, pressed: bool = False) -> dict | None:
        """Read the mouse; move the camera if it owns the drag; return this frame's force or None.

        `pressed`: a button went down this frame (a release and a new press may fall between two
        frames, where polling the buttons alone would miss them)."""
        u, v = window.get_cursor_pos()
        left, right = window.is_pressed(ti.ui.LMB), window.is_pressed(ti.ui.RMB)
        middle, shift = window.is_pressed(ti.ui.MMB), window.is_pressed(ti.ui.SHIFT)
        if pressed or not (left or right or middle):
            self.owner = None
            self.previous = self.velocity = None
        if (left or right or middle) and self.owner is None:
            self.owner = self._claim(panel.contains(u, v), left, right, middle, shift)
        if self.owner == "camera" and self.cursor is not None:
            du, dv = u - self.cursor[0], v - self.cursor[1]
            if right and not (left or middle):
                self.orbit.zoom(dv)
            else:
                self.orbit.orbit(du, dv)
        self.cursor = (u, v)

        forcing = self.owner in ("pull", "push")
        hidden = self.owner == "panel" or (panel.contains(u, v) and not forcing)
        centre = self._centre(u, v)
        mouse = None
        if not forcing:
            self.previous = self.velocity = None
        elif steps > 0:
            start = self.previous if self.previous is not None else centre
            end = self._chase(start, centre, steps * dt)
            mouse = self._force(start, end, steps * dt)
            self.previous = end
        # While it holds fluid, the ring is drawn where the grab point is (it may trail the cursor).
        self.hover = None if hidden else self.previous if forcing and self.previous is not None else centre
        return mouse

    def _claim(self, on_panel, left, right, middle, shift) -> str:
        if on_panel:
            return "panel"
        if self.dim == 3 and (middle or shift):
            return "camera"
        if left:
            return "pull"
        return "push" if right else "none"

    def _centre(self, u, v):
        """2D: the world point under the cursor. 3D: the ray (camera position, unit direction)."""
        if self.dim == 2:
            return (self.view.screen_to_world(u, v), None)
        origin, direction = cam.cursor_ray(self.view.camera, u, v, self.view.width / self.view.height)
        return ([float(a) for a in origin], [float(a) for a in direction])

    def _grab_point(self, centre) -> np.ndarray:
        """The point the cursor holds: in 3D, where the ray passes closest to the container's centre."""
        origin, direction = np.array(centre[0]), centre[1]
        if direction is None:
            return origin
        direction = np.array(direction)
        return origin + max(float((self.centre_of_box - origin) @ direction), 0.0) * direction

    def _chase(self, start, target, seconds: float):
        """The centre moved from `start` towards `target` by at most CHASE × max_speed × seconds (at the grab
        point; in 3D the ray is turned that fraction of the way)."""
        distance = float(np.linalg.norm(self._grab_point(target) - self._grab_point(start)))
        reach = CHASE * self.max_speed * seconds
        if distance <= reach:
            return target
        f = reach / distance
        origin = [a + f * (b - a) for a, b in zip(start[0], target[0])]
        if start[1] is None:
            return (origin, None)
        direction = np.array(start[1]) + f * (np.array(target[1]) - np.array(start[1]))
        return (origin, [float(a) for a in direction / np.linalg.norm(direction)])

    def _force(self, start, end, seconds: float) -> dict:
        velocity = (self._grab_point(end) - self._grab_point(start)) / seconds
        if self.velocity is not None:
            keep = np.exp(-seconds / VELOCITY_TIME)
            velocity = keep * self.velocity + (1.0 - keep) * velocity
        speed = float(np.linalg.norm(velocity))
        if speed > self.max_speed:
            velocity *= self.max_speed / speed
        self.velocity = velocity
        mouse = {"mode": 1 if self.owner == "pull" else -1, "origin": [start[0], end[0]],
                 "velocity": [float(a) for a in velocity], "radius": self.radius,
                 "strength": self.strength, "damping": self.damping}
        if self.dim == 3:
            mouse["direction"] = [start[1], end[1]]
        return mouse

    # --- the ring ------------------------------------------------------------------------------
    def outline(self) -> np.ndarray | None:
        """The ring around the cursor in canvas coordinates, or None (cursor over the panel)."""
        if self.hover is None:
            return None
        if self.dim == 2:
            return self.view.world_to_screen(circle(self.hover[0], self.radius))
        # 3D: the circle of radius R around the ray at the grab point, seen in perspective.
        direction = np.array(self.hover[1])
        a = np.cross(direction, [0.0, 1.0, 0.0])
        a = a / np.linalg.norm(a) if np.linalg.norm(a) > 1e-6 else np.array([1.0, 0.0, 0.0])
        b = np.cross(direction, a)
        ring = circle(self._grab_point(self.hover), self.radius, (a, b))
        return cam.project(self.view.camera, ring, self.view.width / self.view.height)

    @property
    def mode(self):
        return self.owner if self.owner in ("pull", "push") else None


"""The 3D camera: orbit and zoom around the container, and the ray from the camera through the cursor.

Taichi returns GLM's view and projection matrices transposed, i.e. for row vectors:
clip = [x, y, z, 1] · V · P, and normalised device y points up, like `window.get_cursor_pos()`.
"""
import math

import numpy as np

ORBIT_DEGREES = (180.0, 90.0)  # a drag across the whole window turns the camera this far
ZOOM_PER_DRAG = 2.0  # a drag up the whole window brings the camera e² times closer
ELEVATION_LIMIT = 89.0
DISTANCE_LIMITS = (0.15, 6.0)


class OrbitCamera:
    """Azimuth and elevation (degrees) and a distance scale, applied through `ParticleView.orbit`."""

    def __init__(self, view):
        self.view = view
        cam = view.camera
        eye = np.array(cam.curr_position.to_numpy(), float)
        centre = np.array(cam.curr_lookat.to_numpy(), float)
        d = eye - centre
        self.azimuth = math.degrees(math.atan2(d[0], d[2]))
        self.elevation = math.degrees(math.asin(d[1] / np.linalg.norm(d)))
        self.distance_scale = 1.0  # ParticleView starts at its own default distance

    def state(self) -> list[float]:
        return [self.azimuth, self.elevation, self.distance_scale]

    def set_state(self, state):
        self.azimuth, self.elevation, self.distance_scale = (float(a) for a in state)
        self.view.orbit(*self.state())

    def orbit(self, du: float, dv: float):
        """Turn by a cursor move of (du, dv) window widths and heights: the scene follows the hand."""
        elevation = self.elevation - dv * ORBIT_DEGREES[1]
        self.set_state([self.azimuth - du * ORBIT_DEGREES[0],
                        min(max(elevation, -ELEVATION_LIMIT), ELEVATION_LIMIT), self.distance_scale])

    def zoom(self, dv: float):
        """Dragging up moves closer."""
        scale = self.distance_scale * math.exp(-ZOOM_PER_DRAG * dv)
        self.set_state([self.azimuth, self.elevation, min(max(scale, DISTANCE_LIMITS[0]), DISTANCE_LIMITS[1])])


def _matrices(camera, aspect: float):
    view = np.array(camera.get_view_matrix(), np.float64)
    proj = np.array(camera.get_projection_matrix(aspect), np.float64)
    return view, proj


def cursor_ray(camera, u: float, v: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """The camera position and the unit direction through canvas point (u, v) in [0, 1]², y up."""
    view, proj = _matrices(camera, aspect)
    inverse = np.linalg.inv(view)
    # In view space the camera looks down −z; a point of the near plane at NDC (x, y) lies along
    # (x / P00, y / P11, −1).
    d_view = np.array([(2.0 * u - 1.0) / proj[0, 0], (2.0 * v - 1.0) / proj[1, 1], -1.0, 0.0])
    origin = (np.array([0.0, 0.0, 0.0, 1.0]) @ inverse)[:3]
    direction = (d_view @ inverse)[:3]
    return origin, direction / np.linalg.norm(direction)


def project(camera, points, aspect: float) -> np.ndarray:
    """Canvas coordinates (y up, [0, 1]²) of world points, an (N, 3) array."""
    view, proj = _matrices(camera, aspect)
    p = np.asarray(points, np.float64)
    clip = np.c_[p, np.ones(len(p))] @ view @ proj
    ndc = clip[:, :2] / clip[:, 3:4]
    return 0.5 * (ndc + 1.0)

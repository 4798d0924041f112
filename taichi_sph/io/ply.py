"""Binary PLY point clouds, for Blender and other point-cloud tools.

One vertex per particle, in id order: x, y, z (z = 0 in 2D), the velocity vx, vy, vz, density and
pressure, all little-endian float32.
"""
import numpy as np

from .vtk import points_3d

PROPERTIES = ("x", "y", "z", "vx", "vy", "vz", "density", "pressure")


def ply_bytes(state: dict) -> bytes:
    x = points_3d(state["x"])
    n = len(x)
    table = np.empty((n, len(PROPERTIES)), "<f4")
    table[:, 0:3] = x
    table[:, 3:6] = points_3d(state["v"])
    table[:, 6] = state["density"]
    table[:, 7] = state["pressure"]
    header = ["ply", "format binary_little_endian 1.0",
              f"comment taichi-sph step {int(state['step'])} time {float(state['time'])!r}",
              f"element vertex {n}"] + [f"property float {p}" for p in PROPERTIES] + ["end_header"]
    return ("\n".join(header) + "\n").encode("ascii") + table.tobytes()

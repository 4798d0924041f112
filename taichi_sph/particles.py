"""Particle state as Taichi fields: one class for 2D and 3D.

Slots [0, n) hold live particles; the capacity is fixed when a scene is built, and slots beyond n are
room for emitters. The grid reorders slots by cell every step, so `id` keeps each slot's particle id
and every output is written in id order.
"""
import numpy as np
import taichi as ti


@ti.data_oriented
class Particles:
    def __init__(self, dim: int, capacity: int):
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim}")
        self.dim = dim
        self.capacity = capacity
        self.n = ti.field(ti.i32, ())
        # Structure of arrays: neighbour loops read x and y (and z) of consecutive slots as vectors.
        self.x = ti.Vector.field(dim, ti.f32, capacity, layout=ti.Layout.SOA)
        self.v = ti.Vector.field(dim, ti.f32, capacity, layout=ti.Layout.SOA)
        self.id = ti.field(ti.i32, capacity)
        self.density = ti.field(ti.f32, capacity)
        self.pressure = ti.field(ti.f32, capacity)

    @property
    def count(self) -> int:
        return int(self.n[None])

    def set_state(self, x: np.ndarray, v: np.ndarray | None = None):
        """Fill slots [0, len(x)) in id order from host arrays; the rest stay unused."""
        n = len(x)
        if n > self.capacity:
            raise ValueError(f"{n} particles exceed the capacity {self.capacity}")
        x_full = np.zeros((self.capacity, self.dim), np.float32)
        v_full = np.zeros((self.capacity, self.dim), np.float32)
        x_full[:n] = x
        if v is not None:
            v_full[:n] = v
        self.x.from_numpy(x_full)
        self.v.from_numpy(v_full)
        self.id.from_numpy(np.arange(self.capacity, dtype=np.int32))
        self.density.fill(0.0)
        self.pressure.fill(0.0)
        self.n[None] = n

    def state(self) -> dict:
        """Host copies of the live particles, rows in particle-id order."""
        n = self.count
        ids = self.id.to_numpy()[:n]
        order = np.argsort(ids, kind="stable")
        out = {}
        for name in ("x", "v", "density", "pressure"):
            out[name] = getattr(self, name).to_numpy()[:n][order]
        return out

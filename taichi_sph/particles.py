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
        rows = np.zeros((self.capacity, 2 * self.dim), np.float32)
        rows[:n, : self.dim] = x
        if v is not None:
            rows[:n, self.dim:] = v
        self._load(rows, n)

    def state(self) -> dict:
        """Host copies of the live particles, rows in particle-id order."""
        n = self.count
        rows, ids = self.rows(n), np.empty(n, np.int32)
        self.pack(rows, ids)
        rows = rows[np.argsort(ids, kind="stable")]
        d = self.dim
        return {"x": np.ascontiguousarray(rows[:, :d]), "v": np.ascontiguousarray(rows[:, d:2 * d]),
                "density": rows[:, 2 * d].copy(), "pressure": rows[:, 2 * d + 1].copy()}

    # Host transfers go through these kernels, not a to_numpy or from_numpy per field: each of those
    # compiles a kernel of its own for each field of each scene (0.4 s of a small scene's 2 s of
    # compiling) and costs a launch (about half a millisecond a frame in the window).
    def rows(self, n: int | None = None) -> np.ndarray:
        """A host buffer for pack and unpack: a row per slot (`n`, else the capacity), holding x, v,
        density and pressure, float32."""
        return np.zeros((self.capacity if n is None else n, 2 * self.dim + 2), np.float32)

    @ti.kernel
    def pack(self, rows: ti.types.ndarray(), ids: ti.types.ndarray()):
        """The live slots' rows (see `rows`) and ids, in slot order."""
        for i in range(self.n[None]):
            for a in ti.static(range(self.dim)):
                rows[i, a] = self.x[i][a]
                rows[i, self.dim + a] = self.v[i][a]
            rows[i, 2 * self.dim] = self.density[i]
            rows[i, 2 * self.dim + 1] = self.pressure[i]
            ids[i] = self.id[i]

    @ti.kernel
    def unpack(self, rows: ti.types.ndarray()):
        """The live slots from rows that `pack` wrote (slot order)."""
        for i in range(self.n[None]):
            for a in ti.static(range(self.dim)):
                self.x[i][a] = rows[i, a]
                self.v[i][a] = rows[i, self.dim + a]
            self.density[i] = rows[i, 2 * self.dim]
            self.pressure[i] = rows[i, 2 * self.dim + 1]

    @ti.kernel
    def _load(self, rows: ti.types.ndarray(), n: ti.i32):
        """Every slot from rows of x and v (set_state); ids in slot order, density and pressure 0."""
        for i in range(self.capacity):
            for a in ti.static(range(self.dim)):
                self.x[i][a] = rows[i, a]
                self.v[i][a] = rows[i, self.dim + a]
            self.id[i] = i
            self.density[i] = 0.0
            self.pressure[i] = 0.0
        self.n[None] = n

"""Emitters, `[[emitter]]`: nozzles that add fluid while a scene runs, into slots reserved at build.

A nozzle (geometry.nozzle) is a row (2D) or a disc (3D) of lattice points Δx apart across the jet,
centred on `position` and normal to `direction`. While an emitter is enabled and start ≤ t < stop,
it has emitted exactly floor(rate · τ) particles by the time it has been active for τ seconds (never
more than its `capacity`), taking the nozzle points in turn. Particle k leaves at τ_k = (k + 1)/rate
and is placed where it would be had it left then: speed · (τ − τ_k) down the jet. The default rate,
speed × (points across the nozzle) / Δx, lays the particles one Δx apart along the jet: a continuous
stream.

A new particle is placed through the scene's walls (Boundary.apply), as every step's positions are:
one that left near an obstacle or a wall and would be placed across it, a fast jet's within a step,
is put on the surface instead (the config refuses a nozzle inside an obstacle).

New particles take the next free slots, and since slots beyond the live count are never reordered,
slot n still holds id n: ids continue after the last. The host keeps the count (it sees every step),
so emitting costs no read-back beyond the `enabled` flags, a field the window may switch.
"""
import math

import numpy as np
import taichi as ti

from .geometry import nozzle, unit


@ti.data_oriented
class Emitters:
    def __init__(self, tables: list, dim: int, spacing: float, rest_density: float):
        self.tables = tables
        self.count = len(tables)
        self.capacity = sum(t["capacity"] for t in tables)
        self.rest_density = rest_density
        points = [nozzle(t["position"], t["direction"], t["size"], spacing) for t in tables]
        self.nozzle_start = [int(sum(len(p) for p in points[:k])) for k in range(self.count)]
        self.nozzle_count = [len(p) for p in points]
        total = max(1, sum(self.nozzle_count))
        self.nozzle = ti.Vector.field(dim, ti.f32, total)
        self.velocity = ti.Vector.field(dim, ti.f32, max(1, self.count))
        self.enabled = ti.field(ti.i32, max(1, self.count))  # the window's switch, one per emitter
        self.points = points
        self.particles = self.boundary = None

    def bind(self, particles, boundary):
        """The particles to emit into, and the walls (boundary/) each new particle is placed through."""
        self.particles, self.boundary = particles, boundary

    def reset(self):
        """The start of a run (fields are first written here, once the scene has all of its own)."""
        if self.count:
            self.nozzle.from_numpy(np.concatenate(self.points).astype(np.float32))
            jets = [unit(t["direction"]) * t["speed"] for t in self.tables]
            self.velocity.from_numpy(np.array(jets, np.float32))
        for k, t in enumerate(self.tables):
            self.enabled[k] = int(t["enabled"])
        self.active_time = [0.0] * self.count  # seconds each has been enabled and running
        self.emitted = [0] * self.count

    def toggle(self, k: int = 0):
        self.enabled[k] = 1 - self.enabled[k]

    def emit(self, time: float, dt: float) -> int:
        """After a step from time − dt to time: add what each emitter owes; returns how many."""
        if not self.count:
            return 0
        enabled = self.enabled.to_numpy()
        added = 0
        for k, t in enumerate(self.tables):
            lo, hi = max(time - dt, t["start"]), min(time, t["stop"])
            if not enabled[k] or hi <= lo:
                continue
            self.active_time[k] += hi - lo
            tau = self.active_time[k]
            target = min(math.floor(t["rate"] * tau + 1e-6), t["capacity"])  # f32 steps add up inexactly
            new = target - self.emitted[k]
            if new > 0:
                first = self.emitted[k]
                age = tau - (first + 1) / t["rate"] + (time - hi)
                self._emit(k, self.nozzle_start[k], self.nozzle_count[k], first, new, age, 1.0 / t["rate"])
                self.emitted[k] = target
                added += new
        return added

    @ti.kernel
    def _emit(self, k: ti.i32, start: ti.i32, points: ti.i32, first: ti.i32, count: ti.i32,
              age: ti.f32, interval: ti.f32):
        n0 = self.particles.n[None]
        u = self.velocity[k]
        for q in range(count):
            s = n0 + q
            x, v = self.boundary.apply(self.nozzle[start + (first + q) % points] + (age - q * interval) * u, u)
            self.particles.x[s] = x
            self.particles.v[s] = v
            self.particles.density[s] = self.rest_density
            self.particles.pressure[s] = 0.0
        self.particles.n[None] = n0 + count

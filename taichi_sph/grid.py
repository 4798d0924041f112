"""The dynamic uniform grid, rebuilt every step: a counting sort of particle slots by cell.

Cell size = support radius h, so every neighbour of a particle lies in the 3^dim cells around its
own. Cells are numbered with x fastest, so the three cells of one x-row are contiguous in the
sorted arrays: a neighbour query reads 3^(dim-1) contiguous slot ranges, not 3^dim cells.

A rebuild is: count particles per cell with atomics, an exclusive prefix sum (scan.py), a scatter,
a per-cell sort that makes the order deterministic, then a gather that reorders the particle fields so
that neighbours sit close in memory. There is no cap on particles per cell or neighbours per particle.
"""
import math

import taichi as ti

from .scan import PrefixSum


@ti.data_oriented
class Grid:
    def __init__(self, particles, lower, upper, cell_size: float):
        dim = particles.dim
        self.dim = dim
        self.particles = particles
        self.cell_size = float(cell_size)
        self.h = self.cell_size  # neighbours are the particles closer than one cell
        self.lower = [float(a) for a in lower]
        self.res = [max(1, math.ceil((float(hi) - float(lo)) / cell_size - 1e-6)) for lo, hi in zip(lower, upper)]
        self.num_cells = math.prod(self.res)
        cap = particles.capacity
        # cell_start[c] .. cell_start[c+1] is cell c's slot range after the sort.
        self.cell_start = ti.field(ti.i32, self.num_cells + 1)
        self.cell_of = ti.field(ti.i32, cap)  # cell of each slot (before the sort)
        self.rank = ti.field(ti.i32, cap)  # arrival order of each slot in its cell
        self.src = ti.field(ti.i32, cap)  # sorted slot -> slot it came from
        self.scan = PrefixSum(self.num_cells)
        self.tmp_vec = ti.Vector.field(dim, ti.f32, cap)
        self.tmp_f32 = ti.field(ti.f32, cap)
        self.tmp_i32 = ti.field(ti.i32, cap)
        # The fields that carry state from step to step; solvers may add their own.
        self.carried = [particles.x, particles.v, particles.id]

    def carry(self, field):
        """Keep `field` (one value per slot) attached to its particle through every rebuild."""
        self._buffer_for(field)
        self.carried.append(field)

    def _buffer_for(self, field):
        if isinstance(field, ti.MatrixField):
            if field.n != self.dim or field.m != 1:
                raise ValueError("only dim-vectors and scalars can be carried through the sort")
            return self.tmp_vec
        return self.tmp_f32 if field.dtype == ti.f32 else self.tmp_i32

    # --- cells -------------------------------------------------------------------------------
    @ti.func
    def cell_coord(self, p):
        c = ti.cast(ti.floor((p - ti.Vector(self.lower)) * (1.0 / self.cell_size)), ti.i32)
        return ti.max(ti.min(c, ti.Vector(self.res) - 1), 0)

    @ti.func
    def cell_index(self, c):
        idx = c[self.dim - 1]
        for a in ti.static(range(self.dim - 2, -1, -1)):
            idx = idx * self.res[a] + c[a]
        return idx

    # --- rebuild -----------------------------------------------------------------------------
    @ti.func
    def build(self):
        """Sort the live slots by cell. Call at the top level of a kernel (its loops stay parallel)."""
        x = ti.static(self.particles.x)
        n = self.particles.n[None]
        for c in range(self.num_cells + 1):
            self.cell_start[c] = 0
        for i in range(n):
            c = self.cell_index(self.cell_coord(x[i]))
            self.cell_of[i] = c
            self.rank[i] = ti.atomic_add(self.cell_start[c], 1)
        self.scan.run(self.cell_start)
        for i in range(n):
            self.src[self.cell_start[self.cell_of[i]] + self.rank[i]] = i
        # Atomics hand out ranks in whatever order threads arrive; sorting each cell's slots by where
        # they came from makes the new order a function of the old one, so runs are reproducible.
        for c in range(self.num_cells):
            lo, hi = self.cell_start[c], self.cell_start[c + 1]
            for k in range(lo + 1, hi):
                s = self.src[k]
                m = k
                while m > lo and self.src[m - 1] > s:
                    self.src[m] = self.src[m - 1]
                    m -= 1
                self.src[m] = s
        for f in ti.static(self.carried):
            tmp = ti.static(self._buffer_for(f))
            for k in range(n):
                tmp[k] = f[self.src[k]]
            for k in range(n):
                f[k] = tmp[k]

    @ti.kernel
    def update(self):
        """The rebuild as a kernel of its own."""
        self.build()

    # --- queries -----------------------------------------------------------------------------
    @ti.func
    def for_each_neighbor(self, i, xi, task: ti.template(), acc: ti.template()):
        """Call task(i, j, x_i − x_j, |x_i − x_j|², acc) for every slot j with |x_i − x_j| < h.

        j = i is included (density needs it). Reads the sorted order: call after `build`.
        """
        x = ti.static(self.particles.x)
        h2 = self.h * self.h
        c = self.cell_coord(xi)
        x_lo = ti.max(c[0] - 1, 0)
        x_hi = ti.min(c[0] + 1, self.res[0] - 1)
        for off in ti.static(ti.grouped(ti.ndrange(*([(-1, 2)] * (self.dim - 1))))):
            row = c
            inside = True
            for a in ti.static(range(1, self.dim)):
                row[a] = c[a] + off[a - 1]
                if row[a] < 0 or row[a] >= self.res[a]:
                    inside = False
            if inside:
                row[0] = x_lo
                start = self.cell_start[self.cell_index(row)]
                row[0] = x_hi
                end = self.cell_start[self.cell_index(row) + 1]
                for j in range(start, end):
                    rij = xi - x[j]
                    r2 = rij.dot(rij)
                    if r2 < h2:
                        task(i, j, rij, r2, acc)

"""The dynamic uniform grid, rebuilt every step: a counting sort of particle slots by cell.

Cell size = support radius h, so every neighbour of a particle lies in the 3^dim cells around its
own. Cells are numbered with x fastest, so the three cells of one x-row are contiguous in the
sorted arrays: a neighbour query reads 3^(dim-1) contiguous slot ranges, not 3^dim cells.

A rebuild is: count particles per cell with atomics, an exclusive prefix sum (scan.py), a scatter,
a per-cell sort that makes the order deterministic, then a gather that reorders the particle fields so
that neighbours sit close in memory. There is no cap on particles per cell or neighbours per particle.

Every solver sums over neighbours one way, `for_all_neighbors(pair, wall, start, done)`: a pass names
what it sums as a struct, starts it (zero, or with particle i's own values that pair reads), adds each
neighbour's share in `pair` (and each boundary particle's in `wall`, or None), and uses the sums in
`done`. For example a particle-separation pass (one PBF iteration: the density and λ, then the position
correction), in a solver's kernel:

    Lambda = ti.types.struct(fluid=ti.f32, wall=ti.f32, grad=vec, grad2=ti.f32)
    Shift = ti.types.struct(dp=vec, lam=ti.f32)

    @ti.func
    def _lambda_pair(self, i, j, rij, r2, s: ti.template()):
        self.density_pair(i, j, rij, r2, s)            # s.fluid += W(r²) (solvers/base.py)
        g = self.kernels.spiky_grad(rij, ti.sqrt(r2))
        s.grad += g
        s.grad2 += g.dot(g)

    @ti.func
    def _lambda_done(self, i, s):
        rho = self.density(s)                            # m s.fluid + s.wall
        self.lam[i] = ...

    @ti.func
    def _shift_start(self, i):
        return Shift(lam=self.lam[i])                    # read once, not once per neighbour

    @ti.func
    def _shift_pair(self, i, j, rij, r2, s: ti.template()):
        s.dp += (s.lam + self.lam[j]) * self.kernels.spiky_grad(rij, ti.sqrt(r2))

    @ti.kernel
    def separate(self):
        self.grid.build()
        self.grid.for_all_neighbors(self._lambda_pair, self.boundary.density_wall, Lambda, self._lambda_done)
        self.grid.for_all_neighbors(self._shift_pair, None, self._shift_start, self._shift_done)

Passes run one after another inside a kernel (each is a parallel loop); a pass must not write in
`done` what its own `pair` reads. pbf.py's constraints and corrections are the full version.
`for_each_neighbor(i, xi, task, acc)` is the plain query around any one point (tests and probes).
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
        # How many particles of a cell share their candidates in for_all_neighbors (measured on 2 CPU
        # cores): for an untested sum about one cell's worth at h = 2Δx (4 in 2D, 8 in 3D); for a
        # tested one 4 in 2D, but 1 in 3D, where lanes would evaluate ~6x the 33 neighbours in h.
        self.lanes = 4 if dim == 2 else 8
        self.tested_lanes = 4 if dim == 2 else 1
        # The boundary particles' grid (boundary/particles.py), whose particles for_all_neighbors
        # passes to `wall`; None without them. Its cells must be this grid's size. The boundary
        # particles' own grid has the fluid's here: their sums over the fluid are its `wall` terms.
        self.boundary = None
        # The fields that carry state from step to step, each with a buffer for the reorder; solvers
        # may add their own.
        self.carried = []
        for field in (particles.x, particles.v, particles.id):
            self.carry(field)

    def carry(self, field):
        """Keep `field` (one value per slot) attached to its particle through every rebuild."""
        if isinstance(field, ti.MatrixField):
            buffer = ti.Vector.field(field.n, field.dtype, self.particles.capacity)
        else:
            buffer = ti.field(field.dtype, self.particles.capacity)
        self.carried.append((field, buffer))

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
        # Atomics hand out ranks in whatever order threads arrive; sorting each cell's slots (by x,
        # then by where they came from) makes the new order a function of the state, so runs are
        # reproducible. Sorting by x also puts a row's neighbours of a particle in runs, which the
        # branch predictor of the force loop likes (3-4% faster once the flow is disordered).
        for c in range(self.num_cells):
            lo, hi = self.cell_start[c], self.cell_start[c + 1]
            for k in range(lo + 1, hi):
                s = self.src[k]
                key = x[s][0]
                m = k
                while m > lo and (x[self.src[m - 1]][0] > key
                                  or (x[self.src[m - 1]][0] == key and self.src[m - 1] > s)):
                    self.src[m] = self.src[m - 1]
                    m -= 1
                self.src[m] = s
        # Two passes for all carried fields together (one parallel task each, not two per field).
        for k in range(n):
            for f, tmp in ti.static(self.carried):
                tmp[k] = f[self.src[k]]
        for k in range(n):
            for f, tmp in ti.static(self.carried):
                f[k] = tmp[k]

    @ti.kernel
    def update(self):
        """The rebuild as a kernel of its own."""
        self.build()

    # --- queries -----------------------------------------------------------------------------
    # The 3^(dim-1) rows around a cell (rows run along x) are visited by a loop at run time, not
    # unrolled: unrolled, every neighbour sum was compiled 3^(dim-1) times over (a 3D flip step with
    # boundary particles took 20 s to compile, looped 3 s; the suite's 3D tests 4x faster). The price,
    # measured beside the unrolled code in one process (benchmarks/ab.py, both orders, 2 cores):
    # muller03 0.98 of its speed in 2D and 0.94 in 3D (±0.1).
    @ti.func
    def row_offset(self, r):
        """The offsets in the axes after x of row r in 0..3^(dim-1) − 1 (the first axis fastest)."""
        off = ti.Vector.zero(ti.i32, max(self.dim - 1, 1))
        for a in ti.static(range(self.dim - 1)):
            off[a] = (r // 3 ** a) % 3 - 1
        return off

    @ti.func
    def row_range(self, c, off):
        """The slots of the three cells c + (-1..1, off): one contiguous range, empty off the grid."""
        row = c
        inside = True
        for a in ti.static(range(1, self.dim)):
            row[a] = c[a] + off[a - 1]
            if row[a] < 0 or row[a] >= self.res[a]:
                inside = False
        start, end = 0, 0
        if inside:
            row[0] = ti.max(c[0] - 1, 0)
            start = self.cell_start[self.cell_index(row)]
            row[0] = ti.min(c[0] + 1, self.res[0] - 1)
            end = self.cell_start[self.cell_index(row) + 1]
        return start, end

    @ti.func
    def columns_range(self, row, c0, c1):
        """The slots of cells c0 .. c1 − 1 along x in row `row` (the linear index of the cell's other
        axes): one contiguous range."""
        return self.cell_start[row * self.res[0] + c0], self.cell_start[row * self.res[0] + c1]

    @ti.func
    def for_each_neighbor(self, i, xi, task: ti.template(), acc: ti.template()):
        """Call task(i, j, x_i − x_j, |x_i − x_j|², acc) for every slot j with |x_i − x_j| < h.

        j = i is included (density needs it). Reads the sorted order: call after `build`.
        """
        c = self.cell_coord(xi)
        for r in range(3 ** (self.dim - 1)):
            start, end = self.row_range(c, self.row_offset(r))
            for j in range(start, end):
                rij = xi - self.particles.x[j]
                r2 = rij.dot(rij)
                if r2 >= self.h * self.h:
                    continue  # (not an `if` around the call: LLVM vectorises this form better)
                task(i, j, rij, r2, acc)

    @ti.func
    def cell_of_index(self, idx):
        c = ti.Vector.zero(ti.i32, self.dim)
        for a in ti.static(range(self.dim)):
            c[a] = idx % self.res[a]
            idx //= self.res[a]
        return c

    @ti.func
    def for_all_neighbors(self, pair: ti.template(), wall: ti.template(), start: ti.template(),
                          done: ti.template(), lanes: ti.template() = 0, test: ti.template() = True,
                          near: ti.template() = False):
        """For every live slot i: s = start(i); pair(i, j, x_i − x_j, r², s) over the slots j near i;
        wall(i, b, x_i − x_b, r², s) over the boundary particles b near i (when `boundary` is set and
        wall is not None); then done(i, s). Call at the top level of a kernel, after `build`. pair may
        be None too: the boundary particles' grid sums only over the fluid (its `boundary`).

        s is a ti.types.struct: its sums, and the values of particle i that pair reads for every
        neighbour. start is that struct type (all zero), or a ti.func of i returning it with those
        values filled in: read there, they are loaded once per particle, not once per neighbour.

        The particles of one cell share their candidates (the slots of the 3^dim cells around it):
        each x_j is loaded once for `lanes` particles (0: the grid's choice, below) and the same
        arithmetic runs across them, which the compiler can turn into SIMD. With `test`, a candidate
        that no lane has within h is skipped, but the other lanes still see it; without `test` (for
        sums as cheap as the test, such as density) every lane sees every candidate. So each pair and
        wall term must vanish for r² ≥ h² (the kernels do; a count adds ti.select(r2 < h2, 1, 0)),
        and `lanes` and `test` change only the speed. lanes=0 takes the grid's `lanes` for an untested
        sum and `tested_lanes` for a tested one; the heaviest sums (the largest structs) run fastest
        with one lane. benchmarks/passes.py measures each pass.

        `near` (one lane): for pair and wall terms that vanish beyond h/2, only the 2^dim cells
        nearest x_i, which hold every slot within h/2 of it (a quarter of the candidates in 2D, 8 of
        27 cells in 3D).

        Parameters read inside pair, wall and done are read inside the parallel loop (read outside
        it, Taichi re-loads them per neighbour from global temporaries, 2x slower).
        """
        x = ti.static(self.particles.x)
        n = ti.static(lanes or (self.tested_lanes if test else self.lanes))
        begin = ti.static(_starter(start))
        if ti.static(near):
            for i in range(self.particles.n[None]):
                xi = x[i]
                s = begin(i)
                if ti.static(_given(pair)):
                    self._near_rows(i, xi, pair, s)
                if ti.static(self._sums_walls(wall)):
                    self.boundary._near_rows(i, xi, wall, s)
                done(i, s)
        elif ti.static(n == 1):
            # One lane: a loop over the particles, not over the cells (muller03's 3D force pass ran
            # 1.45x faster so on 2 idle cores).
            for i in range(self.particles.n[None]):
                xi = x[i]
                s = begin(i)
                if ti.static(_given(pair)):
                    self._lane_rows(self.cell_coord(xi), [i], [xi], pair, [s], test)
                if ti.static(self._sums_walls(wall)):
                    self.boundary._lane_rows(self.boundary.cell_coord(xi), [i], [xi], wall, [s], test)
                done(i, s)
        else:
            for cell in range(self.num_cells):
                lo, hi = self.cell_start[cell], self.cell_start[cell + 1]
                c = self.cell_of_index(cell)
                base = lo
                while base < hi:
                    # Unused lanes repeat the cell's last particle and are not written.
                    idx = [ti.min(base + k, hi - 1) for k in ti.static(range(n))]
                    X = [x[idx[k]] for k in ti.static(range(n))]
                    sums = [begin(idx[k]) for k in ti.static(range(n))]
                    if ti.static(_given(pair)):
                        self._lane_rows(c, idx, X, pair, sums, test)
                    if ti.static(self._sums_walls(wall)):
                        # Both grids have cells of size h: the boundary cells around this cell's
                        # centre hold every boundary particle within h of its particles.
                        centre = ti.Vector(self.lower) + (c + 0.5) * self.cell_size
                        self.boundary._lane_rows(self.boundary.cell_coord(centre), idx, X, wall, sums, test)
                    for k in ti.static(range(n)):
                        if base + k < hi:
                            done(idx[k], sums[k])
                    base += n

    def _sums_walls(self, wall) -> bool:
        return wall is not None and self.boundary is not None

    @ti.func
    def _lane_rows(self, c, idx: ti.template(), X: ti.template(), task: ti.template(), sums: ti.template(),
                   test: ti.template()):
        """task(idx[k], j, X[k] − x_j, r², sums[k]) for every lane k and every slot j around cell c."""
        n = ti.static(len(idx))
        for r in range(3 ** (self.dim - 1)):
            start, end = self.row_range(c, self.row_offset(r))
            for j in range(start, end):
                xj = self.particles.x[j]
                rij = [X[k] - xj for k in ti.static(range(n))]
                r2 = [rij[k].dot(rij[k]) for k in ti.static(range(n))]
                if ti.static(test):
                    near = r2[0]
                    for k in ti.static(range(1, n)):
                        near = ti.min(near, r2[k])
                    if near >= self.h * self.h:
                        continue  # (`continue`, not an `if` around the body: it compiles 2x faster)
                for k in ti.static(range(n)):
                    task(idx[k], j, rij[k], r2[k], sums[k])

    @ti.func
    def _near_rows(self, i, xi, task: ti.template(), s: ti.template()):
        """task(i, j, x_i − x_j, r², s) for every slot j of the 2^dim cells nearest x_i: per axis its
        own cell and the neighbour on the side of the cell's centre that x_i lies on."""
        f = (xi - ti.Vector(self.lower)) * (1.0 / self.cell_size)
        c = self.cell_coord(xi)
        lo, hi = c, c
        for a in ti.static(range(self.dim)):
            if f[a] - c[a] < 0.5:
                lo[a] = ti.max(c[a] - 1, 0)
            else:
                hi[a] = ti.min(c[a] + 1, self.res[a] - 1)
        for r in range(2 ** (self.dim - 1)):
            row = lo
            for a in ti.static(range(1, self.dim)):
                row[a] = lo[a] + ((r >> (a - 1)) & 1)
            inside = True
            for a in ti.static(range(1, self.dim)):
                if row[a] > hi[a]:
                    inside = False
            if inside:  # the row's two cells (or one, at the grid's edge): one contiguous range
                row[0] = lo[0]
                start = self.cell_start[self.cell_index(row)]
                row[0] = hi[0]
                for j in range(start, self.cell_start[self.cell_index(row) + 1]):
                    rij = xi - self.particles.x[j]
                    task(i, j, rij, rij.dot(rij), s)


def _given(task) -> bool:
    return task is not None  # (`is not` is Python's, not Taichi's: called in ti.static)


def _starter(start):
    """for_all_neighbors' start as a function of i: a struct type starts at zero."""
    if not isinstance(start, ti.lang.struct.StructType):
        return start

    @ti.func
    def zero(i):
        return start()

    return zero

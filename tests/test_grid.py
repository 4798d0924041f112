"""Neighbour search through the dynamic grid equals brute force, in 2D and 3D."""
import numpy as np
import pytest
import taichi as ti

from taichi_sph.grid import Grid
from taichi_sph.particles import Particles


@ti.data_oriented
class NeighbourLists:
    """Every neighbour (by particle id) that the grid reports for every particle."""

    def __init__(self, grid, n):
        self.grid = grid
        self.count = ti.field(ti.i32, n)
        self.ids = ti.field(ti.i32, (n, n))

    @ti.func
    def _record(self, i, j, rij, r2, row: ti.template()):
        k = self.count[row]
        self.ids[row, k] = self.grid.particles.id[j]
        self.count[row] = k + 1

    @ti.kernel
    def collect(self):
        x, ids = ti.static(self.grid.particles.x, self.grid.particles.id)
        for i in range(self.grid.particles.n[None]):
            row = ids[i]
            self.count[row] = 0
            self.grid.for_each_neighbor(i, x[i], self._record, row)

    def sets(self):
        self.collect()
        count, ids = self.count.to_numpy(), self.ids.to_numpy()
        return [set(ids[i, : count[i]].tolist()) for i in range(len(count))]


@ti.data_oriented
class NearLists(NeighbourLists):
    """The neighbours within h/2 that for_all_neighbors(near=True) reports (its 2^dim nearest cells)."""

    Row = ti.types.struct(row=ti.i32)

    @ti.func
    def _start(self, i):
        return self.Row(row=self.grid.particles.id[i])

    @ti.func
    def _near(self, i, j, rij, r2, s: ti.template()):
        if r2 < 0.25 * self.grid.h * self.grid.h:
            self._record(i, j, rij, r2, s.row)

    @ti.func
    def _done(self, i, s):
        pass

    @ti.kernel
    def collect(self):
        for k in self.count:
            self.count[k] = 0
        self.grid.for_all_neighbors(self._near, None, self._start, self._done, near=True)


def brute_force(x, h):
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    return [set(np.nonzero(row < h * h)[0].tolist()) for row in d2]


def grid_neighbours(x, lower, upper, h, lists=NeighbourLists):
    n, dim = x.shape
    ps = Particles(dim, n)
    ps.set_state(x.astype(np.float32))
    grid = Grid(ps, lower, upper, h)
    grid.update()
    # After the sort the slots are in cell order, but the ids still say which particle is where.
    sorted_ids = ps.id.to_numpy()[:n]
    assert sorted(sorted_ids.tolist()) == list(range(n))
    np.testing.assert_array_equal(ps.x.to_numpy()[:n], x.astype(np.float32)[sorted_ids])
    return lists(grid, n).sets()


def check(x, lower, upper, h):
    """The grid's neighbours within h, and its nearest cells' within h/2, against brute force."""
    x = x.astype(np.float32)
    expected = brute_force(x.astype(np.float64), h)
    got = grid_neighbours(x, lower, upper, h)
    assert got == expected
    assert grid_neighbours(x, lower, upper, h, NearLists) == brute_force(x.astype(np.float64), 0.5 * h)
    return sum(len(s) for s in got)


@pytest.mark.parametrize("dim", [2, 3])
def test_random_points(dim):
    rng = np.random.default_rng(dim)
    lower, upper = [0.0] * dim, [1.0, 0.7, 0.5][:dim]
    x = rng.uniform(lower, upper, size=(600, dim))
    pairs = check(x, lower, upper, h=0.11)
    assert pairs > 600 * 3  # the case is not trivially empty


@pytest.mark.parametrize("dim", [2, 3])
def test_dense_clump_in_one_cell(dim):
    # Every particle in one cell: no cap on particles per cell or neighbours per particle.
    rng = np.random.default_rng(10 + dim)
    h = 0.1
    lower, upper = [0.0] * dim, [1.0] * dim
    x = 0.52 + rng.uniform(0, 0.02, size=(700, dim))
    pairs = check(x, lower, upper, h)
    assert pairs == 700 * 700


@pytest.mark.parametrize("dim", [2, 3])
def test_points_on_faces_and_corners(dim):
    # Particles exactly on the domain's faces and corners, where neighbour cells fall off the grid.
    h = 0.1
    lower, upper = [-0.5] * dim, [0.5, 0.3, 0.45][:dim]
    rng = np.random.default_rng(20 + dim)
    corners = np.array([[upper[a] if m >> a & 1 else lower[a] for a in range(dim)] for m in range(1 << dim)])
    faces = rng.uniform(lower, upper, size=(300, dim))
    axis = rng.integers(0, dim, size=300)
    side = rng.integers(0, 2, size=300)
    faces[np.arange(300), axis] = np.where(side, np.array(upper)[axis], np.array(lower)[axis])
    near = corners[rng.integers(0, len(corners), 200)] + rng.uniform(-0.05, 0.05, (200, dim))
    near = np.clip(near, lower, upper)
    x = np.concatenate([corners, faces, near])
    check(x, lower, upper, h)


def test_domain_not_a_multiple_of_h():
    # The last cell row is partial: particles there must still find their neighbours.
    rng = np.random.default_rng(5)
    lower, upper = [0.0, 0.0], [1.03, 0.57]
    x = rng.uniform(lower, upper, size=(500, 2))
    check(x, lower, upper, h=0.1)

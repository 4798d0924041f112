"""Boundary particles (`boundary.method = "particles"`, Akinci et al. 2012): walls that fluid can feel.

The container walls and every obstacle are sampled with one layer of static particles, Δx apart and
Δx/2 behind the surface, so that a fluid particle resting on a wall (Δx/2 in front of it, as the
initial lattice is) sees them where the missing fluid would be. Each contributes to a fluid particle's
density as Ψ_b W(x_i − x_b), and acts like fluid at rest density carrying the fluid particle's own
pressure (pressure mirroring), so that next to a wall density and pressure are those of the fluid
inside, and the fluid neither sticks to the wall nor bounces off it.

Ψ_b comes from the boundary particle's own neighbourhood, as in Akinci et al.: Ψ_b ∝ 1/Σ_k W(x_b − x_k)
over boundary particles k, so that where the sampling is denser (corners, curved or overlapping
surfaces) each one weighs less. The constant is fixed on a flat wall, the way the fluid's mass is
fixed on its lattice: Ψ_b = m Σ_flat / Σ_k W_bk, where Σ_flat is that sum in a flat wall, so that a
flat wall weighs exactly the missing layer of fluid. (Akinci's ρ0/Σ_k W_bk overweights a single layer
by 1.7× in 2D at h = 2Δx: fluid would rest a particle further from the wall than it started.)

No-slip (Adami, Hu & Adams 2012): the viscous terms see each boundary particle move at
v_b = 2 v_wall − ṽ_b, ṽ_b = Σ_f v_f W_bf / Σ_f W_bf the Shepard average of the fluid around it (walls
are at rest: v_b = −ṽ_b, 0 with no fluid near), so that the velocity interpolated across the wall
vanishes on its surface. A single layer is enough at h = 2Δx: a fluid particle on the lattice sees
only the wall row Δx/2 behind the surface (the next row is h away), and the fluid row it averages is
the mirror image, Δx/2 in front, so v_b is the mirror velocity exactly there. Solvers scale their
wall viscosity by `boundary.friction` (1: no-slip, 0: no wall viscosity, the fluid slips).

The set is static: its own grid is built once, and the fluid grid's `for_all_neighbors` sums over it
(its `wall` terms) beside the fluid. The other way round, the boundary grid's `for_all_neighbors`
sums over the fluid (attach), for ṽ_b.
"""
import numpy as np
import taichi as ti

from .. import lattice
from ..geometry import box_shell, surface_samples
from ..grid import Grid
from ..particles import Particles


def sample(config: dict) -> np.ndarray:
    """The container's walls Δx/2 outside the box, and every obstacle Δx/2 inside its surface; points
    too far outside the domain for any fluid particle to see are dropped."""
    dom, spacing = config["domain"], config["fluid"]["spacing"]
    half = 0.5 * spacing
    parts = [box_shell([a - half for a in dom["lower"]], [b + half for b in dom["upper"]], spacing)]
    parts += [surface_samples(t, spacing) for t in config["obstacle"]]
    pts = np.concatenate(parts)
    h = config["fluid"]["smoothing_radius"]
    near = np.all((pts > np.asarray(dom["lower"]) - h) & (pts < np.asarray(dom["upper"]) + h), axis=1)
    return pts[near].astype(np.float32)


@ti.data_oriented
class BoundaryParticles:
    def __init__(self, config: dict):
        dom, fluid = config["domain"], config["fluid"]
        self.points = sample(config)
        self.dim = self.points.shape[1]
        self.count = len(self.points)
        self.spacing = float(fluid["spacing"])
        self.h = float(fluid["smoothing_radius"])
        self.rest_density = float(fluid["rest_density"])
        self.store = Particles(self.dim, self.count)  # their fields, the shape the grid sorts
        h = self.h
        self.grid = Grid(self.store, [a - h for a in dom["lower"]], [b + h for b in dom["upper"]], h)
        self.x = self.store.x
        self.psi = ti.field(ti.f32, self.count)  # Ψ_b, kg: the fluid mass a boundary particle stands for
        self.v = self.store.v  # v_b, what the viscous terms see (extrapolate_velocity)
        self.VelocitySum = ti.types.struct(w=ti.f32, v=ti.types.vector(self.dim, ti.f32))
        self.fluid = None

    def attach(self, fluid_grid):
        """Sum over the fluid of `fluid_grid` in this set's own `for_all_neighbors` (its `wall` terms)."""
        self.fluid = fluid_grid.particles
        self.grid.boundary = fluid_grid

    def build(self, kernel, name: str, host_w, mass: float):
        """Place the particles in their grid (once: the set never moves) and compute Ψ_b for a solver's
        density kernel: `getattr(kernel, name)` is its Taichi W(r²), `host_w` the same W(r) in numpy,
        `mass` its fluid particle mass."""
        self.store.set_state(self.points)
        self._w = getattr(kernel, name)
        flat = lattice.lattice_sum(self.dim, self.spacing, self.h, host_w, layer=True)
        self._volumes(mass * flat)

    @ti.func
    def _volume_pair(self, b, k, rbk, r2, s: ti.template()):
        s.w += self._w(r2)

    @ti.func
    def _volume_done(self, b, s):
        self.psi[b] = s.w

    @ti.kernel
    def _volumes(self, scale: ti.f32):
        self.grid.build()  # in this kernel, not one of its own: one compile fewer per scene
        self.grid.for_all_neighbors(self._volume_pair, None, ti.types.struct(w=ti.f32), self._volume_done,
                                    test=False)
        for b in range(self.count):
            self.psi[b] = scale / self.psi[b]

    @ti.func
    def _velocity_fluid(self, b, f, rbf, r2, s: ti.template()):
        w = self._w(r2)
        s.w += w
        s.v += w * self.fluid.v[f]

    @ti.func
    def _velocity_done(self, b, s):
        self.v[b] = -s.v / s.w if s.w > 0.0 else ti.Vector.zero(ti.f32, self.dim)

    @ti.func
    def extrapolate_velocity(self):
        """v_b = −ṽ_b (Adami et al. 2012, a wall at rest), for the fluid's current velocities. Call at
        the top level of a kernel, after the fluid grid's build."""
        self.grid.for_all_neighbors(None, self._velocity_fluid, self.VelocitySum, self._velocity_done)

    @ti.func
    def for_each_neighbor(self, i, xi, task: ti.template(), acc: ti.template()):
        """task(i, b, x_i − x_b, |x_i − x_b|², acc) for every boundary particle b within h of xi."""
        self.grid.for_each_neighbor(i, xi, task, acc)

    @ti.func
    def density_term(self, i, b, rib, r2, s: ti.template()):
        """A density sum's wall term (Grid.for_all_neighbors): s.wall += Ψ_b W(x_i − x_b)."""
        s.wall += self.psi[b] * self._w(r2)

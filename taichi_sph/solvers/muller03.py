"""`muller03`: the seed's Algorithm 1 (Müller, Charypar & Gross 2003).

Per step: rebuild the grid; density by poly6 (eq. 2) and pressure p = k(ρ − ρ0) (eq. 4); the
symmetric pressure force with (p_i + p_j)/2 (eq. 5) and the symmetric viscosity force (eq. 6),
both per unit volume; acceleration a = f/ρ + g; symplectic Euler; reflecting walls.

Choices where the paper is silent:
- Particle mass m = ρ0 / Σ_j W(x_i − x_j) over the rest lattice (base.lattice_mass), so that a
  particle inside the initial block has exactly ρ0: the obvious ρ0 Δx^dim overshoots by 1.5% (2D)
  or 1.0% (3D) at h = 2 Δx, and at this stiffness the block would explode.
- h = 2 Δx by default (defaults.py): about 9 neighbours inside h in 2D and 27 in 3D on the lattice.
- Negative pressure is clamped to zero (`fluid.clamp_pressure`, on by default): at a free surface a
  particle has half its neighbours, and k(ρ − ρ0) there would tear the surface apart (the tensile
  instability). With the clamp off, the paper's p = k(ρ − ρ0) as written pulls the surface
  together a little, a weak surface tension.
- Forces on i and j are equal and opposite: F_i = (m/ρ_i) f_i, so the pair term
  m² (p_i + p_j)/(2 ρ_i ρ_j) ∇W_ij is antisymmetric and momentum is conserved exactly.
- k, μ and dt default to values derived from the scene (defaults.py): k = c² for a sound speed c
  ten times the largest free-fall speed, μ a small artificial viscosity ∝ ρ0 h c, dt 0.4 of the
  stability bound.
"""
import taichi as ti

from .base import Solver


@ti.data_oriented
class Muller03(Solver):
    name = "muller03"

    def __init__(self, particles, grid, kernels, walls, forcing, config: dict):
        super().__init__(particles, grid, kernels, walls, forcing, config)
        fluid = config["fluid"]
        self.clamp_pressure = bool(fluid["clamp_pressure"])
        self.stiffness = ti.field(ti.f32, ())
        self.viscosity = ti.field(ti.f32, ())
        self.live.update({"fluid.stiffness": self.stiffness, "fluid.viscosity": self.viscosity})
        self.acc = ti.Vector.field(self.dim, ti.f32, particles.capacity)
        self.inv_density = ti.field(ti.f32, particles.capacity)

    @ti.func
    def _density_pair(self, X, xj):
        return self.kernels.poly6(self.grid.lane_dist2(X, xj))

    @ti.func
    def _boundary_force_task(self, i, b, rib, r2, f: ti.template()):
        # A boundary particle is fluid at rest density with p_i (pressure mirroring), at rest.
        psi, rho0 = self.walls.particles.psi[b], self.rest_density
        r = ti.sqrt(r2)
        f += (-psi * self.particles.pressure[i] / rho0) * self.kernels.spiky_grad(rib, r)
        mu = self.walls.friction[None] * self.viscosity[None]
        f += (mu * psi * self.kernels.viscosity_lap(r) / rho0) * (-self.particles.v[i])

    @ti.func
    def compute_density(self):
        ps = self.particles
        self.grid.lane_sums(self._density_pair, ps.density)
        for i in range(ps.n[None]):
            k = self.stiffness[None]
            rho = self.mass * ps.density[i]
            if ti.static(self.walls.has_particles):
                rho += self.walls.particles.density(i, ps.x[i])
            ps.density[i] = rho
            self.inv_density[i] = 1.0 / rho
            p = k * (rho - self.rest_density)
            if ti.static(self.clamp_pressure):
                p = ti.max(p, 0.0)
            ps.pressure[i] = p

    @ti.func
    def compute_acceleration(self):
        ps, grid, kern = self.particles, self.grid, self.kernels
        for i in range(ps.n[None]):
            # Parameters are read inside the parallel loop: read outside it, Taichi passes them
            # through global temporaries, re-loaded per neighbour under the distance test (2x slower).
            g, mu = self.gravity[None], self.viscosity[None]
            xi, vi, pi = ps.x[i], ps.v[i], ps.pressure[i]
            f = ti.Vector.zero(ti.f32, self.dim)
            c = grid.cell_coord(xi)
            for off in ti.static(grid.row_offsets):
                start, end = grid.row_range(c, off)
                for j in range(start, end):
                    rij = xi - ps.x[j]
                    r2 = rij.dot(rij)
                    if r2 >= kern.h2:
                        continue  # (`continue`, not an `if` around the body: it compiles 2x faster)
                    vj, pj, inv_rho_j = ps.v[j], ps.pressure[j], self.inv_density[j]
                    inv_r = ti.rsqrt(ti.max(r2, 1e-12 * kern.h2))  # j = i adds nothing
                    r = r2 * inv_r
                    pressure = -0.5 * (pi + pj) * kern.spiky_grad_scale(r, inv_r)
                    viscosity = mu * kern.viscosity_lap(r)
                    f += self.mass * inv_rho_j * (pressure * rij + viscosity * (vj - vi))
            if ti.static(self.walls.has_particles):
                self.walls.particles.for_each_neighbor(i, xi, self._boundary_force_task, f)
            self.acc[i] = f * self.inv_density[i] + g

    @ti.func
    def integrate(self):
        for i in range(self.particles.n[None]):
            dt = self.dt[None]
            x, v = self.particles.x[i], self.particles.v[i]
            v += dt * (self.acc[i] + self.forcing.acceleration(x, v))
            x += dt * v
            self.particles.x[i], self.particles.v[i] = self.walls.apply(x, v)

    @ti.kernel
    def step(self):
        self.grid.build()
        self.compute_density()
        self.compute_acceleration()
        self.integrate()

    @ti.kernel
    def refresh(self):
        self.grid.build()
        self.compute_density()

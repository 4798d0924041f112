"""`muller03`: the seed's Algorithm 1 (Müller, Charypar & Gross 2003).

Per step: rebuild the grid; density by poly6 (eq. 2) and pressure p = k(ρ − ρ0) (eq. 4); the
symmetric pressure force with (p_i + p_j)/2 (eq. 5) and the symmetric viscosity force (eq. 6),
both per unit volume; acceleration a = f/ρ + g; symplectic Euler; reflecting walls.

Choices where the paper is silent:
- Particle mass m = ρ0 Δx^dim: a particle is one lattice cell of fluid at rest.
- h = 2 Δx by default (config.py): about 9 neighbours inside h in 2D and 27 in 3D on the lattice.
- Negative pressure is kept (the paper's p = k(ρ − ρ0) as written) unless `fluid.clamp_pressure`:
  at a free surface the density deficit then pulls particles together a little, a weak surface
  tension; clamping at zero makes the surface spray instead.
- Forces on i and j are equal and opposite: F_i = (m/ρ_i) f_i, so the pair term
  m² (p_i + p_j)/(2 ρ_i ρ_j) ∇W_ij is antisymmetric and momentum is conserved exactly.
- k and μ default to values derived from the scene (config.py): k = c² for a sound speed c ten
  times the largest free-fall speed, μ as a small artificial viscosity ∝ ρ0 h c.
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
        self.set("fluid.stiffness", fluid["stiffness"])
        self.set("fluid.viscosity", fluid["viscosity"])
        self.acc = ti.Vector.field(self.dim, ti.f32, particles.capacity)

    @ti.func
    def _density_task(self, i, j, rij, r2, rho: ti.template()):
        rho += self.kernels.poly6(r2)

    @ti.func
    def _force_task(self, i, j, rij, r2, f: ti.template()):
        p, rho, v = ti.static(self.particles.pressure, self.particles.density, self.particles.v)
        r = ti.sqrt(r2)
        f += (-0.5 * self.mass * (p[i] + p[j]) / rho[j]) * self.kernels.spiky_grad(rij, r)
        f += (self.viscosity[None] * self.mass * self.kernels.viscosity_lap(r) / rho[j]) * (v[j] - v[i])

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
        k = self.stiffness[None]
        for i in range(self.particles.n[None]):
            rho = 0.0
            self.grid.for_each_neighbor(i, self.particles.x[i], self._density_task, rho)
            rho *= self.mass
            if ti.static(self.walls.has_particles):
                rho += self.walls.particles.density(i, self.particles.x[i])
            self.particles.density[i] = rho
            p = k * (rho - self.rest_density)
            if ti.static(self.clamp_pressure):
                p = ti.max(p, 0.0)
            self.particles.pressure[i] = p

    @ti.func
    def compute_acceleration(self):
        g = self.gravity[None]
        for i in range(self.particles.n[None]):
            f = ti.Vector.zero(ti.f32, self.dim)
            self.grid.for_each_neighbor(i, self.particles.x[i], self._force_task, f)
            if ti.static(self.walls.has_particles):
                self.walls.particles.for_each_neighbor(i, self.particles.x[i], self._boundary_force_task, f)
            self.acc[i] = f / self.particles.density[i] + g

    @ti.func
    def integrate(self):
        dt = self.dt[None]
        for i in range(self.particles.n[None]):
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

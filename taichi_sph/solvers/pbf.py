"""`pbf`: Position Based Fluids (Macklin & Müller 2013, Algorithm 1).

Per step: apply gravity and the mouse to the velocities and predict positions; find neighbours (the
grid, once per step); then `pbf.iterations` times: the density constraint C_i = ρ_i/ρ0 − 1 of every
particle, its multiplier λ_i = −C_i / (Σ_k |∇_k C_i|² + ε) (eq. 11, with the relaxation ε), and the
position correction Δp_i = (m/ρ0) Σ_j (λ_i + λ_j + s_corr) ∇W_ij (eq. 12, 14) with the artificial
pressure s_corr = −k (W(r)/W(Δq))^n, each followed by the walls; finally v = (x* − x)/Δt, vorticity
confinement f = ε (N × ω) (eq. 15, 16) and XSPH viscosity (eq. 17). Kernels as in the paper: poly6
for density, spiky for gradients.

Choices where the paper is silent:
- Masses and scales come from the rest lattice (lattice.py): m makes ρ = ρ0 there, and ε and s_corr
  are given relative to S0 = Σ_k |∇_k C_i|² of a lattice particle, so that `pbf.relaxation` and
  `pbf.scorr_k` mean the same at every resolution.
- s_corr acts as a pressure: −k (W/W(Δq))^n (Δt/Δt_ref)² / (S0 · iterations), Δt_ref the derived step.
  As the λ of a compression k it would move particles as far per step at any Δt, so the same fluid
  expanded by 10% at a quarter of the step; and it is shared by the iterations, so that raising them
  stiffens the fluid instead of inflating it.
- A density deficit is corrected only in part: C_i = ρ_i/ρ0 − 1 where ρ_i > ρ0, `pbf.cohesion` times
  that where it is less. The paper's two-sided constraint (cohesion 1) pulls a free-surface particle
  towards its neighbours, which holds sheets and jets together (surface tension), but in a tank at
  rest it clumps the surface and shakes the bulk (measured: particles at 0.9 m/s, 16% compression);
  one-sided (0) rests quietly but turns every splash into spray. 0.3 keeps both (tank: 0.1 m/s, 4%).
- |λ| is limited to λ_max (MAX_CORRECTION): a larger λ means a failed constraint (particles squeezed
  against a wall or on top of each other) and would launch a particle at Δp/Δt.
- Velocities: v = v* + (all displacements since the prediction)/Δt, the same as (x_new − x_old)/Δt but
  without subtracting two nearly equal f32 positions.
- The pressure written out is the one the corrections stand for: Δp = −Δt² ∇p/ρ0 gives
  p_i = −ρ0 Σ_iterations λ_i / Δt².
- Boundary particles (Akinci): they add to ρ_i and to ∇_i C_i, and push as a layer of fluid with the
  particle's own λ_i would: Δp_i gains (Ψ_b/ρ0) 2 min(λ_i, 0) ∇W_ib. They only push, so fluid does not
  hang from a wall. `boundary.friction` scales XSPH against them.
- Vorticity confinement ε is in m/s (ω is in 1/s): derived as a small fraction of v_ref (defaults.py).
- Momentum: the corrections between fluid particles are pairwise antisymmetric ((λ_i + λ_j + s_corr)
  is symmetric, ∇W_ij antisymmetric), and so is XSPH (symmetric volumes); but the grid is built once
  per step, as in the paper, so a pair ≈ h apart that the corrections move across a cell boundary is
  seen from one side only: momentum drifts by ~10⁻⁶ of the impulse exchanged. Vorticity confinement
  is an external force.
"""
import numpy as np
import taichi as ti

from .. import lattice
from ..defaults import pbf_reference_step
from ..kernels import coefficients
from .base import Solver

MAX_CORRECTION = 0.1  # of h: how far one λ may move a particle (about)


@ti.data_oriented
class PBF(Solver):
    name = "pbf"

    def __init__(self, particles, grid, kernels, walls, forcing, config: dict):
        super().__init__(particles, grid, kernels, walls, forcing, config)
        pbf, fluid = config["pbf"], config["fluid"]
        dim, h, cap = self.dim, kernels.h, particles.capacity
        self.S0 = rest_gradient_sum(dim, float(fluid["spacing"]), h, self.mass / self.rest_density)
        self.scorr_n = int(pbf["scorr_n"])
        self.inv_w_dq = 1.0 / float(coefficients(dim, h)["poly6"] * (h * h * (1 - pbf["scorr_dq"] ** 2)) ** 3)
        self.iterations = ti.field(ti.i32, ())
        self.relaxation = ti.field(ti.f32, ())
        self.scorr_k = ti.field(ti.f32, ())
        self.vorticity = ti.field(ti.f32, ())
        self.xsph = ti.field(ti.f32, ())
        self.cohesion = ti.field(ti.f32, ())
        self.scorr_scale = ti.field(ti.f32, ())
        self.dt_ref = pbf_reference_step(config)
        self.live.update({"pbf.iterations": self.iterations, "pbf.relaxation": self.relaxation,
                          "pbf.scorr_k": self.scorr_k, "pbf.vorticity": self.vorticity,
                          "pbf.xsph": self.xsph, "pbf.cohesion": self.cohesion})
        # Everything that moved a particle after the prediction (corrections, walls): v = v* + disp/Δt.
        # The same as (x_new − x_old)/Δt, without subtracting two nearly equal positions in f32, so that
        # the pairwise-antisymmetric corrections cancel in the momentum to round-off.
        self.disp = ti.Vector.field(dim, ti.f32, cap)
        grid.carry(self.disp)
        self.lam = ti.field(ti.f32, cap)
        self.lam_sum = ti.field(ti.f32, cap)
        self.dp = ti.Vector.field(dim, ti.f32, cap)
        self.omega = ti.Vector.field(1 if dim == 2 else 3, ti.f32, cap)  # ω: a scalar in 2D
        self.v_new = ti.Vector.field(dim, ti.f32, cap)
        self.grad_b = ti.Vector.field(dim, ti.f32, cap)  # the boundary's share of ∇_i C_i

    # --- neighbour sums ------------------------------------------------------------------------
    @ti.func
    def _density_task(self, i, j, rij, r2, acc: ti.template()):
        acc += self.mass * self.kernels.poly6(r2)

    @ti.func
    def density(self, i):
        rho = 0.0
        self.grid.for_each_neighbor(i, self.particles.x[i], self._density_task, rho)
        if ti.static(self.walls.has_particles):
            rho += self.walls.particles.density(i, self.particles.x[i])
        return rho

    @ti.func
    def _constraint_task(self, i, j, rij, r2, acc: ti.template()):
        # acc: (ρ_i, Σ_j |∇_j C_i|², ∇_i C_i); the j = i term has ∇W = 0.
        g = (self.mass / self.rest_density) * self.kernels.spiky_grad(rij, ti.sqrt(r2))
        acc[0] += self.mass * self.kernels.poly6(r2)
        acc[1] += g.dot(g)
        for a in ti.static(range(self.dim)):
            acc[2 + a] += g[a]

    @ti.func
    def _boundary_task(self, i, b, rib, r2, acc: ti.template()):
        # acc: (ρ_i's boundary share, ∇_i C_i's boundary share)
        psi = self.walls.particles.psi[b]
        g = (psi / self.rest_density) * self.kernels.spiky_grad(rib, ti.sqrt(r2))
        acc[0] += psi * self.kernels.poly6(r2)
        for a in ti.static(range(self.dim)):
            acc[1 + a] += g[a]

    @ti.func
    def _correction_task(self, i, j, rij, r2, acc: ti.template()):
        w = self.kernels.poly6(r2) * self.inv_w_dq
        s_corr = self.scorr_scale[None] * w ** ti.static(self.scorr_n)
        coeff = (self.lam[i] + self.lam[j] + s_corr) * self.mass / self.rest_density
        acc += coeff * self.kernels.spiky_grad(rij, ti.sqrt(r2))

    # --- the step ------------------------------------------------------------------------------
    @ti.kernel
    def _predict(self):
        for i in range(self.particles.n[None]):
            dt, g = self.dt[None], self.gravity[None]
            x, v = self.particles.x[i], self.particles.v[i]
            v += dt * (g + self.forcing.acceleration(x, v))
            x = x + dt * v
            xw, _ = self.walls.apply(x, v)
            self.particles.x[i] = xw
            self.particles.v[i] = v
            self.disp[i] = xw - x
            self.lam_sum[i] = 0.0
        self.grid.build()

    @ti.kernel
    def _project(self):
        # Clamping λ, not Δp, keeps the corrections antisymmetric (the docstring).
        lam_max = MAX_CORRECTION * self.kernels.h / ti.sqrt(self.S0)
        for i in range(self.particles.n[None]):
            # Parameters are read inside the parallel loops (muller03.py says why).
            eps, cohesion = self.relaxation[None] * self.S0, self.cohesion[None]
            acc = ti.Vector.zero(ti.f32, 2 + self.dim)
            self.grid.for_each_neighbor(i, self.particles.x[i], self._constraint_task, acc)
            rho = acc[0]
            grad_i = ti.Vector([acc[2 + a] for a in ti.static(range(self.dim))])
            if ti.static(self.walls.has_particles):
                b = ti.Vector.zero(ti.f32, 1 + self.dim)
                self.walls.particles.for_each_neighbor(i, self.particles.x[i], self._boundary_task, b)
                gb = ti.Vector([b[1 + a] for a in ti.static(range(self.dim))])
                rho += b[0]
                grad_i += gb
                self.grad_b[i] = gb
            self.particles.density[i] = rho
            c = rho / self.rest_density - 1.0
            if c < 0.0:
                c *= cohesion
            self.lam[i] = ti.min(ti.max(-c / (grad_i.dot(grad_i) + acc[1] + eps), -lam_max), lam_max)
        for i in range(self.particles.n[None]):
            dp = ti.Vector.zero(ti.f32, self.dim)
            self.grid.for_each_neighbor(i, self.particles.x[i], self._correction_task, dp)
            if ti.static(self.walls.has_particles):
                # Mirrored: the wall answers with λ_i, but only pushes (fluid does not stick to it).
                dp += 2.0 * ti.min(self.lam[i], 0.0) * self.grad_b[i]
            self.dp[i] = dp
        for i in range(self.particles.n[None]):
            x = self.particles.x[i] + self.dp[i]
            xw, _ = self.walls.apply(x, self.particles.v[i])
            self.particles.x[i] = xw
            self.disp[i] += self.dp[i] + (xw - x)
            self.lam_sum[i] += self.lam[i]

    @ti.func
    def _vorticity_task(self, i, j, rij, r2, acc: ti.template()):
        # acc: (ω_i, XSPH sum). ω_i = Σ_j V_j ∇_i W_ij × (v_j − v_i); XSPH: Σ_j V_ij (v_j − v_i) W_ij
        # with V_ij = 2m/(ρ_i + ρ_j), symmetric, so that XSPH exchanges momentum in equal parts.
        rho = ti.static(self.particles.density)
        vol = self.mass / rho[j]
        dv = self.particles.v[j] - self.particles.v[i]
        gw = self.kernels.spiky_grad(rij, ti.sqrt(r2))
        w = cross(gw, dv)
        xs = (2.0 * self.mass / (rho[i] + rho[j])) * self.kernels.poly6(r2) * dv
        for a in ti.static(range(w.n)):
            acc[a] += vol * w[a]
        for a in ti.static(range(self.dim)):
            acc[w.n + a] += xs[a]

    @ti.func
    def _boundary_xsph_task(self, i, b, rib, r2, acc: ti.template()):
        acc += (self.walls.particles.psi[b] / self.rest_density) * self.kernels.poly6(r2) * -self.particles.v[i]

    @ti.func
    def _eta_task(self, i, j, rij, r2, acc: ti.template()):
        # η = ∇|ω| at i, the direction towards the vortex centre.
        vol = self.mass / self.particles.density[j]
        acc += vol * (self.omega[j].norm() - self.omega[i].norm()) * self.kernels.spiky_grad(rij, ti.sqrt(r2))

    @ti.kernel
    def _finish(self):
        for i in range(self.particles.n[None]):
            dt = self.dt[None]
            self.particles.v[i] += self.disp[i] / dt
            self.particles.pressure[i] = -self.rest_density * self.lam_sum[i] / (dt * dt)
        for i in range(self.particles.n[None]):
            self.particles.density[i] = self.density(i)
        nw = ti.static(self.omega.n)
        for i in range(self.particles.n[None]):
            acc = ti.Vector.zero(ti.f32, nw + self.dim)
            self.grid.for_each_neighbor(i, self.particles.x[i], self._vorticity_task, acc)
            self.omega[i] = ti.Vector([acc[a] for a in ti.static(range(nw))])
            xsph = ti.Vector([acc[nw + a] for a in ti.static(range(self.dim))])
            if ti.static(self.walls.has_particles):
                xb = ti.Vector.zero(ti.f32, self.dim)
                self.walls.particles.for_each_neighbor(i, self.particles.x[i], self._boundary_xsph_task, xb)
                xsph += self.walls.friction[None] * xb
            self.v_new[i] = self.particles.v[i] + self.xsph[None] * xsph
        for i in range(self.particles.n[None]):
            eta = ti.Vector.zero(ti.f32, self.dim)
            self.grid.for_each_neighbor(i, self.particles.x[i], self._eta_task, eta)
            n = eta / (eta.norm() + 1e-20)
            eps = self.dt[None] * self.vorticity[None]
            self.particles.v[i] = self.v_new[i] + eps * confinement(n, self.omega[i])

    def step(self):
        iterations = int(self.iterations[None])
        # s_corr as a pressure: a displacement ∝ dt², shared by the iterations (see the docstring).
        dt = float(self.dt[None])
        self.scorr_scale[None] = -float(self.scorr_k[None]) * (dt / self.dt_ref) ** 2 / (self.S0 * iterations)
        self._predict()
        for _ in range(iterations):
            self._project()
        self._finish()

    @ti.kernel
    def _refresh(self):
        self.grid.build()
        for i in range(self.particles.n[None]):
            self.particles.density[i] = self.density(i)

    def refresh(self):
        self._refresh()


@ti.func
def cross(a, b):
    """a × b; in 2D the z-component, as a 1-vector."""
    if ti.static(a.n == 3):
        return a.cross(b)
    else:
        return ti.Vector([a[0] * b[1] - a[1] * b[0]])


@ti.func
def confinement(n, w):
    """N × ω; in 2D ω is along z: (N_y ω, −N_x ω)."""
    if ti.static(n.n == 2):
        return ti.Vector([n[1] * w[0], -n[0] * w[0]])
    else:
        return n.cross(w)


def rest_gradient_sum(dim: int, spacing: float, h: float, volume: float) -> float:
    """S0 = Σ_k |∇_k C_i|² for a particle inside the rest lattice (∇_i C_i vanishes there)."""
    x = lattice.offsets(dim, spacing, h)
    r = np.linalg.norm(x, axis=1)
    x, r = x[r > 0], r[r > 0]
    dw = coefficients(dim, h)["spiky_grad"] * (h - r) ** 2  # |∇W| = −dW/dr, as a signed scalar
    return float(((volume * dw) ** 2).sum())

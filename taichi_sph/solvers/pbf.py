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
- Boundary particles (Akinci): they add to ρ_i and to ∇_i C_i, and have no constraint of their own
  (λ_b = 0, as in Bender's PositionBasedDynamics): Δp_i gains (Ψ_b/ρ0) min(λ_i, 0) ∇W_ib, the wall's
  share of λ_i ∇_i C_i. They only push, so fluid does not hang from a wall. Mirrored as fluid
  carrying λ_i (2 min(λ_i, 0), before issue 22) the wall moved its neighbours twice that, and a 3D tank
  at rest kept sloshing: 12³ particles, 0.24 m deep, over its second second, rms speed 0.12 √(gD)
  and 3.2% compression at worst, now 0.04 √(gD) and 2.5% (2D, 40 deep: 2.7%, now 2.9%).
  `boundary.friction` scales XSPH against them, which move at the no-slip v_b (boundary/particles.py):
  XSPH is a velocity filter, not a viscosity, so this is a wall drag with no analytic profile to meet.
- Vorticity confinement ε is in m/s (ω is in 1/s): derived as a small fraction of v_ref (pbf_spec.py).
- Momentum: the corrections between fluid particles are pairwise antisymmetric ((λ_i + λ_j + s_corr)
  is symmetric, ∇W_ij antisymmetric), and so is XSPH (symmetric volumes); but the grid is built once
  per step, as in the paper, so a pair ≈ h apart that the corrections move across a cell boundary is
  seen from one side only: momentum drifts by ~10⁻⁶ of the impulse exchanged. Vorticity confinement
  is an external force.
"""
import taichi as ti

from ..kernels import coefficients
from ..lattice import rest_gradient_sum
from .base import Solver
from .density_constraint import DensityConstraint, constraint_sum
from .pbf_spec import reference_step

MAX_CORRECTION = 0.1  # of h: how far one λ may move a particle (about)


@ti.data_oriented
class PBF(DensityConstraint, Solver):
    name = "pbf"

    def __init__(self, particles, grid, kernels, boundary, forcing, config: dict):
        super().__init__(particles, grid, kernels, boundary, forcing, config)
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
        self.dt_ref = reference_step(config)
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
        self.grad_b = ti.Vector.field(dim, ti.f32, cap)  # the boundary's share of ∇_i C_i (0 without)
        vec, f32 = ti.types.vector(dim, ti.f32), ti.f32
        # What each pass sums (Grid.for_all_neighbors); fluid and wall are the density's (base.py).
        self.ConstraintSum = constraint_sum(dim)
        # After the sums, particle i's own values that pair reads, loaded once (the _start functions).
        self.CorrectionSum = ti.types.struct(dp=vec, lam=f32, scorr=f32)
        self.VorticitySum = ti.types.struct(omega=ti.types.vector(self.omega.n, f32), xsph=vec, xsph_wall=vec,
                                            rho=f32, v=vec)
        self.EtaSum = ti.types.struct(eta=vec, w=f32)

    # --- neighbour sums (Grid.for_all_neighbors) ------------------------------------------------
    @ti.func
    def _constraint_done(self, i, s):
        # Clamping λ, not Δp, keeps the corrections antisymmetric (the docstring).
        lam_max = MAX_CORRECTION * self.kernels.h / ti.sqrt(self.S0)
        rho = self.density(s)
        grad_i = s.grad + s.grad_wall
        self.grad_b[i] = s.grad_wall
        self.particles.density[i] = rho
        c = rho / self.rest_density - 1.0
        if c < 0.0:
            c *= self.cohesion[None]
        eps = self.relaxation[None] * self.S0
        self.lam[i] = ti.min(ti.max(-c / (grad_i.dot(grad_i) + s.grad2 + eps), -lam_max), lam_max)

    @ti.func
    def _correction_start(self, i):
        return self.CorrectionSum(lam=self.lam[i], scorr=self.scorr_scale[None])

    @ti.func
    def _correction_pair(self, i, j, rij, r2, s: ti.template()):
        w = self.kernels.poly6(r2) * self.inv_w_dq
        s_corr = s.scorr * w ** ti.static(self.scorr_n)
        s.dp += (s.lam + self.lam[j] + s_corr) * self._grad_c(rij, r2)

    @ti.func
    def _correction_done(self, i, s):
        # The wall's share of λ_i ∇_i C_i (it has no λ of its own), and only a push (the docstring).
        self.dp[i] = s.dp + ti.min(self.lam[i], 0.0) * self.grad_b[i]

    @ti.func
    def _vorticity_start(self, i):
        return self.VorticitySum(rho=self.particles.density[i], v=self.particles.v[i])

    @ti.func
    def _vorticity_pair(self, i, j, rij, r2, s: ti.template()):
        # ω_i = Σ_j V_j ∇_i W_ij × (v_j − v_i); XSPH: Σ_j V_ij (v_j − v_i) W_ij with
        # V_ij = 2m/(ρ_i + ρ_j), symmetric, so that XSPH exchanges momentum in equal parts.
        rho_j = self.particles.density[j]
        dv = self.particles.v[j] - s.v
        s.omega += (self.mass / rho_j) * cross(self.kernels.spiky_grad(rij, ti.sqrt(r2)), dv)
        s.xsph += (2.0 * self.mass / (s.rho + rho_j)) * self.kernels.poly6(r2) * dv

    @ti.func
    def _vorticity_wall(self, i, b, rib, r2, s: ti.template()):
        bp = self.boundary.particles  # v_b: the no-slip velocity (boundary/particles.py)
        s.xsph_wall += (bp.psi[b] / self.rest_density) * self.kernels.poly6(r2) * (bp.v[b] - s.v)

    @ti.func
    def _vorticity_done(self, i, s):
        self.omega[i] = s.omega
        xsph = s.xsph + self.boundary.friction[None] * s.xsph_wall
        self.v_new[i] = self.particles.v[i] + self.xsph[None] * xsph

    @ti.func
    def _eta_start(self, i):
        return self.EtaSum(w=self.omega[i].norm())

    @ti.func
    def _eta_pair(self, i, j, rij, r2, s: ti.template()):
        # η = ∇|ω| at i, the direction towards the vortex centre.
        vol = self.mass / self.particles.density[j]
        s.eta += vol * (self.omega[j].norm() - s.w) * self.kernels.spiky_grad(rij, ti.sqrt(r2))

    @ti.func
    def _eta_done(self, i, s):
        n = s.eta / (s.eta.norm() + 1e-20)
        eps = self.dt[None] * self.vorticity[None]
        self.particles.v[i] = self.v_new[i] + eps * confinement(n, self.omega[i])

    # --- the passes ----------------------------------------------------------------------------
    @ti.func
    def constraints(self):
        """ρ_i, ∇C and λ_i of every particle."""
        self.grid.for_all_neighbors(self._constraint_pair, self._constraint_wall, self.ConstraintSum,
                                    self._constraint_done)

    @ti.func
    def corrections(self):
        """Δp_i from the λ (eq. 12, 14), into dp."""
        self.grid.for_all_neighbors(self._correction_pair, None, self._correction_start,
                                    self._correction_done)

    @ti.func
    def vorticity_xsph(self):
        """ω_i, and the velocities after XSPH, into v_new."""
        self.grid.for_all_neighbors(self._vorticity_pair, self._vorticity_wall, self._vorticity_start,
                                    self._vorticity_done, lanes=1)

    @ti.func
    def confine(self):
        """v = v_new plus vorticity confinement."""
        self.grid.for_all_neighbors(self._eta_pair, None, self._eta_start, self._eta_done)

    # --- the step ------------------------------------------------------------------------------
    @ti.kernel
    def _predict(self):
        for i in range(self.particles.n[None]):
            dt, g = self.dt[None], self.gravity[None]
            x, v = self.particles.x[i], self.particles.v[i]
            v += dt * (g + self.forcing.acceleration(x, v))
            x = x + dt * v
            xw, _ = self.boundary.apply(x, v)
            self.particles.x[i] = xw
            self.particles.v[i] = v
            self.disp[i] = xw - x
            self.lam_sum[i] = 0.0
        self.grid.build()

    @ti.kernel
    def _project(self):
        self.constraints()
        self.corrections()
        for i in range(self.particles.n[None]):
            x = self.particles.x[i] + self.dp[i]
            xw, _ = self.boundary.apply(x, self.particles.v[i])
            self.particles.x[i] = xw
            self.disp[i] += self.dp[i] + (xw - x)
            self.lam_sum[i] += self.lam[i]

    @ti.kernel
    def _finish(self):
        for i in range(self.particles.n[None]):
            dt = self.dt[None]
            self.particles.v[i] += self.disp[i] / dt
            self.particles.pressure[i] = -self.rest_density * self.lam_sum[i] / (dt * dt)
        self.densities()
        self.boundary.wall_velocities()
        self.vorticity_xsph()
        self.confine()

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
        self.densities()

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

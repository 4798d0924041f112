"""`dfsph`: Divergence-Free SPH (Bender & Koschier 2015; 2017, Algorithms 1–3).

Per step: non-pressure accelerations (gravity, viscosity, the mouse); a CFL-limited time step; the
predicted velocity v* = v + Δt a; the density solve, which corrects v* until the density it predicts,
ρ* = ρ + Δt Σ_j m_j (v_i − v_j)·∇W_ij, is ρ0 (mean compression below `dfsph.density_tolerance`); the
positions x += Δt v*; the neighbourhoods, ρ and the factor α_i; then the divergence solve, which
corrects v until Dρ/Dt = 0 (mean Δt (Dρ/Dt)/ρ0 below `dfsph.divergence_tolerance`).

Both solves are Jacobi iterations on κ_i, the pressure over the density (p_i = κ_i ρ_i):
κ_i += ω (ρ*_i − ρ0)/Δt² α_i and κ^v_i += ω (Dρ_i/Dt)/Δt α_i, with
α_i = ρ_i / (|Σ_j m_j ∇W_ij|² + Σ_j |m_j ∇W_ij|²) the inverse of the diagonal, and each pass applies
v_i −= Δt Σ_j m_j (κ_i/ρ_i + κ_j/ρ_j) ∇W_ij: pairwise antisymmetric, so momentum is conserved.
As in Bender & Koschier's code, only compression is corrected (the increments are never negative, so a
free surface is not pulled together), and a solve starts from half the κ its particle ended the last
step with, where the particle is compressing again, else from zero. The pressure written out is
p_i = ρ_i (κ_i + κ^v_i).

Choices where the papers are silent or leave options:
- The cubic spline kernel (kernels.CubicSpline), as in the papers; the mass makes ρ = ρ0 in the lattice.
- Relaxed Jacobi, ω = ½ (as IISPH, Ihmsen et al. 2014). With boundary particles mirroring the pressure
  (below) a particle next to a wall that is pushed off it compresses its neighbours more than it
  relieves itself, and plain Jacobi (ω = 1) overshoots there every pass: measured, a tank at rest
  then bounces on its floor, step after step, at 4 g. With ω = ½ it rests, with p = ρ0 g d.
- The step is Δt = min over particles of the time in which a particle moving at |v_i| and accelerating
  at |a_i| (non-pressure) covers cfl · Δx, capped by simulation.dt; before a frame (`time_left`, from
  Scene.advance_to) it lands on the frame's time in one or two equal steps, never leaving a
  sliver: a step that short would correct the compression left by the last one (up to the
  tolerance) at once, a kick of (ρ − ρ0)/ρ · h/Δt. |a_i| counts, or a tank at rest would take one
  huge first step. A frame less than LANDING_SLACK (1e-4) of a step beyond the CFL step is landed in
  that one step: the frame times are float64 multiples of simulation.dt and the step is its float32,
  so without the slack a frame whole steps away was reached by two half steps, every frame. The
  pressure after a half step is not the steady one: the hydrostatic tank at D/40, sampled at such
  frames, read its deep layers 2.5% low and its shallow ones 4.5% high. At rest the mean pressure
  also moves by up to 5% from one step to the next (each solve stops at its tolerance, from a warm
  start): a measurement at rest averages over every step (validation/hydrostatic.py), and then the
  layers are within 1.0% (D/20) and 1.3% (D/40) of ρ0 g d.
- The divergence solve leaves out particles with fewer than ¾ of a lattice particle's neighbours (as
  Bender & Koschier's code does): their divergence is the free surface, not compression.
- Viscosity, two terms, both symmetric in i and j (momentum). The physical one (`fluid.viscosity`,
  derived: water's μ = 1e-3 Pa·s) in Morris et al.'s (1997) Laplacian form 2μ c_L Σ_j m/(ρ_i ρ_j)
  (x_ij·∇W_ij)/(|x_ij|² + η h²) v_ij (η = 0.01), where c_L = 1/0.98 (2D), 1/0.99 (3D) makes it exact on
  the rest lattice (lattice.laplacian_sum; unscaled, the start-up Poiseuille flow of
  tests/test_noslip.py runs 2.1% ahead of its series, scaled 0.9%). And the stabilising one, Monaghan's
  (1992) artificial viscosity 2(d+2) ν_a Σ_j m ρ0/(ρ_i ρ_j) (v_ij·x_ij)/(|x_ij|² + η h²) ∇W_ij with ν_a
  = α h c/(2(d+2)) (`dfsph.artificial_viscosity` = α, c = 10 v_ref, config/scales.py): it damps the particle
  noise, and its effect vanishes ∝ h. Before, ν_a alone was `fluid.viscosity`; at the same α the flows
  are the same (water's ν is 1/250 of ν_a in validate's dam break at a/40, 1/5000 in
  configs/dam_break_2d_dfsph.toml). Monaghan's form alone is no physical viscosity at this resolution:
  on the lattice it gives 0.65 of ν∇²v in a shear flow (2D; 0.70 in 3D), Morris's 0.98.
- Boundary particles (Akinci): they add Ψ_b W_ib to ρ_i and act as fluid at rest density carrying the
  fluid particle's own κ_i (pressure mirroring): v_i −= Δt 2κ_i/ρ_i Σ_b Ψ_b ∇W_ib; α_i counts that
  push. Without mirroring a wall cannot hold up the fluid resting on it. They also carry the weight of
  the fluid between them and the particle (see _nonpressure_wall). `boundary.friction` scales both
  viscosities against them, which see them move at the no-slip v_b (boundary/particles.py). The
  stabilising one against the walls is a friction hundreds of times water's: validate's dam break
  runs out at dZ/dT 0.50 at a/20 and 0.89 at a/80, against the experiment's 1.71. Measured without
  it (water's μ alone against the walls): run-out 1.62-1.68 at a/20-a/80 and the front unshifted
  0.159, 0.219, 0.238 at a/20, a/40, a/80 (towards the converged front; 0.039 at its fitted shift), but
  the settled tank then read 2.3% high at D/40 and 2.4% at its side walls (1.3% and 3.5% with it,
  1.0% and 0.9% at D/20), off the 2% target; so it stays.
"""
import math

import numpy as np
import taichi as ti

from .. import lattice
from ..config.scales import artificial_kinematic_viscosity
from ..kernels import CubicSpline, cubic_dw
from .base import Solver

MIN_DENSITY_ITERATIONS = 2  # Bender & Koschier: at least two, or the warm start is never corrected
MIN_DIVERGENCE_ITERATIONS = 1
OMEGA = 0.5  # Jacobi relaxation (see the docstring)
WARM_START = 0.5
NEIGHBOUR_FRACTION = 0.75
LANDING_SLACK = 1e-4  # a frame within this fraction of a step beyond it is landed in one step
ETA = 0.01  # the viscosities' 1/(r² + ETA h²): finite at r = 0


@ti.data_oriented
class DFSPH(Solver):
    name = "dfsph"
    adaptive = True
    refresh_to_step = True  # a step reads α, ρ and the grid as the last step (or refresh()) left them
    stats_columns = ("dt", "density_iterations", "density_residual", "divergence_iterations",
                     "divergence_residual")

    def __init__(self, particles, grid, kernels, boundary, forcing, config: dict):
        super().__init__(particles, grid, kernels, boundary, forcing, config)
        fluid = config["fluid"]
        dim, h, cap = self.dim, kernels.h, particles.capacity
        self.spacing = float(fluid["spacing"])
        self.W = CubicSpline(dim, h)
        self.mass = lattice.lattice_mass(self.rest_density, self.spacing, dim, h, self.W.host_w)
        # `simulation.dt` is the longest step; self.dt is the one the last step took.
        self.dt_max = ti.field(ti.f32, ())
        self.dt_cfl = ti.field(ti.f32, ())  # the longest step the CFL condition allows now
        self.time_left = math.inf  # Scene.advance_to: how far the next frame is
        self.viscosity = ti.field(ti.f32, ())
        self.artificial_viscosity = ti.field(ti.f32, ())
        # ν_a per unit α, and c_L (the docstring)
        self.artificial_scale = artificial_kinematic_viscosity(config, 1.0)
        self.laplacian_scale = 1.0 / lattice.laplacian_sum(
            dim, self.spacing, h, lambda r: -2.0 * r * cubic_dw(dim, h, r) / (r * r + ETA * h * h),
            self.mass / self.rest_density)
        self.cfl = ti.field(ti.f32, ())
        self.density_tolerance = ti.field(ti.f32, ())
        self.divergence_tolerance = ti.field(ti.f32, ())
        self.max_iterations = ti.field(ti.i32, ())
        self.live.update({"simulation.dt": self.dt_max, "fluid.viscosity": self.viscosity,
                          "dfsph.artificial_viscosity": self.artificial_viscosity,
                          "dfsph.cfl": self.cfl, "dfsph.density_tolerance": self.density_tolerance,
                          "dfsph.divergence_tolerance": self.divergence_tolerance,
                          "dfsph.max_iterations": self.max_iterations})
        self.alpha = ti.field(ti.f32, cap)
        self.neighbours = ti.field(ti.i32, cap)
        self.grad_b = ti.Vector.field(dim, ti.f32, cap)  # Σ_b Ψ_b ∇W_ib: fixed while the solves run
        self.drho = ti.field(ti.f32, cap)  # Σ_j m (v_i − v_j)·∇W_ij (+ the walls'), for the solves
        vec, f32 = ti.types.vector(dim, ti.f32), ti.f32
        # What each pass sums (Grid.for_all_neighbors); fluid and wall are the density's (base.py).
        self.AlphaSum = ti.types.struct(fluid=f32, wall=f32, count=f32, grad2=f32, grad=vec, grad_wall=vec)
        # After the sums, particle i's own values that pair reads, loaded once (the _start functions).
        self.NonPressureSum = ti.types.struct(visc=vec, art=vec, wall_weight=vec, wall_visc=vec, wall_art=vec,
                                            v=vec, rho=f32)
        self.RateSum = ti.types.struct(drho=f32, v=vec)
        self.PressureSum = ti.types.struct(dv=vec, k=f32)
        self.kappa = ti.field(ti.f32, cap)  # κ applied this step so far (the next warm start)
        self.kappa_v = ti.field(ti.f32, cap)
        self.step_kappa = ti.field(ti.f32, cap)  # κ_i/ρ_i: what the current pass applies (divided once)
        grid.carry(self.kappa)
        grid.carry(self.kappa_v)
        self.acc = ti.Vector.field(dim, ti.f32, cap)
        self.residual = ti.field(ti.f32, ())
        offsets = lattice.offsets(dim, self.spacing, h)
        self.min_neighbours = int(NEIGHBOUR_FRACTION * len(offsets))
        # Where α's denominator is a millionth of a lattice particle's (a particle all alone), α = 0.
        r = np.linalg.norm(offsets, axis=1)
        self.alpha_floor = 1e-6 * float(((self.mass * cubic_dw(dim, h, r)) ** 2).sum())
        self._reset_stats()

    # --- neighbour sums (Grid.for_all_neighbors) ------------------------------------------------
    @ti.func
    def _alpha_pair(self, i, j, rij, r2, s: ti.template()):
        g = self.mass * self.W.grad(rij, ti.sqrt(r2))
        self.density_pair(i, j, rij, r2, s)
        s.count += ti.select(r2 < self.kernels.h2, 1.0, 0.0)
        s.grad2 += g.dot(g)
        s.grad += g

    @ti.func
    def _alpha_wall(self, i, b, rib, r2, s: ti.template()):
        self.boundary.density_wall(i, b, rib, r2, s)
        s.count += ti.select(r2 < self.kernels.h2, 1.0, 0.0)
        s.grad_wall += self.boundary.particles.psi[b] * self.W.grad(rib, ti.sqrt(r2))

    @ti.func
    def _alpha_done(self, i, s):
        rho = self.density(s)
        grad = s.grad + s.grad_wall
        # How κ_i moves particle i: the boundary counts twice (mirrored κ).
        push = s.grad + 2.0 * s.grad_wall
        self.grad_b[i] = s.grad_wall
        self.particles.density[i] = rho
        self.neighbours[i] = ti.cast(s.count, ti.i32)
        denom = ti.max(push.dot(grad), 0.0) + s.grad2
        self.alpha[i] = rho / denom if denom > self.alpha_floor else 0.0

    @ti.func
    def _nonpressure_start(self, i):
        return self.NonPressureSum(v=self.particles.v[i], rho=self.particles.density[i])

    @ti.func
    def _viscosity_terms(self, vij, rij, r2, k):
        """Morris's and Monaghan's sums (the docstring) for one neighbour of mass-over-densities k."""
        h = self.kernels.h
        grad = self.W.grad(rij, ti.sqrt(r2))
        k_r = k / (r2 + ETA * h * h)
        return (k_r * rij.dot(grad)) * vij, (k_r * vij.dot(rij)) * grad

    @ti.func
    def _nonpressure_pair(self, i, j, rij, r2, s: ti.template()):
        k = self.mass / (s.rho * self.particles.density[j])
        visc, art = self._viscosity_terms(s.v - self.particles.v[j], rij, r2, k)
        s.visc += visc
        s.art += art

    @ti.func
    def _nonpressure_wall(self, i, b, rib, r2, s: ti.template()):
        # A boundary particle carries p_i plus the weight of the fluid between them, p_b = p_i +
        # ρ0 g·(x_b − x_i) (Adami et al. 2012, for a wall at rest); the ρ0 g·(x_b − x_i) part does not
        # depend on κ, so it is applied here: −Ψ_b (ρ0 g·(x_b − x_i))/ρ0² ∇W_ib. Without it the
        # particles resting on a floor carry 6% more pressure than ρ0 g d, with it 2% (measured: the
        # 2D tank at rest). And friction: viscosity against the wall, moving at the no-slip v_b.
        bp, rho0 = self.boundary.particles, self.rest_density
        psi = bp.psi[b]
        s.wall_weight += psi / rho0 * self.gravity[None].dot(rib) * self.W.grad(rib, ti.sqrt(r2))
        visc, art = self._viscosity_terms(s.v - bp.v[b], rib, r2, psi / (s.rho * rho0))
        s.wall_visc += visc
        s.wall_art += art

    @ti.func
    def _nonpressure_done(self, i, s):
        """a_i = g + the mouse's force + the walls' head + both viscosities, and the CFL step it allows."""
        x, v = self.particles.x[i], self.particles.v[i]
        friction = self.boundary.friction[None]
        mu = self.viscosity[None] * self.laplacian_scale
        nu_a = self.artificial_viscosity[None] * self.artificial_scale
        a = self.gravity[None] + self.forcing.acceleration(x, v) + s.wall_weight
        a += 2.0 * mu * (s.visc + friction * s.wall_visc)
        a += (2.0 * (self.dim + 2) * nu_a * self.rest_density) * (s.art + friction * s.wall_art)
        self.acc[i] = a
        # The time in which |v| t + |a| t² = cfl Δx: the positive root, written without cancellation.
        reach = self.cfl[None] * self.spacing
        sp, an = v.norm(), a.norm()
        ti.atomic_min(self.dt_cfl[None], 2.0 * reach / (sp + ti.sqrt(sp * sp + 4.0 * an * reach)))

    @ti.func
    def _divergence_start(self, i):
        return self.RateSum(v=self.particles.v[i])

    @ti.func
    def _divergence_pair(self, i, j, rij, r2, s: ti.template()):
        s.drho += self.mass * (s.v - self.particles.v[j]).dot(self.W.grad(rij, ti.sqrt(r2)))

    @ti.func
    def _divergence_done(self, i, s):
        self.drho[i] = s.drho + self.particles.v[i].dot(self.grad_b[i])  # the boundary is at rest

    @ti.func
    def _pressure_start(self, i):
        return self.PressureSum(k=self.step_kappa[i])

    @ti.func
    def _pressure_pair(self, i, j, rij, r2, s: ti.template()):
        s.dv += self.mass * (s.k + self.step_kappa[j]) * self.W.grad(rij, ti.sqrt(r2))

    @ti.func
    def _pressure_done(self, i, s):
        dv = s.dv + (2.0 * self.step_kappa[i]) * self.grad_b[i]
        self.particles.v[i] -= self.dt[None] * dv

    # --- parts of the step ---------------------------------------------------------------------
    @ti.func
    def compute_density_alpha(self):
        """ρ_i, the neighbour count, α_i and the boundary's Σ_b Ψ_b ∇W_ib."""
        self.grid.for_all_neighbors(self._alpha_pair, self._alpha_wall, self.AlphaSum, self._alpha_done,
                                    lanes=1)

    @ti.func
    def accelerations(self):
        """Non-pressure accelerations into acc, and the CFL step they allow into dt_cfl."""
        self.dt_cfl[None] = self.dt_max[None]
        self.boundary.wall_velocities()
        self.grid.for_all_neighbors(self._nonpressure_pair, self._nonpressure_wall, self._nonpressure_start,
                                    self._nonpressure_done, lanes=1)

    @ti.func
    def density_rate(self):
        """Σ_j m (v_i − v_j)·∇W_ij (Dρ_i/Dt) for the current velocities, into drho."""
        self.grid.for_all_neighbors(self._divergence_pair, None, self._divergence_start,
                                    self._divergence_done)

    @ti.func
    def apply_pressure(self):
        """v_i −= Δt Σ_j m (κ_i/ρ_i + κ_j/ρ_j) ∇W_ij, and the mirrored push of the walls."""
        self.grid.for_all_neighbors(self._pressure_pair, None, self._pressure_start, self._pressure_done)

    @ti.kernel
    def _accelerations(self):
        self.accelerations()

    @ti.kernel
    def _predict_velocity(self):
        for i in range(self.particles.n[None]):
            self.particles.v[i] += self.dt[None] * self.acc[i]

    def _choose_step(self):
        """The CFL step, except near the next frame: land on it, in one step or two equal ones, never
        leaving a sliver of a step behind."""
        dt, left = float(self.dt_cfl[None]), self.time_left
        if left <= dt * (1.0 + LANDING_SLACK):
            dt = left
        elif left < 2.0 * dt:
            dt = 0.5 * left
        self.dt[None] = dt

    @ti.func
    def predicted_error(self, i, divergence: ti.template()):
        """ρ*_i − ρ0 for the velocities density_rate saw (density solve), or Δt Dρ_i/Dt (divergence
        solve, zero for a particle short of neighbours)."""
        err = self.dt[None] * self.drho[i]
        if ti.static(divergence):
            if self.neighbours[i] < self.min_neighbours:
                err = 0.0
        else:
            err += self.particles.density[i] - self.rest_density
        return err

    @ti.kernel
    def _pass(self, kappa: ti.template(), divergence: ti.template(), warm: ti.i32):
        """The warm start (`warm`: the last step's κ, halved, where the error is positive) or one
        Jacobi pass (the residual of the current velocities, then their correction); then the
        velocities are corrected by this pass's κ. One kernel for both: each solve's two neighbour
        passes compile once, not twice (1 s of a 2D dfsph scene's 5 s)."""
        self.residual[None] = 0.0
        self.density_rate()
        for i in range(self.particles.n[None]):
            err = self.predicted_error(i, divergence)
            k = 0.0
            if warm:
                if err > 0.0:
                    k = WARM_START * kappa[i]
                kappa[i] = k
            else:
                dt = self.dt[None]
                err = ti.max(err, 0.0)
                self.residual[None] += err
                k = OMEGA * err / (dt * dt) * self.alpha[i]  # κ: (ρ* − ρ0)/Δt² α; κ^v: (Dρ/Dt)/Δt α
                kappa[i] += k
            self.step_kappa[i] = k / self.particles.density[i]
        self.apply_pressure()

    @ti.kernel
    def _advect(self, move: ti.i32):
        """x += Δt v where `move` (a step's), else refresh()'s clearing of the warm start of the slots
        an emitter will fill; then the grid, ρ and α of the positions. One kernel for both: refresh()
        compiles nothing of its own (0.5 s of a small dfsph scene)."""
        dt = self.dt[None]
        for i in range(self.particles.n[None]):
            if move:
                x, v = self.particles.x[i] + dt * self.particles.v[i], self.particles.v[i]
                self.particles.x[i], self.particles.v[i] = self.boundary.apply(x, v)
        for i in range(self.particles.n[None], self.particles.capacity):
            if not move:
                self.kappa[i] = 0.0
                self.kappa_v[i] = 0.0
        self.grid.build()
        self.compute_density_alpha()

    @ti.kernel
    def _write_pressure(self):
        for i in range(self.particles.n[None]):
            self.particles.pressure[i] = self.particles.density[i] * (self.kappa[i] + self.kappa_v[i])

    def _solve(self, kappa, divergence: bool, tolerance_field, least: int) -> tuple[int, float]:
        """Warm start, then iterate until the mean residual (relative to ρ0) is below the tolerance."""
        self._pass(kappa, divergence, 1)
        n = max(self.particles.count, 1)
        tolerance, most = float(tolerance_field[None]), int(self.max_iterations[None])
        it = 0
        while True:
            self._pass(kappa, divergence, 0)
            it += 1
            err = float(self.residual[None]) / (n * self.rest_density)
            if (err <= tolerance and it >= least) or it >= most:
                return it, err

    def step(self):
        self._accelerations()
        self._choose_step()
        self._predict_velocity()
        it, err = self._solve(self.kappa, False, self.density_tolerance, MIN_DENSITY_ITERATIONS)
        self._advect(1)
        it_v, err_v = self._solve(self.kappa_v, True, self.divergence_tolerance, MIN_DIVERGENCE_ITERATIONS)
        self._write_pressure()
        s = self._stats
        s["steps"] += 1
        s["density_iterations"] += it
        s["divergence_iterations"] += it_v
        s["density_residual"] = max(s["density_residual"], err)
        s["divergence_residual"] = max(s["divergence_residual"], err_v)

    def refresh(self):
        self.dt[None] = self.dt_max[None]
        self._advect(0)

    def density_kernel(self):
        return self.W, "W", self.W.host_w

    def _reset_stats(self):
        self._stats = {"steps": 0, "density_iterations": 0, "divergence_iterations": 0,
                       "density_residual": 0.0, "divergence_residual": 0.0}

    def stats(self) -> dict:
        """Mean iterations per step and the largest final residual over the steps since the last call,
        and the last step's dt."""
        s, steps = self._stats, max(self._stats["steps"], 1)
        out = {"dt": float(self.dt[None]),
               "density_iterations": s["density_iterations"] / steps,
               "divergence_iterations": s["divergence_iterations"] / steps,
               "density_residual": s["density_residual"], "divergence_residual": s["divergence_residual"]}
        self._reset_stats()
        return out

"""`flip`: a particle–grid hybrid (FLIP/PIC, Zhu & Bridson 2005) with a pressure projection on a
staggered (MAC) grid: the large-step solver that plays a scene in real time on a CPU.

Why a grid: an SPH pressure solve is Jacobi iterations over particle neighbourhoods, and information
crosses one or two particle layers per iteration, so a deep column needs tens of iterations per step
(measured for pbf: 7% mean compression at 8 steps and 8 iterations per √(Δx/g)). The grid solves the
Poisson equation for pressure over the whole fluid, warm-started from the previous step, on a few
thousand cells instead of ten thousand particles with twenty neighbours each. The step is then bound
by advection (CFL), not by sound or by the solver's reach.

Per step (one code path for 2D and 3D):
1. Separation: pairs of particles closer than GAP (0.95 of the rest spacing Δx) are pushed apart
   (each by half the shortfall, summed over its neighbours on the SPH grid, as Ten Minute Physics'
   FLIP does on a grid of its own), and each particle's SPH density is summed, which the drift
   compensation reads (in 2D in the same pass, in 3D in a pass of its own: the notes below). The
   grid's velocities cannot see how particles are spread within a cell; without it they clump in
   lines and leave holes.
2. Particle to grid: v += Δt (g + mouse); velocities to the faces (trilinear weights), the
   particles' squares to the cells (the fill); a cell is solid (outside the container, or its
   centre in an obstacle), fluid (filled at least half), or air.
3. Projection: solve Σ_n (p_i − p_n)/Δ² = −∇·u* over the fluid cells (p = 0 on the free surface,
   no flux through solid faces, p ≥ 0) by red-black Gauss–Seidel with over-relaxation, warm-started
   from the last step's pressure (the first step after a reset, with none, sweeps COLD_START times
   as often: else a resting tank is set moving by the residual, and rises by 0.1%); then
   u = u* − ∇p. Here p stands for Δt p_phys / ρ0.
4. Grid to particles: v = flip·(v + u − u*) + (1 − flip)·u at the particle (FLIP's update blended
   with PIC's, which damps FLIP's noise), or APIC's v = u and ∇u, from the faces next to fluid only.
5. Particles: x += Δt (u(x + ½Δt v) − ∇q): the midpoint rule through the projected grid velocity u
   (moved with the unprojected one, they would sink by g Δt² a step and pile up on the floor), q the
   drift compensation's; the walls.

The step never leaves the density of the positions it moves to (`density_in_step = False`):
Scene asks refresh() for it where something reads it (statistics, states, frames coloured by
it), so a saved state's density is that of its positions.

Choices where the papers are silent (or differ):
- Cells are h wide (h = 2Δx: 2^dim particles per cell at rest), stretched per axis so that a whole
  number of cells spans the container and its walls lie on cell faces.
- Drift compensation (after Ten Minute Physics' FLIP): the grid pushes back the compression that the
  solve's residual and the particle advection leave behind. A compressed cell is a source
  `drift` × compression / Δt of a second potential q (Σ_n (q_i − q_n)/Δ² = source, a few sweeps, not
  warm-started), and particles move by Δt (−∇q) on top of their velocity. As a target divergence of
  the pressure solve itself (Ten Minute Physics' way) the push became velocity and stayed: the dam
  break gained 6–9% energy at the impact; as a displacement its energy only falls. A cell's
  compression is its particles' mean SPH compression max(ρ_i/ρ0 − 1, 0) (summed in the separation's
  pass, before it moves them), not a particle count against a rest count, which depends on how the
  lattice falls on the cells (a 3D tank's cells held 1.7 to 2.3 layers). Nor the cell's fill above
  1, measured: the fill sees a cell-to-cell checkerboard that the SPH sum smooths away, and pushing
  only where it is above 1 expanded a resting tank (+6% energy in 1 s).
- The separation only pushes, and only pairs closer than GAP = 0.95 Δx: a fluid at rest is not
  moved, and the grid keeps the fluid together. Measured on the demo (10k, 2D, 3 s, mean /
  worst-frame SPH compression, reflecting walls and boundary particles, before the swell band
  below, which raises them to 0.88-0.96% / 1.6-2.2%): a gap of 0.9 Δx 0.64-0.75% / 1.8-2.9%,
  0.95 Δx 0.47-0.57% / 1.1-1.5%. At exactly Δx (0.36-0.44% / 1.0-1.6%) every pair of
  the rest lattice sits on the push's threshold: round-off then grew 2-3x a step at a front, and
  CPU and Vulkan runs parted by 15% of a spacing in 20 steps (at 0.95 Δx: 0.4-0.7%). It replaced a
  PBF density constraint (two neighbour passes, 62% of the step; 0.88% / 2.2% at the same CFL), and
  holds particles apart in thin sheets too, where ρ < ρ0 and the constraint did not act. A boundary
  particle lies where a fluid particle's mirror image in the wall would, and pushes as that image
  would.
- The separation's pass runs one lane per particle with no distance test, its push behind a branch
  on r² < GAP² (Grid.for_all_neighbors' lanes and test change only the speed). Measured on issue
  20's scene (10k, 2D, one CPU thread, 0.5 s into the collapse, kernels timed in one process): 0.95
  ms against 2.2 ms for the grid's four tested lanes, which compute the square root and division
  of every candidate for every lane (four lanes untested, the push branched: 1.4 ms; one lane
  tested: 1.3 ms; the 3D dam break's whole step, one lane tested against untested: 0.90x). The
  density alone costs 0.41 ms in four lanes, and a push over only the 2^dim cells within GAP
  (~15 candidates for 36) 0.82 ms beside 1.06 ms over all of them (far less than the candidates
  fall): the two passes took 1.38 ms against this one's 1.35 ms in the same run. A grid of the
  separation's own, particle-sized, would add its rebuild (0.33 ms) to such two passes. In 3D the
  two passes win: there the density sum alone vectorises (4.4 ms a step of the 3D dam break, 30k, one
  thread) and the fused pass, its push's branch in the loop, does not (14.5 ms); the push over the 8
  nearest cells (Grid.for_all_neighbors' `near`) takes 4.8 ms, the step 21.1 ms against 26.7.
  Separating every other step (the rebuild and the pass, a third of a step, skipped between) put
  the demo over its 1%: 1.01-1.06% mean / 1.8-2.0% worst (reflecting walls, dt ×0.99, 1, 1.01),
  with twice the push 1.05-1.09% / 1.7-1.8%.
- The drift compensation ignores compression below DEAD_BAND (0.2%): a rest lattice is the SPH
  density's minimum, so any round-off raises it somewhere, and pushing that apart disturbs the
  lattice further: a resting tank's energy grew from round-off to +2.5% in 1 s (the PBF constraint,
  which pulled particles back towards the lattice, had hidden this).
- It also draws together the fluid of an inner cell (its neighbours all fluid) whose particles lie
  more than SWELL_BAND (8%) below ρ0 on average, by the same potential with the opposite sign. The
  push packs particles looser than the lattice, and nothing else restores the volume: without it the
  demo's mean density fell to 0.87 ρ0 by t = 6 s (PBF constraint: 0.94 ρ0), with it 0.95 ρ0. A
  narrower band trades swelling for compression (an SPH density's spread is a few per cent, so a
  mean near ρ0 puts half the particles above it): 5% gave 0.96 ρ0 and 1.1% mean compression, 0
  (both ways) 0.98 ρ0 and 1.6%, over the 1% target.
- Advection by the midpoint rule: at a CFL of 2.5 the straight line along v (the same step otherwise)
  gave 1.0% / 3.4%, the midpoint 0.7% / 3.4%; its second velocity sample costs about a tenth of
  the step.
- Fill and free surface: each particle stands for a square (cube) Δx wide, and a cell's fill is the
  part of it those squares cover (their exact overlaps, at most 2^dim cells each), so a rest
  lattice fills its cells exactly wherever the cell faces fall. A cell is fluid where its fill is at
  least ½: for a plane surface that is where its centre is in the fluid. Between a fluid cell (fill
  f) and an air neighbour (g) the surface lies θ = min(f, 1) + g − ½ cells from the fluid cell's
  centre, where p = 0 (the ghost-fluid method, Gibou et al. 2002): exact for a plane surface across
  the link. Marking every cell that holds a particle as fluid put p = 0 up to a quarter cell too
  high where the surface fell in a cell's lower half (a tank at D/23: its shallow layers 7% high).
- Particles keep half a spacing from the container's walls and are mirrored, not clamped, onto that
  plane: clamped, they gathered on it and in its edges (a coarse 3D dam break: 14% compression).
- Walls: free slip. A face between a fluid and a solid cell has zero velocity; faces inside solids do
  not take part in the transfer back. With `boundary.method = "particles"` the boundary particles
  add to the SPH density and push in the separation.
- Pressure: p_phys = ρ0 p / Δt, interpolated from the cell centres to the particle (its hydrostatic
  profile is tested). It is kept ≥ 0 in every sweep (projected SOR): water can push on a wall but not
  pull on it. Free to go negative, the solve held the water that struck the lid against it by
  suction; it hung there and fell in drips, the demo's one-particle spray columns (particles within
  3Δx of the lid, summed over t = 0.9 to 2.0 s every 0.1 s, at dt ×0.99, 1, 1.01: 927-1044 before,
  306-324 with p ≥ 0; benchmarks/artefacts.py). Before the surge reaches a wall nothing is pulled, so
  the dam break's front is the same (validate at a/20 and a/40: 0.3362 both ways); mean compression
  over the demo's 3 s 0.81-0.95% (0.85-0.88% before).
- Sweeps: 32 a step (`flip.pressure_iterations`), warm-started. Halved, measured on the demo (3 s,
  mean / worst-frame compression at dt ×0.99, 1, 1.01, and with boundary particles): 32 sweeps
  0.85-0.95% / 1.5-1.8%, 16 sweeps 0.85-1.03% / 1.35-1.9%, one run over the 1% target, for 0.14 ms
  of a 2.4 ms step on 2 cores; kept at 32.
- Viscosity: none beyond PIC's share (the fluid is water-like; `fluid.viscosity` is not read).
"""
import math

import numpy as np
import taichi as ti

from ..geometry import signed_distance
from ..runtime import WORKER_GRAIN, on_cpu
from .base import Solver

AIR, FLUID, SOLID = 0, 1, 2
SOR = 1.9  # over-relaxation of Gauss–Seidel; 1.9 converges a 70-cell column ~5x faster than 1.0
SWEEPS_PER_LAUNCH = 8  # red-black sweeps a GPU launch (unrolled); the sweeps are whole launches
DEAD_BAND = 0.002  # compression below this is not pushed back by the drift compensation (see above)
SWELL_BAND = 0.08  # an inner cell's particles this far below ρ0 on average are drawn together (see above)
COLD_START = 8  # times the sweeps, in the first step after a reset
THETA_MIN = 0.01  # the nearest the surface may come to a fluid cell's centre, in cells (conditioning)
GAP = 0.95  # of Δx: the separation parts pairs closer than this


@ti.pyfunc
def step_sweeps(iterations, cold):
    """A step's sweeps, in Python or in a kernel: `iterations`, COLD_START times as many where `cold`
    (0 or 1: the first step after a reset), rounded up to whole launches of SWEEPS_PER_LAUNCH, at
    least one."""
    sweeps = ti.max(iterations * (1 + (COLD_START - 1) * cold), 1)
    return ((sweeps + SWEEPS_PER_LAUNCH - 1) // SWEEPS_PER_LAUNCH) * SWEEPS_PER_LAUNCH


@ti.data_oriented
class FLIP(Solver):
    name = "flip"

    def __init__(self, particles, grid, kernels, boundary, forcing, config: dict):
        super().__init__(particles, grid, kernels, boundary, forcing, config)
        dim, h, cap = self.dim, kernels.h, particles.capacity
        dom, fluid = config["domain"], config["fluid"]
        self.lower = [float(a) for a in dom["lower"]]
        extent = [float(b) - float(a) for a, b in zip(dom["lower"], dom["upper"])]
        self.res = [max(1, round(e / h)) for e in extent]
        self.dx = [e / n for e, n in zip(extent, self.res)]
        # Particles keep half a spacing from the container's walls, as the initial lattice does: one
        # closer is moved only by the wall face's zero velocity, never away, and the walls collect them.
        self.radius = 0.5 * float(fluid["spacing"])
        self.keep_lo = [a + self.radius for a in self.lower]
        self.keep_hi = [float(b) - self.radius for b in dom["upper"]]
        self.rest_count = float(np.prod([d / float(fluid["spacing"]) for d in self.dx]))
        self.config = config
        self.has_obstacles = len(config["obstacle"]) > 0
        self.dx_min = min(self.dx)
        self.apic = config["flip"]["transfer"] == "apic"
        self.flip_ratio = ti.field(ti.f32, ())
        self.iterations = ti.field(ti.i32, ())
        # The least pressure: 0, water pushes on a wall but cannot pull on it (tests lower it).
        self.pressure_floor = ti.field(ti.f32, ())
        self.drift = ti.field(ti.f32, ())
        self.separation = ti.field(ti.f32, ())
        self.live.update({"flip.flip_ratio": self.flip_ratio, "flip.pressure_iterations": self.iterations,
                          "flip.drift": self.drift, "flip.separation": self.separation})
        # Static stencil data, per face axis a (and a = -1: the cell centres).
        self.unit = [[int(b == a) for b in range(dim)] for a in range(dim)]
        self.shift = [[0.0 if b == a else 0.5 for b in range(dim)] for a in range(dim)] + [[0.5] * dim]
        self.top = [[n - (b != a) for b, n in enumerate(self.res)] for a in range(dim)] + \
            [[n - 1 for n in self.res]]
        res = tuple(self.res)
        # Cell fields with a border of one solid cell (the container's walls): a neighbour of a cell
        # or face is always inside them, so no stencil needs a bounds test.
        padded = dict(shape=tuple(n + 2 for n in self.res), offset=(-1,) * dim)
        self.cell_type = ti.field(ti.i32, **padded)
        self.solid = ti.field(ti.i32, **padded)  # static: the border and the obstacles
        self.pressure = ti.field(ti.f32, **padded)  # 0 wherever not fluid
        self.spread = ti.field(ti.f32, **padded)  # q: the drift compensation's potential, likewise
        self.fill = ti.field(ti.f32, res)  # the part of the cell the particles' squares cover
        self.compression = ti.field(ti.f32, res)  # Σ max(ρ_i/ρ0 − 1, 0) over the cell's particles
        self.excess = ti.field(ti.f32, res)  # Σ (ρ_i/ρ0 − 1), both signs
        self.members = ti.field(ti.i32, res)  # particles in the cell
        self.rhs = ti.field(ti.f32, res)
        self.rhs_spread = ti.field(ti.f32, res)
        self.diag = ti.field(ti.f32, res)  # Σ 1/Δ_a² over the cell's neighbours that are not solid
        faces = [tuple(n + (a == b) for b, n in enumerate(self.res)) for a in range(dim)]
        self.u = [ti.field(ti.f32, f) for f in faces]  # u[a]: velocity component a on the a-faces
        self.u_old = [ti.field(ti.f32, f) for f in faces]
        # The scatter's sums, in two copies (the stripes of one parity add into one: _scatter_stripes):
        # per face (Σ w u_a, Σ w), per cell (fill, compression, excess, members).
        self.face_sums = [ti.Vector.field(2, ti.f32, (2,) + f) for f in faces]
        self.cell_sums = ti.Vector.field(4, ti.f32, (2,) + res)
        self.u_drift = [ti.field(ti.f32, f) for f in faces]  # −∂q/∂x_a on the a-faces
        # Fluid cells by colour (red-black): compact lists, so a sweep visits only the fluid.
        self.fluid_cells = ti.Vector.field(dim, ti.i32, (2, math.prod(self.res)))
        self.fluid_count = ti.field(ti.i32, 2)
        # The separation: each particle's push from its too-close neighbours.
        self.gap = GAP * float(fluid["spacing"])
        self.dp = ti.Vector.field(dim, ti.f32, cap)
        self.Push = ti.types.struct(dp=ti.types.vector(dim, ti.f32), fluid=ti.f32, wall=ti.f32)
        self.drift_v = ti.Vector.field(dim, ti.f32, cap)  # −∇q at the particle: moves it, is not kept
        # APIC: each particle's velocity gradient, one row c[a] = ∇u_a per component; it moves with
        # the particle through the grid's reorder.
        self.c = [ti.Vector.field(dim, ti.f32, cap) for _ in range(dim)] if self.apic else []
        for row in self.c:
            grid.carry(row)
        # The pressure is the grid's, sampled by the transfer back; refresh() reorders the particles
        # between steps (its own rebuild), which must not part a particle from its pressure.
        grid.carry(particles.pressure)
        # On a CPU each solve's sweeps run serially, the two solves side by side (cpu_solves), the
        # scatter to the grid in parallel without atomics (_scatter_stripes), and the solves and the
        # particle half are one launch (_solve_to_particles).
        self.serial = on_cpu()
        # The scatter's stripes: columns of the SPH grid's cells (the particles are sorted by cell, a
        # row along x contiguous). A particle moves at most a gap after the grid's build (the
        # separation's push is at most half of one) and writes nodes up to a cell from its own: the
        # stripe between two of one parity is wider than both their reaches (tests/test_flip.py).
        reach = 2.0 * self.gap + 4.0 * self.dx[0]
        self.stripe = int(reach // grid.cell_size) + 1
        self.stripes = math.ceil(grid.res[0] / self.stripe)
        self._solid_ready = False
        self._cold = True  # the pressure holds no last step's solve

    # --- the static solid mask ------------------------------------------------------------------
    def _init_solid(self):
        """Cells whose centre lies in an obstacle are solid (a staircase of the surface); the container
        is the grid's own boundary (faces on it carry no flux)."""
        axes = [self.lower[a] + (np.arange(n) + 0.5) * self.dx[a] for a, n in enumerate(self.res)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.dim)
        inside = np.zeros(len(centres), bool)
        for t in self.config["obstacle"]:
            inside |= signed_distance(t, centres) < 0.0
        solid = np.full([n + 2 for n in self.res], SOLID, np.int32)
        solid[(slice(1, -1),) * self.dim] = inside.reshape(self.res) * SOLID
        self.solid.from_numpy(solid)
        self._solid_ready = True

    # --- helpers --------------------------------------------------------------------------------
    @ti.func
    def cell_of(self, x):
        c = ti.cast(ti.floor((x - ti.Vector(self.lower)) / ti.Vector(self.dx)), ti.i32)
        return ti.max(ti.min(c, ti.Vector(self.res) - 1), 0)

    @ti.func
    def _face_stencil(self, x, a: ti.template()):
        """The lower corner and the fractions of the 2^dim a-faces around x (trilinear)."""
        s = (x - ti.Vector(self.lower)) / ti.Vector(self.dx) - ti.Vector(ti.static(self.shift[a]))
        base = ti.max(ti.min(ti.cast(ti.floor(s), ti.i32), ti.Vector(ti.static(self.top[a])) - 1), 0)
        return base, ti.min(ti.max(s - ti.cast(base, ti.f32), 0.0), 1.0)

    @ti.func
    def _corner_weight(self, frac, off):
        w = 1.0
        for b in ti.static(range(self.dim)):
            w *= 1.0 - frac[b] + off[b] * (2.0 * frac[b] - 1.0)  # frac where off is 1, else 1 − frac
        return w

    @ti.func
    def _corner_gradient(self, frac, off):
        """∇ of _corner_weight with respect to the particle's position."""
        g = ti.Vector.zero(ti.f32, self.dim)
        for b in ti.static(range(self.dim)):
            g[b] = (2.0 * off[b] - 1.0) / self.dx[b]
            for c in ti.static(range(self.dim)):
                if ti.static(c != b):
                    g[b] *= 1.0 - frac[c] + off[c] * (2.0 * frac[c] - 1.0)
        return g

    @ti.func
    def _keep_off(self, x):
        """Mirrored at the planes half a spacing inside the walls (by at most half a spacing), not
        clamped onto them: clamped, the particles that overshoot in one step all land on one plane,
        or in an edge on one line, where they stay."""
        lo, hi, r = ti.Vector(self.keep_lo), ti.Vector(self.keep_hi), self.radius
        x = ti.select(x < lo, lo + ti.min(lo - x, r), x)
        return ti.select(x > hi, hi - ti.min(x - hi, r), x)

    @ti.func
    def deposit_fill(self, x, c, copy):
        """Add the particle's square (Δx wide, centred on x, in cell c) to the cells it overlaps: per
        axis its own cell and at most one neighbour (Δx is at most a cell). A part beyond the
        container (never, with the keep-off) stays in c."""
        own = ti.Vector.zero(ti.f32, self.dim)
        step = ti.Vector.zero(ti.i32, self.dim)
        for b in ti.static(range(self.dim)):
            lo = self.lower[b] + c[b] * self.dx[b]
            below = ti.max(lo - (x[b] - self.radius), 0.0)
            above = ti.max(x[b] + self.radius - (lo + self.dx[b]), 0.0)
            own[b] = 1.0 - ti.min(below + above, 2.0 * self.radius) / (2.0 * self.radius)
            if below > 0 and c[b] > 0:
                step[b] = -1
            elif above > 0 and c[b] < self.res[b] - 1:
                step[b] = 1
            else:
                own[b] = 1.0
        for off in ti.static(ti.grouped(ti.ndrange(*([2] * self.dim)))):
            w = 1.0
            for b in ti.static(range(self.dim)):
                w *= own[b] + off[b] * (1.0 - 2.0 * own[b])  # the neighbour's part where off is 1
            if w > 0:
                fill = ti.Vector([w / self.rest_count, 0.0, 0.0, 0.0])  # cell_sums' first component
                self._acc(self.cell_sums, copy, c + off * step, fill)

    # --- 5. particles ---------------------------------------------------------------------------
    @ti.func
    def advect(self):
        for i in range(self.particles.n[None]):
            x, v = self.particles.x[i], self.particles.v[i]
            dt, drift = self.dt[None], self.drift_v[i]
            # Midpoint (RK2) through the projected grid velocity: a straight line along v leaves a curved
            # streamline by O(Δt²) a step, which at several cells a step compresses the flow.
            move = dt * (self.grid_velocity(x + 0.5 * dt * (v + drift), v) + drift)
            pieces = 1
            if ti.static(self.has_obstacles):
                # An obstacle is a hard wall tested where a move ends, and a step may cross several
                # cells: a move is taken in pieces of at most half a cell, so none skips through a
                # thin obstacle (the container's walls are mirrored at any distance).
                pieces = ti.max(1, ti.cast(ti.ceil(move.norm() / (0.5 * self.dx_min)), ti.i32))
            for _ in range(pieces):
                x, v = self.boundary.apply(self._keep_off(x + move / pieces), v)
            self.particles.x[i], self.particles.v[i] = x, v

    # --- 1. separation --------------------------------------------------------------------------
    @ti.func
    def _push(self, rij, r2):
        """Half the shortfall of a pair closer than the gap, along x_i − x_j (0 for j = i, at r = 0)."""
        push = ti.Vector.zero(ti.f32, self.dim)
        # Few pairs are closer than the gap (none in a rest lattice): a branch skips the square root
        # and the division for the others.
        if r2 < self.gap * self.gap:
            r = ti.sqrt(r2)
            push = (0.5 * ti.max(self.gap - r, 0.0) / ti.max(r, 1e-30)) * rij
        return push

    @ti.func
    def _push_pair(self, i, j, rij, r2, s: ti.template()):
        self.density_pair(i, j, rij, r2, s)
        s.dp += self._push(rij, r2)

    @ti.func
    def _push_wall(self, i, b, rib, r2, s: ti.template()):
        # A boundary particle lies where the fluid's mirror image in the wall would (Δx/2 behind it):
        # it pushes as that image would, with the image's half of the move.
        self.boundary.density_wall(i, b, rib, r2, s)
        s.dp += self._push(rib, r2)

    @ti.func
    def _push_done(self, i, s):
        self.particles.density[i] = self.density(s)
        self._push_only_done(i, s)

    @ti.func
    def _push_only(self, i, j, rij, r2, s: ti.template()):
        s.dp += self._push(rij, r2)

    @ti.func
    def _push_only_done(self, i, s):
        dp = self.separation[None] * s.dp
        self.dp[i] = dp * ti.min(1.0, 0.5 * self.gap / ti.max(dp.norm(), 1e-30))

    @ti.func
    def separate(self):
        if ti.static(self.dim == 2):
            # One pass, one lane, untested: 2.3x faster than the grid's default (the module's notes).
            self.grid.for_all_neighbors(self._push_pair, self._push_wall, self.Push, self._push_done,
                                        lanes=1, test=False)
        else:
            # Two passes: the density sum alone vectorises (the push's branch keeps the fused pass
            # scalar), and the push needs only the 8 cells nearest the particle (GAP < h/2).
            self.densities()
            self.grid.for_all_neighbors(self._push_only, self._push_only, self.Push, self._push_only_done,
                                        near=True)
        for i in range(self.particles.n[None]):
            x = self.particles.x[i] + self.dp[i]
            self.particles.x[i], _ = self.boundary.apply(self._keep_off(x), self.particles.v[i])

    # --- 2. particles to grid -------------------------------------------------------------------
    @ti.func
    def _acc(self, field: ti.template(), copy, I, value):
        """field[copy, I] += value: a plain load and store on a CPU (no other thread writes there:
        _scatter_stripes), an atomic add on a GPU."""
        at = ti.Vector([copy] + [I[b] for b in ti.static(range(self.dim))])
        if ti.static(self.serial):
            field[at] = field[at] + value
        else:
            field[at] += value

    @ti.func
    def _scatter(self, i, copy):
        """Particle i's body forces, then its velocity to the faces, its square to the fill, its
        compression to its cell, in the sums' `copy`."""
        dt, g = self.dt[None], self.gravity[None]
        x, v = self.particles.x[i], self.particles.v[i]
        v += dt * (g + self.forcing.acceleration(x, v))  # body forces, before the projection
        self.particles.v[i] = v
        for a in ti.static(range(self.dim)):
            base, frac = self._face_stencil(x, a)
            for off in ti.grouped(ti.ndrange(*([2] * self.dim))):
                w = self._corner_weight(frac, off)
                u = v[a]
                if ti.static(self.apic):  # u_a at the face, extrapolated along ∇u_a
                    u += self.c[a][i].dot((off - frac) * ti.Vector(self.dx))
                self._acc(self.face_sums[a], copy, base + off, ti.Vector([w * u, w]))
        c = self.cell_of(x)
        self.deposit_fill(x, c, copy)
        e = self.particles.density[i] / self.rest_density - 1.0
        self._acc(self.cell_sums, copy, c, ti.Vector([0.0, ti.max(e - DEAD_BAND, 0.0), e, 1.0]))

    @ti.func
    def _scatter_stripes(self):
        """The scatter on a CPU, in parallel without atomics: by stripes, each stripe's particles in
        order, the even stripes adding into one copy of the sums and the odd ones into the other (two
        stripes of one parity never write the same node), so the sums do not depend on the threads.
        Against the serial scatter (0.50 ms of the 2D demo's 2.4 ms step on 2 threads), benchmarks/ab.py:
        the 2D demo 1.085x, the 3D dam break 1.07x. The even and then the odd stripes into one copy,
        two loops, compiled the scatter twice (the 3D first step 2.4 s longer). Each stripe is given
        WORKER_GRAIN iterations."""
        res0 = self.grid.res[0]
        for t in range(WORKER_GRAIN * self.stripes):
            if t % WORKER_GRAIN == 0:
                k = t // WORKER_GRAIN
                c0, c1 = k * self.stripe, ti.min((k + 1) * self.stripe, res0)
                for row in range(self.grid.num_cells // res0):
                    start, end = self.grid.columns_range(row, c0, c1)
                    for i in range(start, end):
                        self._scatter(i, k % 2)

    @ti.func
    def particles_to_grid(self):
        for I in ti.grouped(self.cell_type):
            self.cell_type[I] = self.solid[I]
        if ti.static(self.serial):
            self._scatter_stripes()
        else:
            for i in range(self.particles.n[None]):
                self._scatter(i, 0)
        # The sums are read once and left zero for the next scatter (no passes to clear them).
        zero4, zero2 = ti.Vector.zero(ti.f32, 4), ti.Vector.zero(ti.f32, 2)
        for I in ti.grouped(self.fill):
            cell = self.cell_sums[0, I] + self.cell_sums[1, I]
            self.cell_sums[0, I], self.cell_sums[1, I] = zero4, zero4
            self.fill[I], self.compression[I], self.excess[I] = cell[0], cell[1], cell[2]
            self.members[I] = ti.cast(cell[3] + 0.5, ti.i32)
            if self.cell_type[I] == AIR and cell[0] >= 0.5:  # fluid: filled at least half
                self.cell_type[I] = FLUID
        for a in ti.static(range(self.dim)):
            for I in ti.grouped(self.u[a]):
                face = self.face_sums[a][0, I] + self.face_sums[a][1, I]
                self.face_sums[a][0, I], self.face_sums[a][1, I] = zero2, zero2
                u = face[0] / face[1] if face[1] > 0 else 0.0
                if ti.static(not self.apic):
                    self.u_old[a][I] = u  # u*, for FLIP's update
                # No flux through a solid face (the container's faces and the obstacles').
                if self.cell_type[I - ti.Vector(self.unit[a])] == SOLID or self.cell_type[I] == SOLID:
                    u = 0.0
                self.u[a][I] = u

    # --- 3. projection --------------------------------------------------------------------------
    @ti.func
    def prepare_solve(self):
        self.fluid_count[0] = 0
        self.fluid_count[1] = 0
        for I in ti.grouped(self.cell_type):
            if self.cell_type[I] == FLUID:
                div = 0.0
                for a in ti.static(range(self.dim)):
                    div += (self.u[a][I + ti.Vector(self.unit[a])] - self.u[a][I]) / self.dx[a]
                self.rhs[I] = -div
                members = ti.max(self.members[I], 1)
                c = self.compression[I] / members
                if self._inner(I):  # the surface's cells are short of neighbours, not expanded
                    e = self.excess[I] / members
                    c = ti.max(e - DEAD_BAND, 0.0) + ti.min(e + SWELL_BAND, 0.0)
                self.rhs_spread[I] = self.drift[None] * c / self.dt[None]
                # Not warm-started: q answers this step's compression only (a source's potential
                # reaches the whole fluid, and carried over it piles up: 10x in 0.3 s).
                self.spread[I] = 0.0
                diag = 0.0
                for a in ti.static(range(self.dim)):
                    for s in ti.static((-1, 1)):
                        n = I + s * ti.Vector(self.unit[a])
                        t = self.cell_type[n]
                        if t == FLUID:
                            diag += 1.0 / (self.dx[a] * self.dx[a])
                        elif t == AIR:
                            diag += 1.0 / (self.surface_fraction(I, n) * self.dx[a] * self.dx[a])
                self.diag[I] = diag
                colour = 0
                for a in ti.static(range(self.dim)):
                    colour += I[a]
                k = ti.atomic_add(self.fluid_count[colour % 2], 1)
                self.fluid_cells[colour % 2, k] = I
            else:
                self.pressure[I] = 0.0  # air, and warm starts of cells that emptied
                self.spread[I] = 0.0

    @ti.func
    def _inner(self, I):
        """A fluid cell whose 2·dim neighbours are fluid too."""
        inner = True
        for a in ti.static(range(self.dim)):
            for s in ti.static((-1, 1)):
                if self.cell_type[I + s * ti.Vector(self.unit[a])] != FLUID:
                    inner = False
        return inner

    @ti.func
    def surface_fraction(self, fluid, air):
        """θ: where between the centres of a fluid cell and its air neighbour the surface lies, in
        cells from the fluid cell's centre (the ghost-fluid method, Gibou et al. 2002); p = 0 there.
        A plane surface across the link leaves a fill f = θ + ½ in the fluid cell when it lies in
        it, or g = θ − ½ in the air cell: θ = min(f, 1) + g − ½ is both (f ≥ ½ and g < ½ by
        the cells' types)."""
        theta = ti.min(self.fill[fluid], 1.0) + ti.min(self.fill[air], 0.5) - 0.5
        return ti.min(ti.max(theta, THETA_MIN), 1.0)

    @ti.func
    def sweep(self, p: ti.template(), rhs: ti.template(), positive: ti.template()):
        """One red-black SOR sweep: the fluid cells of one colour, then of the other. `positive`:
        p is kept ≥ the pressure's floor, 0 (projected SOR)."""
        for colour in ti.static(range(2)):
            for k in range(self.fluid_count[colour]):
                I = self.fluid_cells[colour, k]
                off = 0.0  # air and solid cells hold p = 0
                for a in ti.static(range(self.dim)):
                    e = ti.Vector(self.unit[a])
                    off += (p[I - e] + p[I + e]) / (self.dx[a] * self.dx[a])
                diag = self.diag[I]
                if diag > 0:
                    # (Not +=: in a parallel loop that is an atomic add.)
                    p[I] = p[I] + SOR * ((rhs[I] + off) / diag - p[I])
                    if ti.static(positive):
                        p[I] = ti.max(p[I], self.pressure_floor[None])

    @ti.kernel
    def _sweeps(self, p: ti.template(), rhs: ti.template(), positive: ti.template()):
        # A GPU: each colour's cells in parallel, SWEEPS_PER_LAUNCH sweeps unrolled in a launch.
        for _ in ti.static(range(SWEEPS_PER_LAUNCH)):
            self.sweep(p, rhs, positive)

    @ti.func
    def cpu_solves(self, sweeps):
        """A CPU: one sweep over a few thousand cells costs less than waking the thread pool (4x
        faster serial, measured on 2 cores), so each solve's sweeps run in one serial loop: one task
        to compile, where the unrolled form compiles 2 SWEEPS_PER_LAUNCH tasks (1.3 s of a 2D scene's
        6 s compile, twice that in 3D). The cells are visited in the same order. The pressure's and
        the drift's solves are independent: each has a worker of its own."""
        for t in range(2 * WORKER_GRAIN):
            if t == 0:
                for _ in range(sweeps):
                    self.sweep(self.pressure, self.rhs, True)
            elif t == WORKER_GRAIN:
                for _ in range(SWEEPS_PER_LAUNCH):
                    self.sweep(self.spread, self.rhs_spread, False)

    def solve(self, p, rhs, sweeps: int, positive: bool):
        """`sweeps` (whole launches of them) red-black sweeps of p on a GPU, kept ≥ the pressure's
        floor where `positive`."""
        for _ in range(sweeps // SWEEPS_PER_LAUNCH):
            self._sweeps(p, rhs, positive)

    @ti.func
    def face_gradient(self, p: ti.template(), I, a: ti.template()):
        """∂p/∂x_a on the a-face I, with p = 0 on the surface (θΔ from the fluid cell's centre) and no
        gradient through a solid face or between two air cells."""
        lo = I - ti.Vector(self.unit[a])
        tl, th = self.cell_type[lo], self.cell_type[I]
        grad = 0.0
        if tl == FLUID and th == FLUID:
            grad = (p[I] - p[lo]) / self.dx[a]
        elif tl == FLUID and th == AIR:
            grad = -p[lo] / (self.surface_fraction(lo, I) * self.dx[a])
        elif tl == AIR and th == FLUID:
            grad = p[I] / (self.surface_fraction(I, lo) * self.dx[a])
        return grad

    @ti.func
    def project(self):
        for a in ti.static(range(self.dim)):
            for I in ti.grouped(self.u[a]):
                self.u[a][I] -= self.face_gradient(self.pressure, I, a)
                # Once per face, not per particle and corner: inlined 2^dim·dim times in the
                # transfer back, the ghost-fluid branches made 3D compiles take 24 s.
                self.u_drift[a][I] = -self.face_gradient(self.spread, I, a)

    # --- 4. grid to particles -------------------------------------------------------------------
    @ti.func
    def _valid(self, I, a: ti.template()):
        """A face takes part in the transfer back if it borders a fluid cell."""
        return self.cell_type[I - ti.Vector(self.unit[a])] == FLUID or self.cell_type[I] == FLUID

    @ti.func
    def grid_velocity(self, x, v):
        """The projected grid velocity at x, faces that do not border the fluid counting as v: so it
        is v away from the fluid and changes smoothly at its edge (normalised over the faces next to
        fluid, a particle at a front switched between a face's velocity and its own, and CPU and GPU
        runs parted by 15% of a spacing in 20 steps)."""
        out = v
        for a in ti.static(range(self.dim)):
            base, frac = self._face_stencil(x, a)
            for off in ti.grouped(ti.ndrange(*([2] * self.dim))):
                I = base + off
                if self._valid(I, a):
                    out[a] += self._corner_weight(frac, off) * (self.u[a][I] - v[a])
        return out

    @ti.func
    def grid_to_particles(self):
        for i in range(self.particles.n[None]):
            flip = self.flip_ratio[None]
            x, v = self.particles.x[i], self.particles.v[i]
            for a in ti.static(range(self.dim)):
                base, frac = self._face_stencil(x, a)
                wsum, pic, delta, spread = 0.0, 0.0, 0.0, 0.0
                for off in ti.grouped(ti.ndrange(*([2] * self.dim))):
                    I = base + off
                    if self._valid(I, a):
                        w = self._corner_weight(frac, off)
                        wsum += w
                        pic += w * self.u[a][I]
                        if ti.static(not self.apic):  # FLIP's update; APIC's is the grid's velocity
                            delta += w * (self.u[a][I] - self.u_old[a][I])
                        spread += w * self.u_drift[a][I]
                self.drift_v[i][a] = 0.0
                if wsum > 0:
                    pic /= wsum
                    delta /= wsum
                    self.drift_v[i][a] = spread / wsum
                    if ti.static(self.apic):
                        v[a] = pic
                    else:
                        v[a] = flip * (v[a] + delta) + (1.0 - flip) * pic
                if ti.static(self.apic):
                    # ∇u_a = Σ ∇w_I u_I; faces that do not border the fluid count as u_I = v_a
                    # (∇w sums to zero over the stencil, so a uniform flow has no gradient).
                    grad = ti.Vector.zero(ti.f32, self.dim)
                    for off in ti.grouped(ti.ndrange(*([2] * self.dim))):
                        I = base + off
                        if self._valid(I, a):
                            grad += self._corner_gradient(frac, off) * (self.u[a][I] - v[a])
                    self.c[a][i] = grad
            self.particles.v[i] = v
            # Pressure between the cell centres (air at p = 0): a hydrostatic column reads ρ0 g d.
            base, frac = self._face_stencil(x, -1)
            p = 0.0
            for off in ti.grouped(ti.ndrange(*([2] * self.dim))):
                p += self._corner_weight(frac, off) * self.pressure[base + off]
            self.particles.pressure[i] = self.rest_density * p / self.dt[None]

    # --- the step -------------------------------------------------------------------------------
    @ti.func
    def to_particles(self):
        self.project()
        self.grid_to_particles()
        self.advect()

    @ti.kernel
    def _to_grid(self):
        self.grid.build()
        self.separate()
        self.particles_to_grid()
        self.prepare_solve()

    @ti.kernel
    def _to_particles(self):
        self.to_particles()

    @ti.kernel
    def _solve_to_particles(self, cold: ti.i32):
        # A CPU: both solves and the particle half in one launch (benchmarks/ab.py against a launch
        # each, the 2D demo: 1.05-1.06x). The whole step in one launch was 1.08x, but a 3D scene's
        # first step then compiled in 12.3 s instead of 6.7 (this: 7.1 s; the grid half with the
        # solves: 1.06-1.07x, 7.3-8.1 s). The sweeps are counted here: read from Python, the field
        # cost 16 us a step.
        self.cpu_solves(step_sweeps(self.iterations[None], cold))
        self.to_particles()

    def step(self):
        if not self._solid_ready:
            self._init_solid()
        # The first step after a reset has no last step's pressure to start from: it solves to the
        # hydrostatic profile (a deep column needs ~its depth in cells of sweeps), so that a fluid at
        # rest is not set moving by the solve's residual.
        cold, self._cold = self._cold, False
        self._to_grid()
        if self.serial:
            self._solve_to_particles(cold)
            return
        sweeps = int(step_sweeps(int(self.iterations[None]), int(cold)))
        self.solve(self.pressure, self.rhs, sweeps, positive=True)
        # The drift's potential has both signs; its source is local: a launch's sweeps resolve it.
        self.solve(self.spread, self.rhs_spread, SWEEPS_PER_LAUNCH, positive=False)
        self._to_particles()

    def reset(self):
        self.pressure.fill(0.0)
        self._cold = True

    density_in_step = False  # the step never sums densities: refresh() does, for what reads them

    @ti.kernel
    def _refresh(self):
        self.grid.build()
        self.densities()

    def refresh(self):
        if not self._solid_ready:
            self._init_solid()
        self._refresh()

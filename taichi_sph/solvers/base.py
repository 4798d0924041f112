"""What every solver shares: the runtime parameters a GUI can change between steps."""
import taichi as ti

from .. import lattice
from ..config.keys import PARAMS, unread


def set_live(field, value):
    field[None] = value if isinstance(value, (int, float)) else list(value)


def get_live(field):
    value = field[None]
    return float(value) if isinstance(value, (int, float)) else [float(a) for a in value]


def lattice_mass(rest_density: float, spacing: float, kernels) -> float:
    """The particle mass that gives exactly ρ0 inside the initial lattice.

    m = ρ0 Δx^dim would be the obvious choice, but the poly6 sum over a lattice is not its integral:
    at h = 2Δx it overshoots by 1.5% (2D) and 1.0% (3D). With a sound speed ten times the free-fall
    speed that overshoot is a pressure as large as the hydrostatic one at several fluid heights, and
    the initial block would explode. Dividing by the lattice sum removes it.
    """
    dim, h = kernels.dim, kernels.h
    return lattice.lattice_mass(rest_density, spacing, dim, h, lattice.poly6_host(dim, h))


@ti.data_oriented
class Solver:
    name = ""
    adaptive = False  # True: step() chooses its own dt (read back after each step)
    stats_columns = ()  # what stats() returns, as extra stats.csv columns
    # False: step() leaves particles.density as it was (not of the positions it moves to); Scene
    # then calls refresh() before anything reads the density (statistics, states, frames).
    density_in_step = True
    refresh_to_step = False  # True: step() reads what refresh() leaves; Scene observes before stepping

    def __init__(self, particles, grid, kernels, boundary, forcing, config: dict):
        self.particles = particles
        self.grid = grid
        self.kernels = kernels
        self.boundary = boundary
        self.forcing = forcing  # forcing.py: the mouse, added in every solver's integration
        self.dim = particles.dim
        fluid = config["fluid"]
        self.rest_density = float(fluid["rest_density"])
        self.mass = lattice_mass(self.rest_density, float(fluid["spacing"]), kernels)
        self.dt = ti.field(ti.f32, ())
        self.gravity = ti.Vector.field(self.dim, ti.f32, ())
        # Parameters that may change between steps, by their config key. Constructors only allocate:
        # Scene writes the values once every field exists (see simulation.py for why).
        self.live = {"simulation.dt": self.dt, "simulation.gravity": self.gravity}
        # The density sum of Grid.for_all_neighbors: Σ_j W_ij over fluid, Σ_b Ψ_b W_ib over walls.
        self.DensitySum = ti.types.struct(fluid=ti.f32, wall=ti.f32)

    def check_live(self):
        """`live` binds a field to every live key (config/keys.py) that this solver reads in its own
        section, [simulation] and [fluid] (the boundary's and the mouse's are theirs), and to no other
        key: a key left out would lose its slider without a word."""
        own = ("simulation", "fluid", self.name)
        declared = {p.key for p in PARAMS if p.live and p.section in own and p.key not in unread(self.name)}
        if set(self.live) != declared:
            raise RuntimeError(f"solvers/{self.name}.py binds the live keys {sorted(self.live)}, but it reads "
                               f"{sorted(declared)} (config/keys.py, solvers/{self.name}_spec.py)")

    def set(self, key: str, value):
        set_live(self.live[key], value)

    def get(self, key: str):
        return get_live(self.live[key])

    def step(self):
        """Advance one time step."""
        raise NotImplementedError

    def reset(self):
        """The scene was reset to its initial state: forget what the last steps left (warm starts)."""

    def refresh(self):
        """Recompute density and pressure for the current positions, without moving anything."""
        raise NotImplementedError

    def stats(self) -> dict:
        """Solver figures for stats.csv (iterations, residuals, ...) since the last call."""
        return {}

    # --- the density sum, the same in every solver (Grid.for_all_neighbors) ----------------------
    @ti.func
    def density_pair(self, i, j, rij, r2, s: ti.template()):
        w = ti.static(self._density_w())
        s.fluid += w(r2)  # times m once, in density()

    @ti.func
    def density(self, s):
        """ρ_i from a sum that density_pair and boundary.density_wall added to."""
        return self.mass * s.fluid + s.wall

    @ti.func
    def densities(self):
        """The density sum of every particle, fluid and walls, then _density_done(i, s), which writes ρ_i
        = density(s) (muller03's also its pressure). Untested: the sum is as cheap as the distance
        test (Grid.for_all_neighbors). At the top level of a kernel, after the grid's build."""
        self.grid.for_all_neighbors(self.density_pair, self.boundary.density_wall, self.DensitySum,
                                    self._density_done, test=False)

    @ti.func
    def _density_done(self, i, s):
        self.particles.density[i] = self.density(s)

    def _density_w(self):
        kernel, name, _ = self.density_kernel()
        return getattr(kernel, name)

    def density_kernel(self):
        """The kernel boundary particles' volumes are computed with: (an object, the name of its
        Taichi W(r²), the same W(r) in numpy)."""
        return self.kernels, "poly6", lattice.poly6_host(self.dim, self.kernels.h)

"""The density constraint of Position Based Fluids (Macklin & Müller 2013, eq. 8-11): its sums over a
particle's neighbours, shared by pbf's constraint pass and flip's separation.

Its scale S0 = Σ_k |∇_k C_i|² on the rest lattice is lattice.py's rest_gradient_sum."""
import taichi as ti


class DensityConstraint:
    """The density constraint's sums for Grid.for_all_neighbors: ρ_i, Σ_j |∇_j C_i|² and ∇_i C_i,
    split into the fluid's and the walls' shares (into a constraint_sum struct). A solver mixing it in
    provides mass, rest_density, kernels, boundary and density_pair (solvers/base.py)."""

    @ti.func
    def _grad_c(self, rij, r2):
        """∇_j C_i = −(m/ρ0) ∇W_ij for a fluid neighbour j; the j = i term is 0."""
        return (self.mass / self.rest_density) * self.kernels.spiky_grad(rij, ti.sqrt(r2))

    @ti.func
    def _constraint_pair(self, i, j, rij, r2, s: ti.template()):
        g = self._grad_c(rij, r2)
        self.density_pair(i, j, rij, r2, s)
        s.grad2 += g.dot(g)
        s.grad += g

    @ti.func
    def _constraint_wall(self, i, b, rib, r2, s: ti.template()):
        self.boundary.density_wall(i, b, rib, r2, s)
        psi = self.boundary.particles.psi[b]
        s.grad_wall += (psi / self.rest_density) * self.kernels.spiky_grad(rib, ti.sqrt(r2))


def constraint_sum(dim: int):
    """What the constraint pass sums per particle; fluid and wall are the density's (base.py)."""
    vec, f32 = ti.types.vector(dim, ti.f32), ti.f32
    return ti.types.struct(fluid=f32, wall=f32, grad2=f32, grad=vec, grad_wall=vec)

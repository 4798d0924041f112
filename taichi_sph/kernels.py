"""The smoothing kernels of Müller, Charypar & Gross 2003, in 2D and 3D.

All three have support radius h and vanish for r >= h.

    poly6          W(r) = C (h² − r²)³                      density (eq. 2)
    spiky          W(r) = C (h − r)³                        its gradient: pressure (eq. 5)
    viscosity      W(r) = C (−r³/2h³ + r²/h² + h/2r − 1)    its Laplacian: viscosity (eq. 6)

The paper gives the 3D constants. The 2D ones follow from the same conditions, with the
integral taken over the disc (dV = 2πr dr) instead of the ball (dV = 4πr² dr):

    poly6       ∫ (h²−r²)³ 2πr dr = π h⁸/4              → C = 4/(π h⁸)        (3D: 315/(64 π h⁹))
    spiky       ∫ (h−r)³ 2πr dr   = π h⁵/10             → C = 10/(π h⁵)       (3D: 15/(π h⁶))
    viscosity   ∫ W 2πr dr        = 3π h²/10 · C        → C = 10/(3π h²)      (3D: 15/(2π h³))

The gradient of spiky is ∇W = −3C (h − r)² r̂, so −30/(π h⁵) in 2D and −45/(π h⁶) in 3D.

The viscosity Laplacian is used in the form L(r) = C_L (h − r). In 3D it is exactly the Laplacian of
the viscosity kernel: ∇²W = W'' + 2W'/r = 45/(π h⁶)(h − r). In 2D the Laplacian of that W is not of this
form (it is singular at r = 0), so the 2D constant is fixed by the condition the 3D one also meets and
that makes the SPH sum Σ V_j (v_j − v_i) L(r_ij) a consistent estimate of ∇²v: the second moment
(1/2d) ∫ r² L(r) dV = 1. In 3D, 45/(π h⁶) meets it exactly; in 2D it gives C_L = 40/(π h⁵).
"""
import math

import taichi as ti


def coefficients(dim: int, h: float) -> dict:
    """The normalisation constants above, as plain floats (one source of truth for kernels and tests)."""
    if dim == 2:
        return {
            "poly6": 4.0 / (math.pi * h**8),
            "spiky": 10.0 / (math.pi * h**5),
            "spiky_grad": -30.0 / (math.pi * h**5),
            "viscosity": 10.0 / (3.0 * math.pi * h**2),
            "viscosity_lap": 40.0 / (math.pi * h**5),
        }
    if dim == 3:
        return {
            "poly6": 315.0 / (64.0 * math.pi * h**9),
            "spiky": 15.0 / (math.pi * h**6),
            "spiky_grad": -45.0 / (math.pi * h**6),
            "viscosity": 15.0 / (2.0 * math.pi * h**3),
            "viscosity_lap": 45.0 / (math.pi * h**6),
        }
    raise ValueError(f"dim must be 2 or 3, got {dim}")


@ti.data_oriented
class SmoothingKernels:
    """The kernels for one (dim, h), as Taichi functions with their constants baked in."""

    def __init__(self, dim: int, h: float):
        self.dim = dim
        self.h = h
        self.h2 = h * h
        for name, value in coefficients(dim, h).items():
            setattr(self, "c_" + name, value)

    @ti.func
    def poly6(self, r2):
        """W_poly6 from the squared distance (no square root needed for density)."""
        d = ti.max(self.h2 - r2, 0.0)
        return self.c_poly6 * d * d * d

    @ti.func
    def spiky(self, r):
        d = ti.max(self.h - r, 0.0)
        return self.c_spiky * d * d * d

    @ti.func
    def spiky_grad(self, rij, r):
        """∇_i W_spiky(x_i − x_j) for rij = x_i − x_j, r = |rij|; zero at r = 0 and r ≥ h."""
        return self.spiky_grad_scale(r, 1.0 / ti.max(r, 1e-12 * self.h)) * rij

    @ti.func
    def spiky_grad_scale(self, r, inv_r):
        """s with ∇_i W_spiky = s (x_i − x_j), given r and 1/r (the solver has both from one rsqrt)."""
        d = ti.max(self.h - r, 0.0)
        return self.c_spiky_grad * d * d * inv_r

    @ti.func
    def viscosity(self, r):
        """The viscosity kernel itself (only its Laplacian enters the solver); infinite at r = 0."""
        h = self.h
        q = ti.max(r, 1e-12 * h)
        w = self.c_viscosity * (-(q**3) / (2 * h**3) + q * q / (h * h) + h / (2 * q) - 1.0)
        return ti.select(r < h, w, 0.0)

    @ti.func
    def viscosity_lap(self, r):
        return self.c_viscosity_lap * ti.max(self.h - r, 0.0)

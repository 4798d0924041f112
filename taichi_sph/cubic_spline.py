"""The cubic B-spline kernel (Monaghan 1992) with support radius h: the kernel of `dfsph`.

    W(q) = σ (6(q³ − q²) + 1)   for q = r/h ≤ ½
    W(q) = σ 2(1 − q)³          for ½ < q ≤ 1,       σ = 40/(7π h²) (2D), 8/(π h³) (3D).

DFSPH's pressure is physical (it is what holds the fluid up), so its gradient must be consistent: on
the h = 2Δx lattice the cubic spline's gradient sum Σ V_j (x_j − x_i) ⊗ ∇W_ij is the identity to 1.3%
(2D) and 2% (3D), and its density sum is ρ0 to 0.1%, where Müller's spiky gradient falls 11% (2D)
short. Unlike the spiky kernel its gradient vanishes at r = 0; DFSPH's density solve keeps particles
apart, so it does not need the spiky kernel's repulsion at short range.
"""
import math

import numpy as np
import taichi as ti


def sigma(dim: int, h: float) -> float:
    if dim == 2:
        return 40.0 / (7.0 * math.pi * h * h)
    if dim == 3:
        return 8.0 / (math.pi * h**3)
    raise ValueError(f"dim must be 2 or 3, got {dim}")


def host_w(dim: int, h: float, r: np.ndarray) -> np.ndarray:
    """W(r) in numpy, for lattice sums computed once on the host."""
    q = np.asarray(r, float) / h
    inner = 6.0 * (q**3 - q**2) + 1.0
    outer = 2.0 * np.clip(1.0 - q, 0.0, None) ** 3
    return sigma(dim, h) * np.where(q <= 0.5, inner, outer)


def host_dw(dim: int, h: float, r: np.ndarray) -> np.ndarray:
    """dW/dr in numpy."""
    q = np.asarray(r, float) / h
    return sigma(dim, h) / h * np.where(q <= 0.5, 6.0 * (3.0 * q * q - 2.0 * q),
                                        -6.0 * np.clip(1.0 - q, 0.0, None) ** 2)


@ti.data_oriented
class CubicSpline:
    def __init__(self, dim: int, h: float):
        self.dim = dim
        self.h = h
        self.sigma = sigma(dim, h)

    @ti.func
    def W(self, r2):
        q = ti.sqrt(r2) / self.h
        # ti.select, not `if`: branch-free, so that lanes of Grid.for_all_neighbors run as SIMD
        w = ti.select(q <= 0.5, 6.0 * (q * q * q - q * q) + 1.0, 2.0 * ti.max(1.0 - q, 0.0) ** 3)
        return self.sigma * w

    @ti.func
    def grad(self, rij, r):
        """∇_i W(x_i − x_j) for rij = x_i − x_j, r = |rij|; zero at r = 0 and r ≥ h."""
        q = r / self.h
        dw = ti.select(q <= 0.5, 6.0 * (3.0 * q * q - 2.0 * q), -6.0 * ti.max(1.0 - q, 0.0) ** 2)
        return (self.sigma / self.h * dw / ti.max(r, 1e-12 * self.h)) * rij

    def host_w(self, r):
        return host_w(self.dim, self.h, r)

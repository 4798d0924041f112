"""Sums over the rest lattice, computed once on the host: the calibrations that make rest states exact.

The fluid starts on a cubic lattice of spacing Δx, and a particle's SPH sums there are not their
integrals (at h = 2Δx the poly6 density sum overshoots by 1.5% in 2D). Masses, boundary volumes,
muller03's pressure-gradient factor, the viscosity's Laplacian scale and the density constraint's S0
(pbf, flip) are therefore taken from the lattice itself, for whichever kernel a solver uses.
"""
import math

import numpy as np

from .kernels import coefficients


def offsets(dim: int, spacing: float, h: float, layer: bool = False) -> np.ndarray:
    """Lattice points within h of the origin (the origin included); `layer`: only those of the
    (dim−1)-dimensional layer through the origin, normal to y (a flat wall of boundary particles)."""
    reach = int(math.ceil(h / spacing))
    axis = np.arange(-reach, reach + 1) * spacing
    pts = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), -1).reshape(-1, dim)
    if layer:
        pts = pts[pts[:, 1] == 0.0]
    return pts[(pts**2).sum(1) < h * h]


def poly6_host(dim: int, h: float):
    """kernels.py's poly6 as a numpy function of r (for the sums here)."""
    c = coefficients(dim, h)["poly6"]
    return lambda r: c * np.clip(h * h - np.asarray(r) ** 2, 0.0, None) ** 3


def lattice_sum(dim: int, spacing: float, h: float, w, layer: bool = False) -> float:
    """Σ_j W(|x_j|) over the lattice (or the flat layer) around a particle, itself included."""
    return float(w(np.linalg.norm(offsets(dim, spacing, h, layer), axis=1)).sum())


def lattice_mass(rest_density: float, spacing: float, dim: int, h: float, w) -> float:
    """The mass that gives exactly ρ0 inside the lattice for the kernel w (solvers/base.py does the
    same for poly6)."""
    return rest_density / lattice_sum(dim, spacing, h, w)


def pressure_gradient_factor(dim: int, spacing: float, h: float) -> float:
    """κ of muller03: its symmetric pressure force −Σ V_j (p_i + p_j)/2 ∇W_ij is −κ∇p on the lattice.

    The average (p_i + p_j)/2 halves the gradient of Σ V_j p_j ∇W_ij ≈ ∇p, and on the h = 2Δx
    lattice the spiky gradient sum falls short by another 11% (2D) or 4% (3D): κ ≈ 0.44 (2D), 0.48
    (3D). At rest κ∇p = ρ0 g, so muller03 carries ρ0·g·depth/κ (README, tests/test_physics.py)."""
    xj = offsets(dim, spacing, h)
    r = np.linalg.norm(xj, axis=1)
    xj, r = xj[r > 0], r[r > 0]
    grad = (coefficients(dim, h)["spiky_grad"] * (h - r) ** 2 / r)[:, None] * (-xj)  # ∇_i W(x_i − x_j)
    p = xj[:, 0]  # a unit pressure gradient along x, p_i = 0 at x_i = 0
    return float((spacing**dim * p / 2 * grad[:, 0]).sum())


def laplacian_sum(dim: int, spacing: float, h: float, weight, volume: float) -> float:
    """Σ_j V (v_j − v_i) w(r_ij) over the lattice for v = y²/2, whose Laplacian is 1: how much of ∇²v a
    viscous operator Σ_j V (v_j − v_i) w(r_ij) gives on the lattice (1 where it is exact)."""
    x = offsets(dim, spacing, h)
    return float((volume * 0.5 * x[:, 1] ** 2 * weight(np.linalg.norm(x, axis=1))).sum())


def rest_gradient_sum(dim: int, spacing: float, h: float, volume: float) -> float:
    """S0 = Σ_k |∇_k C_i|² for a particle inside the rest lattice (∇_i C_i vanishes there)."""
    x = offsets(dim, spacing, h)
    r = np.linalg.norm(x, axis=1)
    x, r = x[r > 0], r[r > 0]
    dw = coefficients(dim, h)["spiky_grad"] * (h - r) ** 2  # |∇W| = −dW/dr, as a signed scalar
    return float(((volume * dw) ** 2).sum())

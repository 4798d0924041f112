"""The smoothing kernels: normalisation, and derivatives against finite differences (2D and 3D)."""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_sph.kernels import SmoothingKernels

H = 0.1
SAMPLES = 4001


@ti.data_oriented
class Probe:
    """Evaluates the kernels' Taichi functions at host-given points, in f64 for clean differences."""

    def __init__(self, dim, n):
        self.k = SmoothingKernels(dim, H)
        self.dim = dim
        self.r = ti.field(ti.f64, n)
        self.vec = ti.Vector.field(dim, ti.f64, n)
        self.out = ti.field(ti.f64, (n, 5))
        self.grad = ti.Vector.field(dim, ti.f64, n)

    @ti.kernel
    def radial(self):
        for i in self.r:
            r = self.r[i]
            self.out[i, 0] = self.k.poly6(r * r)
            self.out[i, 1] = self.k.spiky(r)
            self.out[i, 2] = self.k.viscosity(r)
            self.out[i, 3] = self.k.viscosity_lap(r)

    @ti.kernel
    def vector(self):
        for i in self.vec:
            v = self.vec[i]
            r = v.norm()
            self.out[i, 0] = self.k.spiky(r)
            self.out[i, 1] = self.k.viscosity(r)
            self.grad[i] = self.k.spiky_grad(v, r)

    def eval_radial(self, r):
        self.r.from_numpy(r)
        self.radial()
        return self.out.to_numpy()

    def eval_vector(self, v):
        self.vec.from_numpy(v)
        self.vector()
        return self.out.to_numpy()[:, :2], self.grad.to_numpy()


PROBES = {}


def probe(dim, n=SAMPLES):
    if (dim, n) not in PROBES:
        PROBES[dim, n] = Probe(dim, n)
    return PROBES[dim, n]


def shell(dim, r):
    return 2 * math.pi * r if dim == 2 else 4 * math.pi * r * r


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("column,name", [(0, "poly6"), (1, "spiky"), (2, "viscosity")])
def test_kernel_integrates_to_one(dim, column, name):
    # Midpoint rule on [0, h]; the viscosity kernel's h/2r singularity is integrable (r^(d-1) tames it).
    r = (np.arange(SAMPLES) + 0.5) * H / SAMPLES
    w = probe(dim).eval_radial(r)[:, column]
    integral = np.sum(w * shell(dim, r)) * H / SAMPLES
    assert integral == pytest.approx(1.0, abs=2e-4), name


@pytest.mark.parametrize("dim", [2, 3])
def test_kernels_vanish_outside_support(dim):
    r = np.linspace(H * (1 + 1e-6), 3 * H, SAMPLES)  # h is an f32 constant in the kernels
    assert np.all(probe(dim).eval_radial(r)[:, :4] == 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_spiky_grad_matches_finite_differences(dim):
    rng = np.random.default_rng(1)
    n = 500
    dirs = rng.normal(size=(n, dim))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = dirs * rng.uniform(0.05 * H, 0.95 * H, size=(n, 1))
    p = probe(dim, n)
    _, grad = p.eval_vector(pts)
    eps = 1e-6 * H
    fd = np.zeros_like(pts)
    for a in range(dim):
        e = np.zeros(dim)
        e[a] = eps
        fd[:, a] = (p.eval_vector(pts + e)[0][:, 0] - p.eval_vector(pts - e)[0][:, 0]) / (2 * eps)
    scale = np.abs(fd).max()
    assert np.abs(grad - fd).max() < 1e-5 * scale
    # The gradient points from j towards i's opposite: W falls off outward, so grad · r < 0.
    assert np.all(np.einsum("ij,ij->i", grad, pts) < 0)


def test_viscosity_laplacian_matches_finite_differences_3d():
    # In 3D, Müller's Laplacian is exactly ∇² of the viscosity kernel.
    rng = np.random.default_rng(2)
    n = 400
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.2 * H, 0.9 * H, size=n)
    pts = dirs * r[:, None]
    p = probe(3, n)
    eps = 1e-4 * H
    centre = p.eval_vector(pts)[0][:, 1]
    lap = np.zeros(n)
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        lap += p.eval_vector(pts + e)[0][:, 1] + p.eval_vector(pts - e)[0][:, 1] - 2 * centre
    lap /= eps * eps
    lap_kernel = probe(3).eval_radial(np.pad(r, (0, SAMPLES - n)))[:n, 3]
    assert np.abs(lap - lap_kernel).max() < 1e-4 * np.abs(lap_kernel).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_viscosity_laplacian_second_moment(dim):
    # The condition that fixes the 2D constant (kernels.py): (1/2d) ∫ r² L(r) dV = 1, so that
    # Σ V_j (v_j − v_i) L(r_ij) estimates ∇²v.
    r = (np.arange(SAMPLES) + 0.5) * H / SAMPLES
    lap = probe(dim).eval_radial(r)[:, 3]
    moment = np.sum(r * r * lap * shell(dim, r)) * H / SAMPLES / (2 * dim)
    assert moment == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("dim", [2, 3])
def test_sph_laplacian_of_a_quadratic_field(dim):
    # On a fine lattice the viscosity sum recovers ∇²(|x|²) = 2 dim: the constant is used correctly.
    dx = H / 8
    offsets = np.arange(-8, 9) * dx
    grid = np.stack(np.meshgrid(*[offsets] * dim, indexing="ij"), -1).reshape(-1, dim)
    r = np.linalg.norm(grid, axis=1)
    n = len(r)
    lap_w = probe(dim, n).eval_radial(r)[:, 3]
    field_values = (grid**2).sum(1)  # v(x) = |x|², v(0) = 0
    estimate = np.sum(dx**dim * field_values * lap_w)
    assert estimate == pytest.approx(2 * dim, rel=0.02)

"""Scale-dependent defaults and the stability bound of each solver: one source for each formula.

A scene's scales come from its spacing, gravity and the height its fluid can fall:
    v_ref = √(2 |g| H)  with H the height of the highest fluid above the container floor
            (or the fastest initial block speed, if larger);
    c     = 10 v_ref    a sound speed ten times the largest free-fall speed, so that the density
                        varies by about (v/c)² = 1 %  (weakly compressible SPH).
From them, when the config leaves them out:
    h  = 2 Δx,   k = c²  (p = k(ρ − ρ0) has sound speed √k),
    μ  = ρ0 · α h c / (2(dim + 2)), α = 0.05: Monaghan's artificial viscosity α written as a
         physical one; it damps the particle noise of weakly compressible SPH and scales with h and c,
         so the same scene built 5 cm or 5 m tall behaves the same in dimensionless time,
    dt = 0.4 × the stability bound below.

The muller03 stability bound is the CFL condition for sound, dt ≤ h / (√k + v_ref), and the viscous
diffusion limit dt ≤ 0.125 h² ρ0 / μ. Measured here: the 2D dam break (h = 2Δx) stays stable at
1.09 h/c and diverges at 1.27 h/c, so the bound is a real edge with little margin beyond it.
"""
import math

ARTIFICIAL_VISCOSITY_ALPHA = 0.05
SOUND_SPEED_FACTOR = 10.0
DT_SAFETY = 0.4
H_OVER_SPACING = 2.0
# With no gravity and no initial motion there is no speed scale: assume the fluid may fall its own size.
FALLBACK_GRAVITY = 9.81


def round_sig(x: float, digits: int = 4) -> float:
    """Derived values are rounded so that the resolved config shows exactly what runs."""
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def reference_speed(config: dict) -> float:
    """v_ref: the largest speed the scene's fluid can reach by falling (or starts with)."""
    sim, dom = config["simulation"], config["domain"]
    g = list(sim["gravity"])
    g_norm = math.sqrt(sum(a * a for a in g))
    blocks = config["block"]
    if g_norm > 0:
        up = [-a / g_norm for a in g]
        floor = min(_dot(corner, up) for corner in _corners(dom["lower"], dom["upper"]))
        top = max(_dot(corner, up) for b in blocks for corner in _corners(b["lower"], b["upper"]))
        v_fall = math.sqrt(2.0 * g_norm * max(top - floor, 0.0))
    else:
        size = max(max(hi - lo for lo, hi in zip(b["lower"], b["upper"])) for b in blocks)
        v_fall = math.sqrt(2.0 * FALLBACK_GRAVITY * size)
    v_blocks = max(math.sqrt(sum(a * a for a in b["velocity"])) for b in blocks)
    return max(v_fall, v_blocks, 1e-6)


def derive_smoothing_radius(spacing: float) -> float:
    return round_sig(H_OVER_SPACING * spacing)


def derive_muller03(config: dict, missing: set) -> None:
    """Fill the keys in `missing` (those the config left out) for the muller03 solver."""
    fluid, sim = config["fluid"], config["simulation"]
    dim = sim["dim"]
    h = fluid["smoothing_radius"]
    c = SOUND_SPEED_FACTOR * reference_speed(config)
    if "fluid.stiffness" in missing:
        fluid["stiffness"] = round_sig(c * c)
    if "fluid.viscosity" in missing:
        mu = fluid["rest_density"] * ARTIFICIAL_VISCOSITY_ALPHA * h * c / (2 * (dim + 2))
        fluid["viscosity"] = round_sig(mu)
    if "simulation.dt" in missing:
        sim["dt"] = round_sig(DT_SAFETY * muller03_stability_bound(config)[0], 3)


def muller03_stability_bound(config: dict) -> tuple[float, str]:
    """The largest stable time step, and how it was estimated (for the error message)."""
    fluid = config["fluid"]
    h = fluid["smoothing_radius"]
    c = math.sqrt(fluid["stiffness"])
    v = reference_speed(config)
    cfl = h / (c + v)
    how = f"h/(√k + v_ref) = {h:.4g}/({c:.4g} + {v:.4g}), the CFL limit for the sound speed √k"
    if fluid["viscosity"] > 0:
        visc = 0.125 * h * h * fluid["rest_density"] / fluid["viscosity"]
        if visc < cfl:
            return visc, f"0.125 h² ρ0/μ = {visc:.4g}, the viscous diffusion limit"
    return cfl, how


# The mouse force (forcing.py) scales with the scene like everything else: a reach proportional to the
# container, an acceleration proportional to gravity, and a damping rate that lets the grabbed fluid
# follow the cursor at up to v_ref (terminal relative speed = strength / damping).
INTERACTION_RADIUS_FRACTION = 0.08
INTERACTION_STRENGTH_OVER_G = 5.0


def derive_interaction(config: dict, missing: set) -> None:
    """Fill the `interaction.*` keys the config left out (any solver)."""
    inter, sim, dom = config["interaction"], config["simulation"], config["domain"]
    if "interaction.radius" in missing:
        diagonal = math.dist(dom["lower"], dom["upper"])
        inter["radius"] = round_sig(INTERACTION_RADIUS_FRACTION * diagonal, 3)
    if "interaction.strength" in missing:
        g = math.sqrt(sum(a * a for a in sim["gravity"])) or FALLBACK_GRAVITY
        inter["strength"] = round_sig(INTERACTION_STRENGTH_OVER_G * g, 3)
    if "interaction.damping" in missing:
        inter["damping"] = round_sig(inter["strength"] / reference_speed(config), 3)


# Per solver: the function that fills its scale-dependent defaults, and its stability bound.
DERIVE = {"muller03": derive_muller03}
STABILITY_BOUND = {"muller03": muller03_stability_bound}


def _dot(a, b) -> float:
    return sum(x * y for x, y in zip(a, b))


def _corners(lower, upper):
    dim = len(lower)
    for mask in range(1 << dim):
        yield [upper[a] if mask >> a & 1 else lower[a] for a in range(dim)]

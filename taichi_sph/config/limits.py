"""One validation of numbers, shared by every command that takes them (check, run, batch, validate,
view, replays): finite; representable and meaningful in the 32-bit fields at the scene's scale; and
bounded work (steps, frames, particles, memory, file sizes). `check` ok therefore means `run` starts.

config.resolve calls `check_scene` on every resolved scene; the command line's numeric flags and
replayed values go through `check_flag` and `f32_number`.
"""
from __future__ import annotations

import math
import os

from ..errors import UserError
from ..geometry import lattice_counts
from .scales import reference_speed

F32_MAX = 3.4028234663852886e38
F32_TINY = 1.1754943508222875e-38  # the smallest normal f32: below it, values lose their precision
F32_EPS = 2.0 ** -23  # the relative spacing of f32 values
# Sums over neighbours, squares of speeds and products of scales must stay finite in f32: the scales
# of a scene are kept this far inside the f32 range.
SCALE_LIMIT = 1e30
MAX_STEPS = 10**10  # more could not finish in any sensible time (about a year at 300 steps/s)
MAX_FRAMES = 10**8
MAX_CONFIG_BYTES = 4 * 2**20  # a scene or sweep file; real ones are a few kB
MAX_RUNS = 100_000  # runs in one sweep: each is a process and a folder
MAX_PARTICLES = 2**31 - 1  # Taichi indexes fields with 32-bit integers
# Positions are f32: the spacing must be a hundred f32 steps at the largest coordinate, or neighbours
# cannot be told apart, nor a step's motion resolved.
MIN_SPACING_RESOLUTION = 1e2 * F32_EPS
MAX_SUPPORT = 10  # the kernel's support h in spacings (2 by default; SPH uses about 1.2 to 4)
# Rough device memory per particle (fields of the core, a solver and the grid) and per grid cell,
# used to refuse scenes that cannot fit before Taichi fails to allocate them.
BYTES_PER_PARTICLE = 400
BYTES_PER_CELL = 8


def is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def finite(value) -> bool:
    """math.isfinite, for integers of any size too (one too large for a double is not finite)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def f32_number(value) -> bool:
    """A finite number that a 32-bit float holds (0, or a normal magnitude up to F32_MAX)."""
    if not is_number(value):
        return False
    try:
        value = float(value)
    except OverflowError:  # an integer too large for even a double
        return False
    return math.isfinite(value) and (value == 0 or F32_TINY <= abs(value) <= F32_MAX)


F32_RANGE = "within the 32-bit float range (0 or 1.2e-38 ≤ |x| ≤ 3.4e38)"
F32_TEXT = f"a finite number {F32_RANGE}"


def check_flag(value, flag: str, lo=None, hi=None, what: str = "a number"):
    """A numeric command-line flag: finite and within [lo, hi] (a bound of None is open)."""
    if value is None:
        return value
    ok = is_number(value) and finite(value) and (lo is None or value >= lo) and \
        (hi is None or value <= hi)
    if not ok:
        bounds = " and ".join(t for t in ((f"≥ {lo}" if lo is not None else ""),
                                          (f"≤ {hi}" if hi is not None else "")) if t)
        raise UserError(f"expected {what} {bounds}, got {value}".replace("  ", " "), source=flag)
    return value


def read_limited(path: str, limit: int = MAX_CONFIG_BYTES) -> bytes:
    """A file's bytes, refusing one larger than `limit` (without reading past it: /dev/zero ends)."""
    with open(path, "rb") as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UserError(f"is larger than {limit // 2**20} MiB: expected a file of taichi-sph's (a scene or a "
                        f"sweep is a few kB)", source=path)
    return data


# --- a resolved scene -----------------------------------------------------------------------------
def check_scene(values: dict, source: str, derived=frozenset()) -> None:
    """Everything about a resolved scene's numbers that its keys one by one cannot say. `derived`: the
    keys whose values were derived (an error names the key the user can change)."""
    for key, value in _numbers(values):
        if is_number(value) and not isinstance(value, int) and not f32_number(value):
            raise UserError(f"expected {F32_TEXT}, got {value!r} (derived from the scene)", source=source,
                            key=key)
    check_memory(values, source, derived)
    _check_resolution(values, source)
    _check_scales(values, source)
    _check_work(values, source)


def _numbers(values: dict):
    """(key as --set names it, value) for every number and vector component of the scene."""
    for section, table in values.items():
        tables = table if isinstance(table, list) else [table]
        for i, t in enumerate(tables):
            prefix = f"{section}.{i}." if isinstance(table, list) else f"{section}."
            for name, value in t.items():
                for v in value if isinstance(value, list) else [value]:
                    yield prefix + name, v


def _check_resolution(values: dict, source: str) -> None:
    dom, spacing = values["domain"], values["fluid"]["spacing"]
    reach = max(abs(c) for c in dom["lower"] + dom["upper"])
    if spacing < MIN_SPACING_RESOLUTION * reach:
        raise UserError(f"{spacing:g} m is too fine for 32-bit positions at coordinates up to {reach:g} m "
                        f"(they resolve about {F32_EPS * reach:.3g} m there): expected a spacing of at "
                        f"least {MIN_SPACING_RESOLUTION * reach:.3g} m, or a domain nearer the origin",
                        source=source, key="fluid.spacing")
    h = values["fluid"]["smoothing_radius"]
    if h > MAX_SUPPORT * spacing:
        raise UserError(f"{h:g} m is {h / spacing:.3g} spacings: expected at most {MAX_SUPPORT} × fluid.spacing "
                        f"(a kernel that wide holds no meaning at this resolution, and its lattice sums "
                        f"and neighbour lists grow without bound)", source=source, key="fluid.smoothing_radius")
    mass = values["fluid"]["rest_density"] * spacing ** len(dom["lower"])
    if mass < 1e6 * F32_TINY or h ** len(dom["lower"]) < 1e6 * F32_TINY:
        raise UserError(f"a particle of {mass:.3g} kg (ρ0 · Δx^dim) with a support of h = {h:.3g} m is too "
                        f"small for 32-bit fields: expected a larger spacing or rest density",
                        source=source, key="fluid.spacing")


def _check_scales(values: dict, source: str) -> None:
    """The products the solvers form (pressure, kinetic energy, accelerations) must stay finite in f32."""
    fluid = values["fluid"]
    rho0 = fluid["rest_density"]
    speeds = [(f"block.{i}.velocity", math.hypot(*b["velocity"])) for i, b in enumerate(values["block"])]
    speeds += [(f"emitter.{i}.speed", e["speed"]) for i, e in enumerate(values["emitter"])]
    speeds.append(("simulation.gravity", reference_speed(values)))
    # A solver may have no stiffness or viscosity of its own (pbf): then there is no such scale.
    scales = [("fluid.stiffness", fluid.get("stiffness", 0.0) * rho0, "the pressure scale k ρ0"),
              ("fluid.viscosity", fluid.get("viscosity", 0.0) / max(fluid["smoothing_radius"], F32_TINY) ** 2,
               "the viscous scale μ / h²")]
    scales += [(key, rho0 * v * v, "the kinetic scale ρ0 v²") for key, v in speeds]
    for key, scale, what in scales:
        if not math.isfinite(scale) or scale > SCALE_LIMIT:
            raise UserError(f"{what} is {scale:.3g}: expected a scene whose scales stay within 32-bit "
                            f"floats (below {SCALE_LIMIT:.0e})", source=source, key=key)


def _check_work(values: dict, source: str) -> None:
    sim = values["simulation"]
    if sim["steps"] > MAX_STEPS:
        raise UserError(f"{sim['steps']:,} steps of {sim['dt']:.3g} s: expected at most {MAX_STEPS:.0e} (the "
                        f"run could not finish in any sensible time); shorten simulation.duration or "
                        f"raise simulation.dt", source=source, key="simulation.steps")
    frames = sim["duration"] * values["render"]["fps"]
    if frames > MAX_FRAMES:
        raise UserError(f"{frames:.3g} output frames ({sim['duration']:g} s at {values['render']['fps']:g} "
                        f"fps): expected at most {MAX_FRAMES:.0e}", source=source, key="render.fps")


def particle_count(values: dict) -> int:
    """Every particle that can exist: the blocks' lattices and every emitter's reserved slots."""
    spacing = values["fluid"]["spacing"]
    total = sum(math.prod(lattice_counts(b["lower"], b["upper"], spacing)) for b in values["block"])
    return total + sum(e.get("capacity") or 0 for e in values["emitter"])


def check_memory(values: dict, source: str, derived=frozenset()) -> None:
    """Refuse a scene whose particles (emitters' included) or grid cannot fit, before Taichi tries."""
    total = particle_count(values)
    key = "fluid.spacing"
    capacities = [e.get("capacity") or 0 for e in values["emitter"]]
    if capacities and 2 * max(capacities) > total:  # mostly an emitter's: name the key that sized it
        i = capacities.index(max(capacities))
        key = f"emitter.{i}.rate" if f"emitter.{i}.capacity" in derived else f"emitter.{i}.capacity"
    if total > MAX_PARTICLES:
        raise UserError(f"{total:,} particles (emitters' slots included): expected fewer than 2^31 (Taichi "
                        f"indexes fields with 32-bit integers); use a larger spacing or a smaller "
                        f"emitter", source=source, key=key)
    dom = values["domain"]
    h = values["fluid"]["smoothing_radius"]
    cells = math.prod(max(1, math.ceil((hi - lo) / h)) for lo, hi in zip(dom["lower"], dom["upper"]))
    need = total * BYTES_PER_PARTICLE + cells * BYTES_PER_CELL
    avail = _memory_bytes()
    if avail and need > 0.8 * avail:
        raise UserError(f"{total:,} particles and {cells:,} grid cells need about {need / 2**30:.1f} GiB, "
                        f"more than this machine's {avail / 2**30:.1f} GiB: expected a larger spacing, "
                        f"a smaller domain or smaller emitters", source=source, key=key)


def _memory_bytes() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover (not POSIX)
        return 0

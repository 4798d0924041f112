"""Every config key, declared once: type, default, unit, allowed range, one line of help.

This table drives TOML validation and `--set` (config/__init__.py), `taichi-sph check`, the reference
in docs/config.md (`python -m taichi_sph.config --write` regenerates it; a test fails when it is
stale), the sliders of the live window and the Python API's `sim.set` (`live` keys: those that may
change while a scene runs, in the scenes whose solver reads them).

A default of DERIVED is computed from the scene when a config leaves the key out (config/scales.py,
and each solver's solvers/<name>_spec.py). A callable default is a function of the dimension
(vectors whose length is `simulation.dim`). Which solver reads which key is the solvers' to say
(SolverSpec.reads; `readers`, `unread` here).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

DERIVED = "derived"


@dataclass(frozen=True)
class Param:
    key: str  # "section.name"; for arrays of tables, "block.name"
    kind: str  # "int" | "float" | "bool" | "choice" | "vector" | "string"
    default: object
    help: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo itself is not allowed
    hi_open: bool = False
    choices: tuple = ()
    length: int | str | None = None  # for vectors: a number or "dim"
    live: bool = False  # may change while a scene runs (a slider in the window)
    slider: tuple | None = None  # (lo, hi) for the window; None: a tenth to ten times the value
    required: bool = False

    @property
    def section(self) -> str:
        return self.key.split(".", 1)[0]

    @property
    def name(self) -> str:
        return self.key.split(".", 1)[1]

    def default_for(self, dim: int):
        return self.default(dim) if callable(self.default) else self.default

    def expectation(self) -> str:
        """What a valid value looks like, in words (for errors and docs/config.md)."""
        if self.kind == "choice":
            return "one of " + ", ".join(format_value(c, prose=True) for c in self.choices)
        noun = {
            "int": "an integer",
            "float": "a number",
            "bool": "true or false",
            "string": "a string",
            "vector": "a list of numbers",
        }[self.kind]
        if self.kind == "vector":
            noun = f"a list of {'`simulation.dim`' if self.length == 'dim' else self.length} numbers"
        bounds = self.range_text()
        return f"{noun} {bounds}".strip()

    def range_text(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append((">" if self.lo_open else "≥") + " " + format_value(self.lo, prose=True))
        if self.hi is not None:
            parts.append(("<" if self.hi_open else "≤") + " " + format_value(self.hi, prose=True))
        return " and ".join(parts)


def format_value(value, prose: bool = False) -> str:
    """A value as TOML writes it: `check`'s dump, `batch`'s `--set`, the `got ...` of an error.
    `prose`: a whole float without its `.0`, for text (what an error expects, docs/config.md)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float) and prose and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v, prose) for v in value) + "]"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, int) and value.bit_length() > 128:  # no key holds one; repr may even refuse
        return f"an integer of {int(value.bit_length() * 0.30103) + 1} digits"
    return repr(value)


def _zeros(dim: int) -> list:
    return [0.0] * dim


def _gravity(dim: int) -> list:
    return [0.0, -9.81] if dim == 2 else [0.0, -9.81, 0.0]


def _ones(dim: int) -> list:
    return [1.0] * dim


ARCHS = ("cpu", "gpu", "cuda", "vulkan", "metal")
# The registry of solvers, by `simulation.solver`. A solver N is solvers/N.py (its Taichi code) and
# solvers/N_spec.py (its SolverSpec, which solvers.spec(N) finds); its own keys, if any, are a section [N].
SOLVER_NAMES = ("muller03", "pbf", "dfsph", "flip")
BOUNDARY_METHODS = ("reflect", "particles")
OBSTACLE_SHAPES = ("box", "sphere")
COLOR_FIELDS = ("speed", "density", "pressure", "none")
RENDERERS = ("auto", "ggui", "software")
STYLES = ("particles", "surface")
FAULTS = ("none", "nan", "outside")

P = Param
PARAMS: list[Param] = [
    # --- simulation -------------------------------------------------------------------------
    P("simulation.dim", "choice", 2, "spatial dimension", choices=(2, 3)),
    P("simulation.solver", "choice", "muller03",
      "the fluid solver: an SPH method (muller03, pbf, dfsph) or flip's particles on a pressure grid",
      choices=SOLVER_NAMES),
    P("simulation.dt", "float", DERIVED,
      "time step (`dfsph`: the longest; its CFL condition picks each); derived: muller03 0.4 of the "
      "stability bound, pbf and dfsph a whole number of steps per 1/60 s, flip the time to cross 2 "
      "cells (h) at the largest free-fall speed (solvers/<name>_spec.py)", "s",
      lo=0.0, lo_open=True, live=True),
    P("simulation.duration", "float", 2.0, "simulated time that `run` covers", "s",
      lo=0.0, lo_open=True),
    P("simulation.steps", "int", DERIVED, "time steps that `run` takes; derived: duration / dt",
      lo=1),
    P("simulation.gravity", "vector", _gravity, "gravitational acceleration", "m/s²",
      length="dim", live=True, slider=(-20.0, 20.0)),
    P("simulation.arch", "choice", "cpu", "Taichi backend", choices=ARCHS),
    # --- fluid ------------------------------------------------------------------------------
    P("fluid.spacing", "float", 0.02, "initial particle spacing Δx", "m", lo=0.0, lo_open=True),
    P("fluid.smoothing_radius", "float", DERIVED, "kernel support radius h; derived: 2 Δx", "m",
      lo=0.0, lo_open=True),
    P("fluid.rest_density", "float", 1000.0, "rest density ρ0", "kg/m³", lo=0.0, lo_open=True),
    P("fluid.stiffness", "float", DERIVED,
      "k in p = k(ρ − ρ0); derived: c² for a sound speed c = 10 × the largest free-fall speed",
      "m²/s²", lo=0.0, lo_open=True, live=True),
    P("fluid.viscosity", "float", DERIVED,
      "dynamic viscosity μ; derived: `muller03` an artificial viscosity μ = ρ0 · 0.05 h c / (2(dim+2)) "
      "(it vanishes ∝ h), `dfsph` water's 1e-3 (its stabilising part is `dfsph.artificial_viscosity`)",
      "Pa·s", lo=0.0, live=True),
    P("fluid.clamp_pressure", "bool", True,
      "clamp negative pressure to zero (avoids the tensile instability at free surfaces)"),
    # --- domain -----------------------------------------------------------------------------
    P("domain.lower", "vector", _zeros, "lower corner of the container box", "m", length="dim"),
    P("domain.upper", "vector", _ones, "upper corner of the container box", "m", length="dim"),
    # --- boundary ---------------------------------------------------------------------------
    P("boundary.method", "choice", "reflect",
      "how walls and obstacles act: `reflect` puts particles back and reflects them; `particles` "
      "samples them with boundary particles (Akinci et al. 2012) that the fluid feels as fluid at rest",
      choices=BOUNDARY_METHODS),
    P("boundary.restitution", "float", 0.3,
      "`reflect`: the fraction of normal velocity kept on a bounce", lo=0.0, hi=1.0, live=True,
      slider=(0.0, 1.0)),
    P("boundary.friction", "float", 0.0,
      "`particles`: wall friction, the fraction of the fluid's viscosity (`pbf`: XSPH) the walls apply, "
      "against the no-slip wall velocity of Adami et al. 2012: 0 slips freely, 1 is a no-slip wall",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 1.0)),
    # --- pbf: Position Based Fluids (Macklin & Müller 2013) ---------------------------------------
    P("pbf.iterations", "int", DERIVED, "density-constraint iterations per step; derived: 4 in 2D, 5 in 3D",
      lo=1, hi=1000, live=True, slider=(1, 20)),
    P("pbf.relaxation", "float", 0.01,
      "ε in λ = −C/(Σ|∇C|² + ε), as a fraction of Σ|∇C|² in the rest lattice: softens the constraint "
      "of a particle with few neighbours", lo=0.0, lo_open=True, live=True, slider=(0.001, 1.0)),
    P("pbf.cohesion", "float", 0.3,
      "how much of a density deficit the constraint corrects (compression is corrected in full): 1 is "
      "the paper's two-sided constraint (surface tension), 0 one-sided (a quiet surface, spray)",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 1.0)),
    P("pbf.scorr_k", "float", 0.1,
      "k of the artificial pressure s_corr = −k (W(r)/W(Δq))^n, as the compression it stands for",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 0.5)),
    P("pbf.scorr_n", "int", 4, "n of the artificial pressure", lo=1, hi=8),
    P("pbf.scorr_dq", "float", 0.2, "Δq of the artificial pressure, as a fraction of h", lo=0.0,
      lo_open=True, hi=1.0, hi_open=True),
    P("pbf.vorticity", "float", DERIVED,
      "vorticity confinement ε (acceleration ε N × ω); derived: 0.02 v_ref, v_ref the largest "
      "free-fall speed", "m/s", lo=0.0, live=True),
    P("pbf.xsph", "float", 0.01, "XSPH viscosity c: v_i += c Σ_j V_j (v_j − v_i) W_ij each step",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 0.2)),
    # --- dfsph: Divergence-Free SPH (Bender & Koschier 2015, 2017) -------------------------------
    P("dfsph.density_tolerance", "float", 0.001,
      "the density solve stops when the mean predicted compression (ρ − ρ0)/ρ0 is below this",
      lo=0.0, lo_open=True, hi=1.0, live=True, slider=(0.0001, 0.01)),
    P("dfsph.divergence_tolerance", "float", 0.001,
      "the divergence solve stops when the mean dt · (Dρ/Dt)/ρ0 is below this", lo=0.0, lo_open=True,
      hi=1.0, live=True, slider=(0.0001, 0.01)),
    P("dfsph.max_iterations", "int", 100, "most iterations of each solve per step", lo=1, hi=10000,
      live=True, slider=(1, 200)),
    P("dfsph.artificial_viscosity", "float", 0.05,
      "Monaghan's α of the stabilising viscosity added to `fluid.viscosity`: ν = α h c / (2(dim+2)), "
      "c = 10 × the largest free-fall speed, so its effect vanishes ∝ h", lo=0.0, live=True,
      slider=(0.0, 0.2)),
    P("dfsph.cfl", "float", 0.4,
      "CFL number: each step is as long as lets no particle move more than cfl · Δx (capped by "
      "simulation.dt)", lo=0.0, lo_open=True, hi=2.0, live=True, slider=(0.05, 1.0)),
    # --- flip: FLIP/PIC on a staggered grid with a pressure projection (Zhu & Bridson 2005) ---------
    P("flip.transfer", "choice", "apic",
      "particle–grid transfer: `apic` (affine particle-in-cell, Jiang et al. 2015: keeps rotation, "
      "adds no noise) or `flip` (FLIP blended with PIC by flip_ratio)", choices=("apic", "flip")),
    P("flip.flip_ratio", "float", 0.9,
      "`transfer = \"flip\"`: share of FLIP in the grid-to-particle transfer (the rest is PIC, which "
      "damps noise and detail)",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 1.0)),
    P("flip.pressure_iterations", "int", 32,
      "red-black Gauss–Seidel sweeps of the pressure solve per step (warm-started from the last step)",
      lo=1, hi=10000, live=True, slider=(8, 200)),
    P("flip.drift", "float", 0.3,
      "drift compensation: the fraction of a cell's compression (its particles' mean SPH compression) "
      "moved apart per step, by a displacement that is not kept as velocity (over 0.5 it overshoots)",
      lo=0.0, hi=1.0, live=True, slider=(0.0, 0.6)),
    P("flip.separation", "float", 1.0,
      "the part of the overlap of particles closer than their rest spacing that the separation "
      "removes each step: it keeps particles evenly spread within cells", lo=0.0, hi=1.0, live=True,
      slider=(0.0, 1.0)),
    # --- [[block]] --------------------------------------------------------------------------
    P("block.lower", "vector", None, "lower corner of a box of fluid", "m", length="dim",
      required=True),
    P("block.upper", "vector", None, "upper corner of a box of fluid", "m", length="dim",
      required=True),
    P("block.velocity", "vector", _zeros, "initial velocity of the box's particles", "m/s",
      length="dim"),
    # --- [[obstacle]] -----------------------------------------------------------------------
    P("obstacle.shape", "choice", None, "a static solid: `box` or `sphere` (a circle in 2D)",
      choices=OBSTACLE_SHAPES, required=True),
    P("obstacle.lower", "vector", None, "`box`: lower corner", "m", length="dim"),
    P("obstacle.upper", "vector", None, "`box`: upper corner", "m", length="dim"),
    P("obstacle.center", "vector", None, "`sphere`: centre", "m", length="dim"),
    P("obstacle.radius", "float", None, "`sphere`: radius", "m", lo=0.0, lo_open=True),
    # --- [[emitter]] ------------------------------------------------------------------------
    P("emitter.position", "vector", None, "centre of the nozzle", "m", length="dim", required=True),
    P("emitter.direction", "vector", None, "direction of the jet (normalised when the scene is built)",
      length="dim", required=True),
    P("emitter.speed", "float", None, "speed of the emitted fluid", "m/s", lo=0.0, lo_open=True,
      required=True),
    P("emitter.size", "float", None, "nozzle width (2D) or diameter (3D)", "m", lo=0.0, lo_open=True,
      required=True),
    P("emitter.rate", "float", DERIVED,
      "particles emitted per second; derived: a continuous jet, speed × (particles across the nozzle) "
      "/ Δx", "1/s", lo=0.0, lo_open=True),
    P("emitter.start", "float", 0.0, "when the emitter starts", "s", lo=0.0),
    P("emitter.stop", "float", DERIVED, "when it stops; derived: simulation.duration", "s", lo=0.0),
    P("emitter.capacity", "int", DERIVED,
      "most particles it adds (slots reserved when the scene is built); derived: rate × (stop − start)",
      lo=1),
    P("emitter.enabled", "bool", True, "emits from the start (a window can switch it)"),
    # --- render -----------------------------------------------------------------------------
    P("render.width", "int", 1280, "frame width", "px", lo=16, hi=8192),
    P("render.height", "int", 720, "frame height", "px", lo=16, hi=8192),
    P("render.fps", "float", 30.0, "output frames per simulated second", "1/s", lo=0.0,
      lo_open=True, hi=1000.0),
    P("render.color_by", "choice", "speed", "what the particle colour shows", choices=COLOR_FIELDS),
    P("render.color_max", "float", 0.0,
      "the top of the colour scale, in the unit of `color_by` (density: |ρ − ρ0|); 0: automatic, "
      "following the data", lo=0.0),
    P("render.renderer", "choice", "auto",
      "`ggui` (Vulkan), `software` (Taichi kernels, no Vulkan needed), or `auto`: the faster of the "
      "two, timed on the first frames, where Vulkan works, else software", choices=RENDERERS),
    P("render.style", "choice", "particles",
      "`particles` (spheres, discs), or `surface`: the water's surface, smoothed from the particles "
      "(2D: a lit body of water with spray and foam; 3D: with reflection, absorption and foam); "
      "drawn by the software renderer, which `auto` uses then",
      choices=STYLES),
    P("render.particle_size", "float", 0.7,
      "drawn particle radius, in units of fluid.spacing (over ½, neighbours overlap: the fluid reads "
      "as one body, not a lattice of dots)", lo=0.05, hi=5.0),
    P("render.camera_azimuth", "float", -35.0, "3D: camera direction around the vertical axis",
      "°", lo=-360.0, hi=360.0),
    P("render.camera_elevation", "float", 22.0, "3D: camera height angle above the horizontal",
      "°", lo=-89.0, hi=89.0),
    P("render.camera_distance", "float", 1.0,
      "3D: camera distance, as a multiple of the one that frames the container", lo=0.1, hi=20.0),
    # --- output -----------------------------------------------------------------------------
    P("output.video", "bool", True, "write video.mp4"),
    P("output.frames", "bool", False, "write frames/frame_NNNNN.png"),
    P("output.states", "bool", False, "write states/frame_NNNNN.npz"),
    P("output.vtk", "bool", False, "write vtk/frame_NNNNN.vtp (VTK XML point clouds, for ParaView)"),
    P("output.ply", "bool", False, "write ply/frame_NNNNN.ply (binary PLY point clouds, for Blender)"),
    P("output.mesh", "bool", False,
      "3D: write meshes/frame_NNNNN.ply, the fluid's surface as a triangle mesh in metres (splashsurf's "
      "reconstruction, for Blender and ParaView), in the output worker while the steps go on"),
    P("output.mesh_iso_level", "float", 0.6,
      "the surface mesh's iso-level of the particles' normalised SPH colour field (splashsurf's "
      "`--surface-threshold`; at rest 1 inside, 0 outside)", lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    P("output.mesh_smoothing_length", "float", 2.0,
      "the surface mesh's SPH smoothing length, in particle radii r = (3/4π)^⅓ fluid.spacing (the "
      "sphere of the particle's volume; the kernel reaches 2 of these)", lo=0.5, hi=10.0),
    P("output.mesh_cube_size", "float", 1.0,
      "the surface mesh's marching-cubes cell, in particle radii (smaller: finer and slower)",
      lo=0.1, hi=4.0),
    P("output.mesh_smoothing_iterations", "int", 0,
      "passes of splashsurf's weighted Laplacian smoothing of the mesh (0: none; each shrinks the "
      "enclosed volume a little)", lo=0, hi=1000),
    # --- interaction (the mouse in the window; recorded with each input, so replays match) -------
    P("interaction.radius", "float", DERIVED,
      "reach of the mouse force; derived: 0.08 × the container's diagonal", "m", lo=0.0,
      lo_open=True, live=True),
    P("interaction.strength", "float", DERIVED,
      "peak acceleration of the mouse force; derived: 5 |g| (5 × 9.81 without gravity)", "m/s²",
      lo=0.0, live=True),
    P("interaction.damping", "float", DERIVED,
      "damping of the velocity relative to the cursor; derived: strength / v_ref, so that fluid "
      "follows the cursor at up to the free-fall speed", "1/s", lo=0.0, live=True),
    # --- debug ------------------------------------------------------------------------------
    P("debug.fault", "choice", "none",
      "testing hook: break the state on purpose (`nan`: a non-finite velocity; `outside`: a "
      "particle beyond the walls) to exercise the divergence path", choices=FAULTS),
    P("debug.fault_step", "int", 0, "the step from which `debug.fault` strikes (at the next "
      "output frame)", lo=0),
]

TABLE_ARRAYS = ("block", "obstacle", "emitter")  # [[block]] etc.: arrays of tables
SECTIONS = tuple(dict.fromkeys(p.section for p in PARAMS if p.section not in TABLE_ARRAYS))  # in table order
# Sections of one solver's own parameters: the resolved config shows only the running solver's.
SOLVER_SECTIONS = tuple(s for s in SECTIONS if s in SOLVER_NAMES)

BY_KEY: dict[str, Param] = {p.key: p for p in PARAMS}


def section_params(section: str) -> list[Param]:
    return [p for p in PARAMS if p.section == section]


@functools.cache
def readers(key: str) -> tuple[str, ...]:
    """The solvers that read `key`: a solver's own section is its own; a key some solver's
    SolverSpec.reads names is read by those that name it; any other key, by all."""
    from .. import solvers

    section = key.split(".", 1)[0]
    if section in SOLVER_SECTIONS:
        return (section,)
    named = tuple(name for name in SOLVER_NAMES if key in solvers.spec(name).reads)
    return named or SOLVER_NAMES


@functools.cache
def unread(solver: str) -> frozenset[str]:
    """The keys `solver` does not read: they take no value in its scenes (neither set nor derived)."""
    return frozenset(p.key for p in PARAMS if solver not in readers(p.key))


def markdown_table() -> str:
    """The config reference's table (docs/config.md), generated from PARAMS."""
    rows = ["| key | type | default | unit | allowed | meaning |", "| --- | --- | --- | --- | --- | --- |"]
    for p in PARAMS:
        key = f"`[[{p.section}]]` `{p.name}`" if p.section in TABLE_ARRAYS else f"`{p.key}`"
        if p.required:
            default = "required"
        elif p.default == DERIVED:
            default = "derived"
        elif p.default is None:
            default = ""
        elif callable(p.default):
            default = (f"`{format_value(p.default(2), prose=True)}` (2D), "
                       f"`{format_value(p.default(3), prose=True)}` (3D)")
        else:
            default = f"`{format_value(p.default, prose=True)}`"
        kind = p.kind if p.kind != "vector" else f"vector[{p.length}]"
        choices = ", ".join(format_value(c, prose=True) for c in p.choices)
        allowed = p.range_text() if p.kind != "choice" else choices
        notes = ["live"] if p.live else []
        who = readers(p.key)
        if p.section not in SOLVER_SECTIONS and who != SOLVER_NAMES:  # a solver's section is its own
            notes.append("read by " + ", ".join(f"`{name}`" for name in who))
        note = f" ({'; '.join(notes)})" if notes else ""
        text = p.help.replace("|", "\\|")  # a bare | would end the table cell
        rows.append(f"| {key} | {kind} | {default} | {p.unit} | {allowed} | {text}{note} |")
    return "\n".join(rows)


DOC = Path(__file__).resolve().parents[2] / "docs" / "config.md"
BEGIN, END = "<!-- params:begin -->\n", "<!-- params:end -->"


def with_current_table(text: str) -> str:
    """`text` (docs/config.md) with the table between its markers replaced by markdown_table()."""
    head, rest = text.split(BEGIN, 1)
    return head + BEGIN + markdown_table() + "\n" + END + rest.split(END, 1)[1]


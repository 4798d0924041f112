"""What the config knows of `pbf` (solvers/pbf.py): the keys it reads, its derived defaults and its
stability bound.

PBF projects positions instead of integrating stiff forces, so no sound speed bounds its step; what
does is the neighbour search, done once per step on predicted positions, and the Jacobi iterations:
a particle must not travel so far in a step that the constraints miss the neighbours it runs into,
and the compression a step's gravity adds grows as dt². PBF_CFL is the edge as a fraction of h/v_ref,
measured on the 2D dam break at 4 iterations (README, Solvers): stable at 0.59 h/v_ref (1/480 s),
diverging at 0.79 (1/360 s, before pbf.py limited λ). The derived step is DT_SAFETY of it, as for
muller03, snapped to 1/(60 n) s: there a tank at rest is compressed by less than 1% on average and 3%
at most, at ITERATIONS iterations a step. 3D takes one more: a 3D tank at rest (20³ particles, 0.4 m
deep, boundary particles, over its second second) reached 3.1% at 4 iterations and 2.1% at 5 (mean
0.5% and 0.3%), the 2D one (40 deep) 2.9% at 4. Vorticity confinement ε is derived as 0.02 v_ref.
"""
from ..config.scales import DT_SAFETY, advective_bound, frame_substep, reference_speed, round_sig
from .spec import SolverSpec

PBF_CFL = 0.6
VORTICITY_FACTOR = 0.02
ITERATIONS = {2: 4, 3: 5}  # the derived pbf.iterations per dimension (the docstring)


def stability_bound(config: dict) -> tuple[float, str]:
    return advective_bound(config, PBF_CFL, "where the 2D dam break diverges")


def reference_step(config: dict) -> float:
    """The step at which `pbf.scorr_k` means what it says: the derived one, before rounding."""
    return DT_SAFETY * stability_bound(config)[0]


def derive(config: dict, missing: set) -> None:
    sim, pbf = config["simulation"], config["pbf"]
    if "pbf.iterations" in missing:
        pbf["iterations"] = ITERATIONS[sim["dim"]]
    if "pbf.vorticity" in missing:
        pbf["vorticity"] = round_sig(VORTICITY_FACTOR * reference_speed(config))
    if "simulation.dt" in missing:
        sim["dt"] = frame_substep(reference_step(config))


SPEC = SolverSpec(name="pbf", cls="PBF", reads=("boundary.friction",), derive=derive,
                  stability_bound=stability_bound)

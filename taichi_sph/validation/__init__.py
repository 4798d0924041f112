"""`taichi-sph validate`: the dam break of Martin & Moyce (1952) and the hydrostatic tank, for every
solver and boundary method, as error tables, PNG plots and a Markdown report.

Everything runs in-process: a config dict resolved (config.resolve), a Scene advanced and
sampled. The solver and the boundary are only config keys (`simulation.solver`, `boundary.method`), so
a new solver is validated by naming it, or by default once it is in the registry (config/keys.py,
SOLVER_NAMES).
"""
import os
import sys

from ..errors import UserError
from ..io import files
from ..io.outdir import OutputDir
from ..config.limits import check_flag
from . import plots, report
from .suite import RESOLUTIONS, UNTIL_T, reference_run, run_case

NO_PLOTS = "matplotlib is not installed, so there are no plots (pip install -e '.[validate]')."
# What `validate` writes into its folder.
FILES = ("results.json", "report.md", "dam_break.png", "dam_break_convergence.png", "front_convergence.png",
         "hydrostatic.png")
MAX_RESOLUTION = 2000  # a/Δx: beyond it the 2D dam break alone holds millions of particles
MAX_UNTIL_T = 1000.0  # the tank has long settled and the front long reached the wall
QUICK_UNTIL_T = 3.8  # the error window T ≤ 3.3 and room for a fitted time shift of up to 0.5


def solver_names() -> list[str]:
    from ..config.keys import SOLVER_NAMES

    return list(SOLVER_NAMES)


def boundary_names() -> list[str]:
    from ..config.keys import BY_KEY

    return list(BY_KEY["boundary.method"].choices)


def _check(names, known, flag):
    for name in names:
        if name not in known:
            raise UserError(f"expected one of {', '.join(known)}, got {name!r}", source=flag)


def validate(out: str, solvers=None, boundaries=None, resolutions=RESOLUTIONS, until_T: float = UNTIL_T,
             command: str = "taichi-sph validate", arch: str = "cpu", log=print,
             pairs=None, overwrite: bool = False) -> tuple[list, list]:
    """Run every (solver, boundary) case (or just `pairs` of them) and write report.md, results.json
    and the plots to `out`. Returns the cases run and a line for each that the config refused."""
    solvers = solvers or solver_names()
    boundaries = boundaries or boundary_names()
    _check(solvers, solver_names(), "--solver")
    _check(boundaries, boundary_names(), "--boundary")
    for n in resolutions:
        check_flag(n, "--resolution", lo=4, hi=MAX_RESOLUTION, what="a resolution a/Δx")
    check_flag(until_T, "--until", lo=1e-3, hi=MAX_UNTIL_T, what="a dimensionless time T")
    # Owned and locked before minutes of simulation, not after (outdir.py).
    with OutputDir(out, FILES, overwrite=overwrite):
        return _validate(out, solvers, boundaries, resolutions, until_T, command, arch, log, pairs)


def _validate(out, solvers, boundaries, resolutions, until_T, command, arch, log, pairs):
    from .. import runtime

    runtime.init(arch)  # after the checks: bad flags get their one error line and nothing else
    cases, not_run = [], []
    for solver, boundary in pairs or [(s, b) for s in solvers for b in boundaries]:
        log(f"{solver} ({boundary}):")
        try:
            cases.append(run_case(solver, boundary, resolutions, until_T, log=log))
        except UserError as e:  # a combination that the config refuses: report it, run the rest
            not_run.append(f"{solver} ({boundary}): {e}")
            log(f"  not run: {e}")
    if cases:
        write(cases, out, command, log, not_run, reference_run(resolutions, log))
    return cases, not_run


def write(cases, out: str, command: str, log=print, not_run=(), reference=None) -> list[str]:
    """report.md, results.json and (with matplotlib) the plots; prints the tables. Returns the plots.
    `reference`: the converged front (suite.reference_run), or None."""
    names, notes = [], [f"Not run: {text}" for text in not_run]
    if plots.available():
        names = plots.write_all(cases, out, reference)
    else:
        notes.append(NO_PLOTS)
        log(f"note: {NO_PLOTS}")
    note = "\n\n".join(notes)
    files.write_text(os.path.join(out, "results.json"), report.results_json(cases, reference))
    files.write_text(os.path.join(out, "report.md"), report.markdown(cases, command, names, note, reference))
    log("")
    for table in (report.front_table(cases), report.convergence_table(cases, reference),
                  report.scale_table(cases), report.tank_table(cases)):
        log(table + "\n")
    for line in report.verdicts(cases, reference):
        log(line)
    log(f"wrote {os.path.join(out, 'report.md')}" + (f" and {len(names)} plots" if names else ""))
    return names


def main(args) -> int:
    """The command: flags from cli.py. Exit 2 when the config refused a case, 3 when a run diverged;
    the other cases are still run and written."""
    resolutions = args.resolution or ([20] if args.quick else list(RESOLUTIONS))
    until_T = args.until if args.until is not None else QUICK_UNTIL_T if args.quick else UNTIL_T
    command = "taichi-sph " + " ".join(sys.argv[1:] if sys.argv[1:2] == ["validate"] else ["validate"])
    cases, not_run = validate(args.out, args.solver, args.boundary, resolutions, until_T, command=command,
                              arch=args.arch or "cpu", overwrite=args.overwrite)
    diverged = [d for c in cases for d in c.diverged]
    for text in not_run + diverged:
        print(f"error: {text}", file=sys.stderr)
    return 2 if not_run else 3 if diverged else 0

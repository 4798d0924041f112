"""The plots, with matplotlib (the optional `validate` extra: pip install -e '.[validate]')."""
import functools
import os

import numpy as np

from ..io.outdir import claim
from . import experiment, metrics

EXPERIMENT_MARKERS = {1.125: "o", 2.25: "s"}
WALL_RANGE = (0.7, 1.3)  # p/(ρ0 g d) at the walls: muller03's 2.3 (its κ) is named, not drawn


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def _experiment(ax, legend: bool = True):
    data = experiment.martin_moyce_front()
    for width, T, Z in data.series():
        ax.plot(T, Z, EXPERIMENT_MARKERS.get(width, "^"), mfc="none", color="k",
                label=f"Martin & Moyce 1952, a = {width:g} in" if legend else None)
    ax.axvline(metrics.FRONT_T_MAX, color="0.7", lw=0.8, ls=":")


def dam_break(cases, path: str):
    """Z(T) beside the experiment and H(τ), each case at its finest resolution."""
    plt = _pyplot()
    fig, (front, column) = plt.subplots(1, 2, figsize=(11, 4.2))
    _experiment(front)
    for c in cases:
        run, errors = c.fronts[-1]
        extra = f", mean |ΔZ| = {errors.mean_abs_dz:.3f}" if errors else ""
        front.plot(run.T, run.Z, label=run.label + extra)
        column.plot(run.tau, run.H, label=run.label)
    front.set(xlabel="T = t √(2g/a)", ylabel="Z = x/a (surge front)", xlim=(0, None), ylim=(0, None),
              title="surge front")
    column.set(xlabel="τ = t √(g/a)", ylabel="H = y/a (column at the back wall)", xlim=(0, None),
               ylim=(0, 2.1), title="residual column (no data in the reference)")
    front.legend(fontsize=8)
    column.legend(fontsize=8)
    _save(fig, path)


def convergence(cases, path: str):
    """Per case, Z(T) at every resolution, and the coarsest again at a = 1 m (scale independence);
    below it H(τ) at every resolution. Four cases to a row."""
    plt = _pyplot()
    ncols = min(4, len(cases))
    nrows = -(-len(cases) // ncols)
    fig, axes = plt.subplots(2 * nrows, ncols, figsize=(4.6 * ncols, 3.5 * 2 * nrows), squeeze=False)
    for k in range(nrows * ncols):
        front, column = axes[2 * (k // ncols), k % ncols], axes[2 * (k // ncols) + 1, k % ncols]
        if k >= len(cases):
            front.axis("off")
            column.axis("off")
            continue
        c = cases[k]
        _experiment(front, legend=k == 0)
        for run, errors in c.fronts:
            extra = f", {errors.mean_abs_dz:.3f}" if errors else ""
            front.plot(run.T, run.Z, label=f"a/{run.resolution}{extra}")
            column.plot(run.tau, run.H, label=f"a/{run.resolution}")
        if c.scale and c.scale.large.diverged is None:
            large = c.scale.large
            front.plot(large.T, large.Z, "k--", lw=0.8, label=f"a/{large.resolution}, a = {large.a:g} m")
        front.set(xlabel="T = t √(2g/a)", ylabel="Z = x/a", xlim=(0, None), ylim=(0, None),
                  title=f"{c.name}: front")
        column.set(xlabel="τ = t √(g/a)", ylabel="H = y/a at the back wall", xlim=(0, None), ylim=(0, 2.1),
                   title=f"{c.name}: residual column")
        front.legend(fontsize=7)
        column.legend(fontsize=7)
    _save(fig, path)


def front_convergence(cases, path: str, reference=None):
    """mean |ΔZ| against a/Δx per case, unshifted and at the case's release offset T0 (both judged);
    each run's fitted shift s and T0; with the converged front, each case's distance from it (log-log)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3 if reference is not None else 2, figsize=(16 if reference is not None else 11, 5.0))
    err, shift = axes[:2]
    ns = sorted({r.resolution for c in cases for r, _ in c.fronts})
    data = experiment.martin_moyce_front()
    for c in cases:
        pts = [(r.resolution, e) for r, e in c.fronts if e]
        if not pts:
            continue
        n = [p[0] for p in pts]
        bold = dict(lw=2.6, marker="s") if c.solver == metrics.DEFAULT_SOLVER else dict(lw=1.3, marker="o")
        if c.boundary != "reflect":  # the wall models of one solver often coincide: tell them apart
            bold["ls"] = "--"
        line = err.plot(n, [e.mean_abs_dz for _, e in pts], label=c.name, **bold)[0]
        release = metrics.release_fit(c.fronts, data)
        err.plot(n, [v for _, v in release.errors], ":", color=line.get_color(), marker=".")
        shift.plot(n, [e.shift for _, e in pts], color=line.get_color(), label=c.name, **bold)
        shift.plot(n, [release.offset] * len(n), ":", color=line.get_color())
        if reference is not None:
            near = metrics.distances_to_reference(c.fronts, reference)
            axes[2].plot([k for k, _ in near], [d for _, d in near], color=line.get_color(), **bold)
    err.axhline(metrics.FRONT_TARGET, color="k", lw=0.8, ls="--", label=f"target {metrics.FRONT_TARGET:g}")
    err.axhline(metrics.RELEASE_TARGET, color="k", lw=0.8, ls=":", label=f"target at T0, {metrics.RELEASE_TARGET:g}")
    err.plot([], [], "k:", marker=".", label="dotted: at the case's release offset T0")
    if reference is not None:
        conv = axes[2]
        first = [0.1 * ns[0] / k for k in ns]  # a first-order slope, for the eye
        conv.plot(ns, first, color="0.5", lw=0.8, ls="--", label="∝ Δx")
        conv.set_yscale("log")
        conv.set(ylabel=f"mean |ΔZ| against the converged front, T ≤ {metrics.FRONT_T_MAX}",
                 title=f"from the converged front ({reference.label})")
        conv.legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(ns, [f"a/{n}" for n in ns])
        ax.minorticks_off()
        ax.set_xlabel("resolution a/Δx")
    err.set(ylabel="mean |ΔZ| over T ≤ 3.3 (unshifted: solid)", ylim=(0, None),
            title="front error against Martin & Moyce")
    shift.set(ylabel="shift in T (> 0: the simulation runs ahead)",
              title="each run's fitted s; dotted: the case's release offset T0")
    shift.axhline(0, color="0.6", lw=0.8)
    handles, labels = err.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    _save(fig, path, layout=False)


def hydrostatic(cases, path: str):
    """Pressure against depth beside ρ0·g·depth, and the density error over time."""
    plt = _pyplot()
    fig, (prof, walls, dens) = plt.subplots(1, 3, figsize=(16, 5.4))
    depth_max = 0.0
    for c in cases:
        t = c.tank
        if t.diverged:
            continue
        scatter = prof.plot(t.depth, t.pressure / 1e3, ".", ms=1.5, alpha=0.3)[0]
        prof.plot(t.layer_depth, t.layer_pressure / 1e3, "o", color=scatter.get_color(), ms=4,
                  label=f"{c.name}, D/{t.resolution}: layers (max error {t.max_error:.1%})")
        if t.predicted_ratio:
            d = np.array([0.0, t.depth.max()])
            prof.plot(d, t.predicted_ratio * t.reference * d / 1e3, "--", color=scatter.get_color(), lw=1,
                      label=f"{c.solver} predicts ρ0 g d / κ = {t.predicted_ratio:.2f} ρ0 g d")
        if len(t.wall_depth):
            ratio = t.wall_pressure / (t.reference * t.wall_depth)
            off = "" if WALL_RANGE[0] <= np.median(ratio) <= WALL_RANGE[1] else f", off the scale at {np.median(ratio):.2f}"
            walls.plot(t.wall_depth, ratio, "o-", ms=3, color=scatter.get_color(),
                       label=f"{c.name} (max error {t.wall_max_error:.1%}{off})")
        depth_max = max(depth_max, t.depth.max())
        line = dens.plot(t.t, 100 * t.mean_density_error, label=f"{c.name}: mean")[0]
        dens.plot(t.t, 100 * t.max_density_error, ":", color=line.get_color(), label=f"{c.name}: max")
    ref = next((c.tank.reference for c in cases if not c.tank.diverged), 9810.0)
    d = np.array([0.0, depth_max])
    prof.plot(d, ref * d / 1e3, "k-", lw=1.2, label="ρ0 g depth")
    prof.set(xlabel="depth: the fluid above, at ρ0 (m)", ylabel="pressure (kPa)", title="hydrostatic tank")
    prof.legend(fontsize=7)
    walls.axhline(1.0, color="k", lw=1.0, zorder=0.5)  # beneath: a solver that is exact sits on it
    walls.axhspan(0.98, 1.02, color="0.85", label="±2%", zorder=0.4)
    walls.set(ylim=WALL_RANGE, xlabel="depth: the fluid above, at ρ0 (m)", ylabel="p / (ρ0 g depth)",
              title="at the side walls (particles within Δx)")
    walls.legend(fontsize=7)
    dens.set(xlabel="t √(g/D)", ylabel="compression max(ρ − ρ0, 0)/ρ0 (%)", ylim=(0, None),
             title="density error while settling")
    dens.legend(fontsize=7)
    _save(fig, path)


def _save(fig, path: str, layout: bool = True):
    if layout:
        fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(claim(path), dpi=110)  # claimed: in the folder's manifest, no link written through
    import matplotlib.pyplot as plt

    plt.close(fig)


def write_all(cases, out: str, reference=None) -> list[str]:
    """The PNG file names written under `out` (`reference`: the converged front, or None)."""
    names = {"dam_break.png": dam_break, "dam_break_convergence.png": convergence,
             "front_convergence.png": functools.partial(front_convergence, reference=reference),
             "hydrostatic.png": hydrostatic}
    for name, draw in names.items():
        draw(cases, os.path.join(out, name))
    return list(names)

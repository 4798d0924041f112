"""What the config knows of `flip` (solvers/flip.py): the keys it reads, its derived step and its
stability bound. It reads none of muller03's fluid keys (no stiffness, no viscosity: PIC's share is
its only viscosity) and no wall friction (its walls are free-slip).

FLIP's pressure is a global solve, so its step is bound by advection alone: how many cells a particle
may cross per step before the transfers and the once-a-step separation miss the flow. FLIP_CFL is the
derived step's CFL number (v_ref Δt / h, h being the cell). Measured on the 2D dam break (10k, APIC,
32 sweeps, midpoint advection), mean SPH compression over 3 s / worst frame, reflecting walls and
boundary particles, each step run at nearby lengths too (the flow is chaotic: a step 1% longer is
another run): CFL 2.0 (7.0 ms) 0.88-0.96% / 1.6-2.2% (without flip.py's swell band 0.47-0.57% /
1.1-1.5%). Without the swell band and with the separation's gap at Δx: 2.0
0.34-0.44% / 1.0-1.6%; 2.25 (7.9 ms) 0.51-1.19% / 1.6-2.6% (over the 1% target in one run of
three); 3.0 (10.5 ms) 1.2-2.8% / 4.5-12.8%. FLIP_MAX_CFL is where the worst frame passes 5%.
Longer steps measured again for issue 20 (the swell band and gap 0.95 Δx, reflecting walls, one run
each, the bound lifted for the test): CFL 3.0 5.9% / 12.2%; with the advection in 2 midpoint
sub-steps through the same grid 1.8% / 3.7%, in 4 1.6% / 3.5%, 2 and 96 sweeps 1.6% / 4.8%;
CFL 4.0 diverged with 32 sweeps (with 4 advection sub-steps too), 96 sweeps 4.1% / 9.6%. Sub-stepped
advection helps but does not bring a longer step under the 1% target: the step stays at 2.0.
Once more in issue 20's last round (the demo, 3 s, one run each): CFL 3.0 in 2 advection sub-steps
2.15% / 5.0%, in 3 1.66% / 5.0% (with drift 0.45 or 0.2, 64 sweeps, or a gap of 0.99 Δx: 1.7-2.6%);
the separation and the advection both in 2 sub-steps through the step's one grid 1.32% / 4.5%, at
CFL 4.0 3.9% / 26%, at 5.0 (3 sub-steps) 7.7% / 41%. The compression is not the particles' disorder
within a step, which the extra separations part, but the flow that a step's grid does not yet see:
fluid crossing into cells that were air, and the impact on a wall.
"""
from ..config.scales import advective_bound, reference_speed, round_sig
from .spec import SolverSpec

FLIP_CFL = 2.0
FLIP_MAX_CFL = 3.0


def stability_bound(config: dict) -> tuple[float, str]:
    return advective_bound(config, FLIP_MAX_CFL, f"a CFL number of {FLIP_MAX_CFL:g} cells")


def derive(config: dict, missing: set) -> None:
    # Not snapped to 1/(60 n) s as pbf's and dfsph's are: FLIP's flow depends on the step's size
    # (the dam break's front moved by 0.3 a between a/20 at a = 0.057 m and 1 m, 40% apart in
    # dimensionless step once snapped), and the window paces any step.
    if "simulation.dt" in missing:
        config["simulation"]["dt"] = round_sig(FLIP_CFL * config["fluid"]["smoothing_radius"]
                                               / reference_speed(config), 3)


SPEC = SolverSpec(name="flip", cls="FLIP", reads=(), derive=derive, stability_bound=stability_bound)

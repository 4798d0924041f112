"""What the config layer knows of a solver, without Taichi: the keys it reads, its derived defaults and
its stability bound. Each solver declares one SolverSpec, as SPEC in solvers/<name>_spec.py, beside
its Taichi code in solvers/<name>.py; `simulation.solver`'s choices (config/keys.py) are the registry.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class SolverSpec:
    name: str  # `simulation.solver`, and the section of its own keys ([pbf], ...)
    cls: str  # its Solver subclass in solvers/<name>.py
    # The keys outside its own section that only some solvers read (fluid.stiffness, ...): those it
    # reads. Its own section's keys are its own; every other key, every solver reads.
    reads: tuple[str, ...]
    # derive(config, missing): fills its scale-dependent defaults among `missing` (keys left out).
    derive: Callable[[dict, set], None]
    # stability_bound(config) -> (the longest stable step in s, how it was estimated, for the error).
    stability_bound: Callable[[dict], tuple[float, str]]

    def solver_class(self):
        """The Taichi solver (importing it starts Taichi)."""
        # Relative: a copy of the package under another name (benchmarks/ab.py) imports its own.
        return getattr(importlib.import_module(f".{self.name}", __package__), self.cls)

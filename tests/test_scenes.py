"""Every scene in configs/ loads, validates and runs a few steps; the sweep example validates."""
from pathlib import Path

import numpy as np
import pytest

from taichi_sph.batch import load_sweep
from taichi_sph.config import load
from taichi_sph.simulation import Scene

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SCENES = sorted(p for p in CONFIGS.glob("*.toml") if not p.name.startswith("sweep_"))
SWEEPS = sorted(CONFIGS.glob("sweep_*.toml"))
EXPECTED = {"dam_break_2d", "dam_break_3d", "double_dam_break_2d", "drop_into_pool_2d",
            "drop_into_pool_3d", "hydrostatic_2d"}


def test_the_issue_s_scenes_are_all_there():
    assert EXPECTED <= {p.stem for p in SCENES} and SWEEPS


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_scene_runs_a_few_steps(path):
    cfg = load(path)
    assert cfg.dim == (3 if path.stem.endswith("_3d") else 2)
    sim = Scene(cfg)
    assert 1000 < sim.n < 50_000, "a scene worth watching that still runs in minutes here"
    x0 = sim.state()["x"]
    sim.advance(5)
    stats = sim.check()
    assert np.isfinite(stats["kinetic_energy"]) and stats["kinetic_energy"] > 0.0
    assert not np.array_equal(sim.state()["x"], x0)


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_sweep_example_validates(path):
    sweep = load_sweep(str(path))
    assert len(sweep.runs) >= 2 and len({r.name for r in sweep.runs}) == len(sweep.runs)

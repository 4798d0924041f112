"""`output.mesh`: the fluid's surface per output frame (splashsurf, io/mesh.py), written by the output
worker. A resting tank's mesh is closed and encloses the particles' volume N Δx³; a 2D scene or a bad
setting is bad input; one failed reconstruction is a warning, and the run goes on."""
import json

import numpy as np
import pytest

from taichi_sph.io.frame_pipeline import FrameWriter
from taichi_sph.io.mesh import MeshWriter, enclosed_volume, open_edges, read_ply_mesh

from cli_helpers import error_line, taichi_sph, tiny_2d, toml_text

SPACING = 0.02
TANK = {"simulation": {"dim": 3, "steps": 2},
        "fluid": {"spacing": SPACING},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.3, 0.2, 0.2]},
        "render": {"fps": 1000.0},
        "output": {"video": False, "mesh": True}}
BLOCK = {"lower": [0.0, 0.0, 0.0], "upper": [0.3, 0.1, 0.2]}  # 15 × 5 × 10 particles, at rest


@pytest.fixture(scope="module")
def tank(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mesh")
    (folder / "tank.toml").write_text(toml_text(TANK, [BLOCK]))
    result = taichi_sph("run", folder / "tank.toml", "--out", folder / "out", "--quiet", cwd=folder)
    assert result.returncode == 0, result.stderr
    return folder / "out", result


def test_a_resting_tank_gets_a_closed_mesh_per_frame_holding_its_volume(tank):
    out, result = tank
    summary = json.loads((out / "summary.json").read_text())
    meshes = sorted((out / "meshes").glob("frame_*.ply"))
    assert [p.name for p in meshes] == [f"frame_{i:05d}.ply" for i in range(summary["frames"])]
    assert summary["meshes"]["written"] == summary["frames"] and summary["meshes"]["failed"] == 0
    assert summary["meshes"]["seconds"] > 0
    fluid = summary["particles"] * SPACING**3
    vertices, triangles = read_ply_mesh(meshes[-1])
    assert len(triangles) > 1000 and open_edges(triangles) == 0  # closed: every edge has two triangles
    assert abs(enclosed_volume(vertices, triangles) / fluid - 1.0) < 0.03
    # In the scene's metres: the block, from the floor to its top, and no further than a spacing out.
    assert np.all(vertices.min(axis=0) > -SPACING) and np.all(vertices.max(axis=0) < np.add(BLOCK["upper"], SPACING))


def test_the_volume_check_tells_a_wrong_surface(tank):
    # The control: the same particles with the iso-level far too high give a surface well inside.
    from taichi_sph.config import load

    out, _ = tank
    cfg = load(str(out / "config.toml"), ["output.mesh_iso_level=0.95"])
    x = np.load(out / "final_state.npz")["x"]
    writer = MeshWriter(str(out), cfg)
    try:
        vertices, triangles = writer.reconstruct(x)
    finally:
        writer.close()
    assert enclosed_volume(vertices, triangles) / (len(x) * SPACING**3) < 0.97


def test_a_2d_scene_with_a_mesh_is_bad_input(tmp_path):
    (tmp_path / "s.toml").write_text(tiny_2d(output__mesh=True))
    line = error_line(taichi_sph("check", tmp_path / "s.toml"))
    assert "output.mesh" in line and "3D" in line


@pytest.mark.parametrize("setting", ["output.mesh_iso_level=1.5", "output.mesh_iso_level=0.0",
                                     "output.mesh_smoothing_length=0.1", "output.mesh_cube_size=-1.0",
                                     "output.mesh_smoothing_iterations=-3"])
def test_bad_mesh_settings_are_bad_input(tmp_path, setting):
    (tmp_path / "tank.toml").write_text(toml_text(TANK, [BLOCK]))
    line = error_line(taichi_sph("check", tmp_path / "tank.toml", "--set", setting))
    assert setting.split("=")[0] in line


def test_a_failed_reconstruction_is_one_warning_and_the_frames_go_on(tank, tmp_path, capsys):
    # Positions splashsurf cannot grid (a particle a million km away) fail; the next frame is written.
    from taichi_sph.config import load

    out, _ = tank
    x = np.load(out / "final_state.npz")["x"]
    far = x.copy()
    far[0] = 1e9
    writer = FrameWriter(meshes=MeshWriter(str(tmp_path), load(str(out / "config.toml"))))
    for index, positions in enumerate([x, far, x]):
        writer.write_mesh(index, positions)
    writer.close()
    assert sorted(p.name for p in tmp_path.glob("*.ply")) == ["frame_00000.ply", "frame_00002.ply"]
    assert writer.mesh_failures == 1 and writer.meshes.written == 2
    warnings = capsys.readouterr().err.strip().splitlines()
    assert len(warnings) == 1 and warnings[0].startswith("warning:") and "frame 1" in warnings[0], warnings

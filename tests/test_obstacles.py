"""Obstacles: nothing enters them, nothing leaves the box, bad tables are refused, they are drawn."""
import numpy as np
import pytest
import taichi as ti

from taichi_sph.cli import main
from taichi_sph.config import resolve
from taichi_sph.errors import UserError
from taichi_sph.boundary.obstacles import Obstacles
from taichi_sph.geometry import signed_distance

from conftest import skip_or_fail
from scenes import scene, simulation

BOX = {"shape": "box", "lower": [0.45, 0.0], "upper": [0.55, 0.12]}  # standing on the floor
DISC = {"shape": "sphere", "center": [0.75, 0.3], "radius": 0.08}
BOX_3D = {"shape": "box", "lower": [0.3, 0.0, 0.0], "upper": [0.38, 0.1, 0.25]}
BALL_3D = {"shape": "sphere", "center": [0.55, 0.12, 0.12], "radius": 0.07}


def dam_onto_obstacles(dim, solver, method):
    if dim == 2:
        raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.2, 0.4]}], fluid__spacing=0.01,
                    domain__upper=[1.0, 0.6], simulation__solver=solver, boundary__method=method)
        raw["obstacle"] = [dict(BOX), dict(DISC)]
    else:
        raw = scene(3, [{"lower": [0.0, 0.0, 0.0], "upper": [0.15, 0.3, 0.25]}], fluid__spacing=0.02,
                    domain__upper=[0.8, 0.5, 0.25], simulation__solver=solver, boundary__method=method)
        raw["obstacle"] = [dict(BOX_3D), dict(BALL_3D)]
    return raw


@pytest.mark.parametrize("dim,solver,method,steps", [
    # Both walls and both dimensions (each run compiles its own kernels: 10-30 s here; every solver
    # applies the same Boundary.apply to the positions it integrates).
    (2, "muller03", "reflect", 6000), (2, "pbf", "reflect", 3000), (3, "pbf", "particles", 1000)])
def test_no_particle_enters_an_obstacle_or_leaves_the_box(dim, solver, method, steps):
    # A dam break onto a box standing on the floor and a sphere (a disc in 2D), for thousands of steps.
    sim = simulation(dam_onto_obstacles(dim, solver, method))
    tables = sim.config["obstacle"]
    upper = np.array(sim.config["domain"]["upper"])
    margin = 1e-6
    reached = 0.0
    n = sim.n
    for _ in range(steps // 100):
        sim.advance(100)
        sim.check()
        x = sim.state()["x"]
        assert len(x) == n
        assert np.all(x >= 0.0) and np.all(x <= upper)
        for t in tables:
            assert signed_distance(t, x).min() > -margin, t["shape"]
        reached = max(reached, x[:, 0].max())
    assert reached > 0.8 * upper[0], "the fluid never got past the obstacles: the test is void"


@ti.data_oriented
class Pusher:
    def __init__(self, obstacles, x, v):
        self.obstacles = obstacles
        self.x = ti.Vector.field(2, ti.f32, len(x))
        self.v = ti.Vector.field(2, ti.f32, len(x))
        self.x.from_numpy(np.asarray(x, np.float32))
        self.v.from_numpy(np.asarray(v, np.float32))

    @ti.kernel
    def apply(self):
        for i in self.x:
            self.x[i], self.v[i] = self.obstacles.apply(self.x[i], self.v[i])


def test_push_out_reflects_the_normal_velocity_and_never_into_the_floor():
    e = ti.field(ti.f32, ())
    e[None] = 0.5
    domain = {"lower": [0.0, 0.0], "upper": [1.0, 0.6]}
    obstacles = Obstacles([BOX, DISC], domain, 0.0, e)
    x = [[0.46, 0.06],   # just inside the box's left face: out through it
         [0.50, 0.005],  # nearest the floor face, which lies on the floor: out through a side instead
         [0.75, 0.37],   # inside the disc, above the centre: out radially
         [0.2, 0.2],     # outside everything: untouched
         [0.51, 0.11],   # nearest the top: out through it
         [0.76, 0.29]]   # near the disc's centre
    v = [[1.0, 0.0], [0.0, -1.0], [0.3, -2.0], [1.0, 1.0], [0.0, -1.0], [0.0, 0.0]]
    pusher = Pusher(obstacles, x, v)
    pusher.apply()
    xo, vo = pusher.x.to_numpy(), pusher.v.to_numpy()
    np.testing.assert_allclose(xo[0], [0.45, 0.06], atol=1e-6)
    np.testing.assert_allclose(vo[0], [-0.5, 0.0], atol=1e-6)  # normal part reflected, × e
    np.testing.assert_allclose(xo[1], [0.45, 0.005], atol=1e-6)
    np.testing.assert_allclose(vo[1], [0.0, -1.0], atol=1e-6)  # along the face: kept
    np.testing.assert_allclose(xo[4], [0.51, 0.12], atol=1e-6)
    np.testing.assert_allclose(vo[4], [0.0, 0.5], atol=1e-6)
    np.testing.assert_allclose(xo[5], [0.75 + 0.08 / np.sqrt(2), 0.3 - 0.08 / np.sqrt(2)], atol=1e-6)
    np.testing.assert_allclose(xo[2], [0.75, 0.38], atol=1e-6)
    np.testing.assert_allclose(vo[2], [0.3, 1.0], atol=1e-6)  # tangential kept
    np.testing.assert_allclose(xo[3], [0.2, 0.2])
    np.testing.assert_allclose(vo[3], [1.0, 1.0])


def test_no_fluid_is_made_inside_an_obstacle():
    raw = scene(2, [{"lower": [0.3, 0.0], "upper": [0.9, 0.4]}], fluid__spacing=0.02, domain__upper=[1.0, 0.6])
    raw["obstacle"] = [dict(BOX), dict(DISC)]
    x = simulation(raw).state()["x"]
    for t in raw["obstacle"]:
        assert signed_distance(t, x).min() >= 0.0
    assert 0 < len(x) < 30 * 20  # some of the block's 600 lattice sites were left out


@pytest.mark.parametrize("table,key,expected", [
    ({"shape": "box", "lower": [0.1, 0.1]}, "obstacle.0.upper", "needs lower and upper"),
    ({"shape": "sphere", "center": [0.5, 0.5], "radius": 0.1, "lower": [0.0, 0.0]}, "obstacle.0.lower",
     "not a key of a sphere"),
    ({"shape": "sphere", "center": [1.5, 0.5], "radius": 0.1}, "obstacle.0.center", "inside the domain"),
    ({"shape": "box", "lower": [0.5, 0.1], "upper": [0.4, 0.2]}, "obstacle.0.upper", "upper > lower"),
    ({"shape": "box", "lower": [-1.0, -1.0], "upper": [2.0, 2.0]}, "obstacle.0.upper", "fills the domain"),
    ({"shape": "cone", "center": [0.5, 0.5]}, "obstacle.0.shape", '"box", "sphere"'),
    ({"shape": "sphere", "center": [0.5, 0.5], "radius": -0.1}, "obstacle.0.radius", "> 0"),
    ({"shape": "sphere", "center": [0.5, 0.5], "radius": 0.1, "colour": "red"}, "obstacle.colour", "unknown key"),
    ({"shape": "box", "lower": [0.0, 0.0], "upper": [0.3, 0.3]}, "obstacle.0", "covers all the fluid"),
    ({"shape": "sphere", "center": [0.1, 0.1], "radius": 0.2}, "obstacle.0", "covers all the fluid"),
])
def test_bad_obstacles_are_refused(table, key, expected):
    raw = scene(2, [{"lower": [0.0, 0.0], "upper": [0.2, 0.2]}])
    raw["obstacle"] = [table]
    with pytest.raises(UserError) as e:
        resolve(raw, source="scene.toml")
    assert e.value.key == key and expected in str(e.value)


def test_check_shows_each_obstacle_with_its_own_keys(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text('[[block]]\nlower = [0.0, 0.0]\nupper = [0.2, 0.2]\n\n[[obstacle]]\nshape = "sphere"\n'
                    'center = [0.5, 0.5]\nradius = 0.1\n')
    assert main(["check", str(path)]) == 0
    text = capsys.readouterr().out
    block = text.split("[[obstacle]]")[1]
    assert 'shape = "sphere"' in block and "radius = 0.1" in block
    assert "lower" not in block and "upper" not in block


@pytest.mark.parametrize("kind", ["ggui", "software"])
def test_the_renderer_draws_obstacles(kind):
    sim = simulation(dam_onto_obstacles(2, "pbf", "reflect"))
    if kind == "ggui":
        try:
            from taichi_sph.rendering.offscreen import OffscreenRenderer
            renderer = OffscreenRenderer(sim, 400, 240, "speed")
        except Exception as e:  # no Vulkan here
            skip_or_fail(f"GGUI offscreen rendering is not available: {e}")
    else:
        from taichi_sph.rendering.software import SoftwareRenderer
        renderer = SoftwareRenderer(sim, 400, 240, "speed")
    from taichi_sph.rendering.obstacle_mesh import COLOR

    image = renderer.render().astype(float) / 255.0
    view = renderer.view

    def pixel(p):
        px = (np.asarray(p) - view.lower) * view.scale + view.offset
        return image[int(round(view.height - px[1])), int(round(px[0]))]

    for p in (DISC["center"], [0.5, 0.06]):  # the disc's centre, the box's middle
        np.testing.assert_allclose(pixel(p), COLOR, atol=0.02)
    assert np.abs(pixel([0.9, 0.5]) - COLOR).max() > 0.1  # and not everywhere


def test_the_software_renderer_draws_3d_obstacles_lit_and_depth_tested():
    from taichi_sph.rendering.obstacle_mesh import COLOR
    from taichi_sph.rendering.software import SoftwareRenderer

    sim = simulation(dam_onto_obstacles(3, "pbf", "reflect"))
    renderer = SoftwareRenderer(sim, 320, 240, "speed")
    image = renderer.render().astype(float) / 255.0
    mvp, _, _ = renderer._camera()
    m = np.array(mvp.to_numpy(), float)
    clip = m @ np.array(BALL_3D["center"] + [1.0])
    col = int((0.5 + 0.5 * clip[0] / clip[3]) * 320)
    row = int((0.5 - 0.5 * clip[1] / clip[3]) * 240)
    shade = image[row, col] / np.array(COLOR)  # stone, lit: every channel scaled alike
    assert shade.min() > 0.3 and shade.max() - shade.min() < 0.05, image[row, col]
    # The fluid block stands in front of nothing solid: its middle is water-coloured, not stone.
    clip = m @ np.array([0.075, 0.15, 0.25, 1.0])  # the block's face towards the camera
    col, row = int((0.5 + 0.5 * clip[0] / clip[3]) * 320), int((0.5 - 0.5 * clip[1] / clip[3]) * 240)
    shade = image[row, col] / np.array(COLOR)
    assert shade.max() - shade.min() > 0.1, image[row, col]


@pytest.mark.parametrize("spacing", [0.01, 3e-4])  # every lattice site counted; a block's corners
def test_an_obstacle_covering_all_the_fluid_is_refused_only_when_it_covers_all(spacing):
    from taichi_sph.geometry import EXACT_POINTS, check_fluid_outside_obstacles, lattice_counts

    block = {"lower": [0.0, 0.0], "upper": [0.2, 0.2]}
    assert (np.prod(lattice_counts(block["lower"], block["upper"], spacing)) > EXACT_POINTS) == (spacing < 1e-3)
    covering = {"shape": "box", "lower": [0.0, 0.0], "upper": [0.25, 0.25]}
    partial = {"shape": "box", "lower": [0.0, 0.0], "upper": [0.15, 0.25]}
    with pytest.raises(UserError, match="covers all the fluid") as e:
        check_fluid_outside_obstacles([block], [partial, covering], spacing, False, "s.toml")
    assert e.value.key == "obstacle.0"  # the first that holds the block's first particle
    check_fluid_outside_obstacles([block], [partial], spacing, False, "s.toml")
    check_fluid_outside_obstacles([block], [covering], spacing, True, "s.toml")  # an emitter brings fluid

"""The 2D surface style (rendering/water.py): one body of water where the particles are, without the
holes between them and nothing far from them; lone particles as droplets; the colour field as its
tint; foam on fast water only, none on a tank at rest."""
import numpy as np
import pytest

from taichi_sph.config import resolve
from taichi_sph.config.scales import reference_speed
from taichi_sph.rendering.ggui import BACKGROUND, BOX_COLOR
from taichi_sph.rendering.software import SoftwareRenderer
from taichi_sph.simulation import Scene

W, H = 200, 100
SPACING = 0.02


def scene(blocks, solver="muller03", **render):
    raw = {"simulation": {"dim": 2, "solver": solver}, "fluid": {"spacing": SPACING},
           "domain": {"lower": [0.0, 0.0], "upper": [1.0, 0.5]}, "block": blocks,
           "render": {"width": W, "height": H, "style": "surface", **render}}
    return Scene(resolve(raw, source="<test>"))


@pytest.fixture(scope="module")
def column():
    """A column of water with one drop far above the floor, at the start and after it has slumped."""
    sim = scene([{"lower": [0.0, 0.0], "upper": [0.4, 0.3]},
                 {"lower": [0.80, 0.40], "upper": [0.80 + SPACING, 0.40 + SPACING]}])
    return sim, SoftwareRenderer(sim, W, H, "speed")


def water_mask(image):
    """Pixels that are neither the background nor a container line."""
    far = [np.linalg.norm(image.astype(float) - np.array(c) * 255, axis=-1) > 25 for c in (BACKGROUND, BOX_COLOR)]
    return far[0] & far[1]


def centres_px(renderer, x):
    view = renderer.view
    px = (x - view.lower) * view.scale + view.offset
    return px[:, 0], H - px[:, 1]  # columns, rows (down)


def distance_to_particles(cols, rows):
    """Each pixel's distance (in pixels) from the nearest particle centre."""
    yy, xx = np.mgrid[0:H, 0:W] + 0.5
    d = np.full((H, W), np.inf)
    for c, r in zip(cols, rows):
        d = np.minimum(d, np.hypot(xx - c, yy - r))
    return d


def test_the_water_is_one_body_where_the_particles_are_and_nothing_elsewhere(column):
    sim, renderer = column
    image = renderer.render()
    water = water_mask(image)
    cols, rows = centres_px(renderer, sim.state()["x"])
    d = distance_to_particles(cols, rows)
    spacing_px = SPACING * renderer.view.scale
    # Inside the lattice, between its particles (at most 0.71 spacings from one): water, no holes.
    x = sim.state()["x"]
    bulk = (x[:, 0] > 0.05) & (x[:, 0] < 0.35) & (x[:, 1] > 0.05) & (x[:, 1] < 0.25)
    inner = distance_to_particles(cols[bulk], rows[bulk]) < 0.75 * spacing_px
    assert inner.sum() > 500 and water[inner].all()
    # Every particle of the column, its surface layers included, lies in the water.
    column = np.arange(sim.n) < sim.n - 1
    assert water[rows[column].astype(int), cols[column].astype(int)].all()
    # The control: the particles drawn as dots (radius 0.3 spacings) leave those holes.
    dots = SoftwareRenderer(sim, W, H, "speed")
    dots.view.style, dots.view.radius = "particles", 0.3 * SPACING * renderer.view.scale / H
    assert water_mask(dots.render())[inner].mean() < 0.8
    # Nothing farther than the smoothing's reach (3 spacings) from every particle.
    assert water.sum() > 1000 and not water[d > 3.0 * spacing_px].any()
    # The lone drop is drawn (a droplet), and the body does not reach it.
    c, r = int(cols[-1]), int(rows[-1])
    assert water[r, c]
    assert not water[r + 3:r + 12, c].any() and not water[r, c - 12:c - 3].any()


def test_the_colour_field_tints_the_water(column):
    # Coloured by speed, the slumping column's fast front and its slow corner differ in colour;
    # coloured by nothing, they are one water colour up to the lighting.
    sim, renderer = column
    sim.advance(200)
    x, v = sim.state()["x"], sim.state()["v"]
    speed = np.linalg.norm(v, axis=1)
    cols, rows = centres_px(renderer, x)
    body = np.arange(sim.n) < sim.n - 1  # the column, not the drop
    fast = body & (speed > np.quantile(speed[body], 0.9))
    slow = body & (speed < np.quantile(speed[body], 0.1))

    def difference(color_by):
        image = renderer.render() if color_by == "speed" else SoftwareRenderer(sim, W, H, color_by).render()
        at = image[rows.astype(int), cols.astype(int)].astype(float)
        return np.abs(at[fast].mean(axis=0) - at[slow].mean(axis=0)).max()

    tinted, plain = difference("speed"), difference("none")
    assert tinted > 25 and plain < 0.5 * tinted, (tinted, plain)


def test_no_foam_on_water_at_rest_and_foam_on_fast_water():
    # A layer over the whole floor, settled (flip, the demo's solver, 6 s): foam switched off changes
    # no pixel. The control: the same state with the water made fast changes many.
    sim = scene([{"lower": [0.0, 0.0], "upper": [1.0, 0.2]}], solver="flip", color_by="none")
    sim.advance(150)
    assert np.linalg.norm(sim.state()["v"], axis=1).max() < 0.2 * reference_speed(sim.config)
    renderer = SoftwareRenderer(sim, W, H, "none")

    def foam_pixels():
        renderer.water_2d().foam = 0.0
        plain = renderer.render()
        renderer.water_2d().foam = 0.75
        return (np.abs(renderer.render().astype(int) - plain).max(axis=-1) > 2).sum()

    assert foam_pixels() == 0
    v = sim.particles.v.to_numpy()
    v[:sim.n] = [1.2 * reference_speed(sim.config), 0.0]
    sim.particles.v.from_numpy(v)
    assert foam_pixels() > 500

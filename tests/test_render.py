"""Both offscreen renderers draw the fluid where it is, and agree with each other; `auto` takes the
faster of the two where both work, and falls back to the software renderer where Vulkan is missing,
saying so once."""
import json

import imageio.v3 as iio
import numpy as np
import pytest

from taichi_sph.config import resolve
from taichi_sph.rendering.offscreen import OffscreenRenderer, VulkanUnavailable
from taichi_sph.rendering.software import SoftwareRenderer
from taichi_sph.simulation import Scene

from cli_helpers import fluid_mask, taichi_sph, tiny_2d
from conftest import skip_or_fail

NO_VULKAN = {"VK_ICD_FILENAMES": "/nonexistent/icd.json", "VK_DRIVER_FILES": "/nonexistent/icd.json"}


def scene(dim, color_by="speed"):
    lower, upper = [0.0] * dim, [1.0, 0.5, 0.6][:dim]
    block = {"lower": [0.0] * dim, "upper": [0.4, 0.25, 0.3][:dim]}
    raw = {"simulation": {"dim": dim}, "fluid": {"spacing": 0.02 if dim == 2 else 0.04},
           "domain": {"lower": lower, "upper": upper}, "block": [block],
           "render": {"width": 200, "height": 100, "color_by": color_by}}
    return Scene(resolve(raw, source="<test>"))


@pytest.fixture(scope="module", params=[2, 3])
def images(request):
    """The same state drawn by GGUI and by the software renderer."""
    sim = scene(request.param)
    sim.advance(400)  # the column has hit the floor and started to spread: speeds vary
    try:
        ggui = OffscreenRenderer(sim, 200, 100, "speed")
    except VulkanUnavailable as e:
        skip_or_fail(f"GGUI needs Vulkan: {e}")
    ggui_image = ggui.render()
    ggui.close()
    return request.param, sim, ggui_image, SoftwareRenderer(sim, 200, 100, "speed").render()


def test_renderers_draw_frames_of_the_requested_size(images):
    _, _, ggui, software = images
    for image in (ggui, software):
        assert image.shape == (100, 200, 3) and image.dtype == np.uint8


def test_software_and_ggui_draw_the_fluid_in_the_same_place(images):
    dim, _, ggui, software = images
    a, b = fluid_mask(ggui), fluid_mask(software)
    assert 0.03 < a.mean() < 0.5 and 0.03 < b.mean() < 0.5  # some fluid, mostly background
    iou = (a & b).sum() / (a | b).sum()
    assert iou > (0.9 if dim == 2 else 0.8), iou


def test_the_fluid_is_drawn_where_the_particles_are(images):
    # The block sits in the lower left of the container: in both renderers, the fluid's pixels are
    # there, in the image's lower left (rows count down), and the colours are the water colour map's.
    dim, _, ggui, software = images
    for image in (ggui, software):
        mask = fluid_mask(image)
        rows, cols = np.nonzero(mask)
        assert rows.mean() > 0.5 * image.shape[0] and cols.mean() < 0.5 * image.shape[1]
        fluid = image[mask].astype(int)
        assert np.mean(fluid[:, 2] > fluid[:, 0]) > 0.95  # blue dominates: water, not grey or red


def test_colour_follows_the_chosen_field(images):
    # Coloured by speed, moving fluid is not one flat colour; with "none", it is.
    dim, sim, _, _ = images
    flat = SoftwareRenderer(sim, 200, 100, "none").render()
    speed = SoftwareRenderer(sim, 200, 100, "speed").render()
    if dim == 2:  # 3D shading varies the colour anyway
        assert len(np.unique(flat[fluid_mask(flat)], axis=0)) == 1
    assert len(np.unique(speed[fluid_mask(speed)], axis=0)) > 10


def run_frame(tmp_path, renderer, env=None, out_name=None):
    """A short run; `auto`'s remembered choices go to a cache folder of the test's own."""
    scene_path = tmp_path / "scene.toml"
    scene_path.write_text(tiny_2d(output__frames=True, output__video=False, simulation__duration=0.05,
                                  render__renderer=renderer))
    out = tmp_path / (out_name or f"out-{renderer}")
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache"), **(env or {})}
    result = taichi_sph("run", scene_path, "--out", out, "--quiet", env=env, cwd=tmp_path)
    return result, out


def test_auto_falls_back_to_software_without_vulkan(tmp_path):
    result, out = run_frame(tmp_path, "auto", env=NO_VULKAN)
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if "software renderer" in line]
    assert len(notes) == 1 and notes[0].startswith("note: GGUI cannot render here")
    assert json.loads((out / "summary.json").read_text())["renderer"] == "software"
    image = iio.imread(out / "frames" / "frame_00000.png")
    assert fluid_mask(image).mean() > 0.05


def test_auto_takes_the_faster_renderer_where_vulkan_works(tmp_path):
    result, out = run_frame(tmp_path, "auto")
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    if summary["renderer_ms"] is None:
        skip_or_fail(f"no Vulkan here: {result.stderr.strip()}")
    measured = summary["renderer_ms"]
    assert set(measured) == {"ggui", "software"} and all(ms > 0 for ms in measured.values())
    assert summary["renderer"] == min(measured, key=measured.get)
    assert "software renderer" not in result.stderr
    assert not (tmp_path / "imgui.ini").exists(), "GGUI's window layout file is no output of ours"
    assert summary["renderer_choice"] == "measured" and summary["frame_cost"]["renderer_choice"] > 0
    # The next run of this size on this machine takes the remembered choice, timing nothing.
    result, out = run_frame(tmp_path, "auto", out_name="again")
    assert result.returncode == 0, result.stderr
    again = json.loads((out / "summary.json").read_text())
    assert again["renderer"] == summary["renderer"] and again["renderer_choice"] == "remembered"
    assert again["frame_cost"]["renderer_choice"] == 0.0
    assert (tmp_path / "cache" / "taichi-sph" / "renderer-choice.json").is_file()


def test_ggui_forced_without_vulkan_is_a_clear_error(tmp_path):
    result, _ = run_frame(tmp_path, "ggui", env=NO_VULKAN)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "render.renderer" in errors[0] and "Vulkan" in errors[0]
    assert "Traceback" not in result.stderr


def test_a_fixed_colour_scale_is_kept():
    # render.color_max far above every speed: all the fluid is the colour map's slow end.
    from taichi_sph.rendering.colormap import WATER

    sim = scene(2)
    sim.config["render"]["color_max"] = 1e6
    sim.advance(400)
    image = SoftwareRenderer(sim, 200, 100, "speed").render()
    fluid = image[fluid_mask(image)].astype(float)
    assert len(fluid) > 100 and np.abs(fluid - np.array(WATER[0]) * 255).max() <= 2


def test_the_automatic_colour_scale_tops_at_the_99th_percentile():
    # Speeds spread evenly over 0..1 m/s, and 0.5% of the particles at 40 m/s: the scale's top is
    # the 99th percentile, rounded up to its histogram bin (the max / 256 wide), not the outliers'
    # speed; with no outliers the bins are finer.
    from taichi_sph.rendering.ggui import HISTOGRAM_BINS, ParticleView

    sim = scene(2)
    n, cap = sim.n, sim.particles.capacity
    speed = np.linspace(0.0, 1.0, n)
    view = ParticleView(sim, 200, 100)
    for outliers in (True, False):
        if outliers:
            speed[:: 200] = 40.0
        v = np.zeros((cap, 2), np.float32)
        v[:n, 0] = speed
        sim.particles.v.from_numpy(v)
        top, width = view.scale_top("speed"), speed.max() / HISTOGRAM_BINS
        expected = np.quantile(speed, 0.99, method="inverted_cdf")
        assert expected - 1e-6 <= top <= expected + width + 1e-6, (outliers, top, expected, width)


def test_the_surface_style_draws_water_where_the_particles_project_and_nothing_elsewhere():
    from taichi_sph.gui.camera import project
    from taichi_sph.rendering.ggui import BACKGROUND, BOX_COLOR

    sim = scene(3)
    sim.advance(400)
    renderer = SoftwareRenderer(sim, 200, 100, "speed")
    particles = renderer.render()
    renderer.view.style = "surface"
    surface = renderer.render()
    # Water: neither the background nor a container line (thin water is dark, so closer to the
    # background than fluid_mask allows).
    bg, box = (np.array(c) * 255 for c in (BACKGROUND, BOX_COLOR))
    water = (np.linalg.norm(surface - bg, axis=-1) > 12) & (np.linalg.norm(surface - box, axis=-1) > 12)
    # Where each particle's centre projects (the camera's own matrices, not the rasterizer's), water.
    uv = project(renderer.view.camera, sim.state()["x"], 200 / 100)
    cols, rows = (uv[:, 0] * 200).astype(int), ((1.0 - uv[:, 1]) * 100).astype(int)
    inside = (0 <= cols) & (cols < 200) & (0 <= rows) & (rows < 100)
    assert inside.mean() > 0.99
    assert water[rows[inside], cols[inside]].mean() > 0.97
    # Nowhere farther from a projected centre than a sphere's radius on screen: no water.
    reach = int(np.ceil(renderer.screen.to_numpy()[:sim.n, 3].max())) + 1
    near = np.zeros_like(water)
    centres = np.zeros_like(water)
    centres[rows[inside], cols[inside]] = True
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            near |= np.roll(np.roll(centres, dr, axis=0), dc, axis=1)
    assert water.sum() > 200 and not (water & ~near).any()
    # And it is not the particles' picture: the surface is shaded differently.
    assert np.abs(surface.astype(int) - particles.astype(int))[water].mean() > 10


@pytest.mark.parametrize("dim", [2, 3])
def test_the_tiled_and_the_splatting_rasterizers_draw_the_same_frame(dim):
    # The CPU bins to tiles, a GPU splats with per-pixel atomics (software.py, _tiles): one picture.
    sim = scene(dim)
    sim.advance(400)
    tiled = SoftwareRenderer(sim, 200, 100, "speed")
    splatted = SoftwareRenderer(sim, 200, 100, "speed")
    splatted.tiled = False
    a, b = tiled.render(), splatted.render()
    assert fluid_mask(a).mean() > 0.03
    assert np.array_equal(a, b)


def test_the_3d_surface_has_no_foam_on_still_water_and_foam_where_it_breaks():
    # A layer over the floor, its surface particles hopping about as a settling tank's do (issue 21:
    # max |v| 0.11 m/s, here 0.1 v_ref at random): switching foam off changes no pixel. The control:
    # the same state made fast changes many (the surface particles are under-dense, as spray is).
    from taichi_sph.config.scales import reference_speed

    lower, upper = [0.0] * 3, [1.0, 0.5, 0.6]
    raw = {"simulation": {"dim": 3}, "fluid": {"spacing": 0.04}, "domain": {"lower": lower, "upper": upper},
           "block": [{"lower": lower, "upper": [1.0, 0.12, 0.6]}],
           "render": {"width": 200, "height": 100, "style": "surface", "color_max": 2.0}}  # colours fixed
    sim = Scene(resolve(raw, source="<test>"))
    sim.advance(1)  # the densities of the lattice
    v_ref = reference_speed(sim.config)
    v = sim.particles.v.to_numpy()
    hop = np.random.default_rng(1).normal(size=(sim.n, 3))
    v[:sim.n] = 0.1 * v_ref * hop / np.linalg.norm(hop, axis=1, keepdims=True)
    sim.particles.v.from_numpy(v)
    renderer = SoftwareRenderer(sim, 200, 100, "speed")

    def foam_pixels():
        renderer.foam = 0.0
        plain = renderer.render()
        renderer.foam = 0.8
        foamy = renderer.render()
        assert fluid_mask(plain).mean() > 0.1
        return (np.abs(foamy.astype(int) - plain).max(axis=-1) > 2).sum()

    assert foam_pixels() == 0
    v[:sim.n] = [1.2 * v_ref, 0.0, 0.0]
    sim.particles.v.from_numpy(v)
    assert foam_pixels() > 200

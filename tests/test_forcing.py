"""The mouse force (forcing.py): what a grab must do, in 2D around the cursor and in 3D around a ray."""
import numpy as np
import pytest
import taichi as ti

from taichi_sph.forcing import Forcing

N = 1024
RADIUS, STRENGTH, DAMPING = 0.2, 50.0, 10.0


@ti.data_oriented
class Probe:
    """The acceleration the force gives particles at chosen positions and velocities."""

    def __init__(self, dim):
        self.forcing = Forcing(dim)
        self.x = ti.Vector.field(dim, ti.f32, N)
        self.v = ti.Vector.field(dim, ti.f32, N)
        self.a = ti.Vector.field(dim, ti.f32, N)

    @ti.kernel
    def _evaluate(self):
        for i in self.x:
            self.a[i] = self.forcing.acceleration(self.x[i], self.v[i])

    def __call__(self, x, v=None) -> np.ndarray:
        x = np.asarray(x, np.float32)
        pad = np.zeros((N, x.shape[1]), np.float32)
        xs, vs = pad.copy(), pad.copy()
        xs[:len(x)] = x
        if v is not None:
            vs[:len(x)] = v
        self.x.from_numpy(xs)
        self.v.from_numpy(vs)
        self._evaluate()
        return self.a.to_numpy()[:len(x)]


@pytest.fixture(scope="module")
def probes():
    return {2: Probe(2), 3: Probe(3)}


def grab(probe, mode, origin, direction=None, velocity=None):
    dim = probe.forcing.dim
    probe.forcing.set(True, origin=origin, direction=direction or [0.0] * dim,
                      velocity=velocity or [0.0] * dim, mode=mode, radius=RADIUS, strength=STRENGTH,
                      damping=DAMPING)


def ring_points(centre, distances, seed=0):
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, len(distances))
    unit = np.stack([np.cos(angle), np.sin(angle)], 1)
    return np.asarray(centre) + distances[:, None] * unit, unit


@pytest.mark.parametrize("mode", [1.0, -1.0])
def test_pull_and_push_act_along_the_line_to_the_cursor_and_fade_to_zero_at_the_ring(probes, mode):
    probe = probes[2]
    centre = [0.5, 0.4]
    grab(probe, mode, centre)
    d = np.linspace(0.0, 1.5 * RADIUS, 601)
    x, unit = ring_points(centre, d)
    a = probe(x)
    radial = (a * unit).sum(1)  # outward component
    tangential = a[:, 0] * unit[:, 1] - a[:, 1] * unit[:, 0]
    inside = (d > 1e-3) & (d < RADIUS)
    # Left button (+1) pulls towards the cursor, right (−1) pushes away; never sideways.
    assert np.all(-mode * radial[inside] > 0)
    assert np.abs(tangential).max() < 1e-4 * STRENGTH
    magnitude = np.linalg.norm(a, axis=1)
    # The peak is the configured strength; nothing beyond the ring; a smooth fade into it.
    assert magnitude.max() == pytest.approx(STRENGTH, rel=1e-5)
    assert np.all(magnitude[d >= RADIUS] == 0.0)
    # Zero slope at the ring: 1% inside it, the force is down to a fraction of a percent.
    near_ring = (d > 0.99 * RADIUS) & (d < RADIUS)
    assert magnitude[near_ring].max() < 0.005 * STRENGTH
    assert np.abs(np.diff(magnitude)).max() < 0.05 * STRENGTH, "the force jumps somewhere"
    # Grabbed fluid is held: the inner half feels the full pull, and the very centre no kick.
    core = (d > 0.25 * RADIUS) & (d < 0.5 * RADIUS)
    assert magnitude[core].min() == pytest.approx(STRENGTH, rel=1e-5)
    assert magnitude[0] < 1e-3 * STRENGTH


def test_velocity_relative_to_the_cursor_is_damped(probes):
    probe = probes[2]
    cursor_velocity = [1.0, -0.5]
    grab(probe, 1.0, [0.5, 0.4], velocity=cursor_velocity)
    # Particles at the cursor (no pull there), moving in every direction.
    rng = np.random.default_rng(1)
    v = rng.normal(0.0, 2.0, (200, 2))
    a = probe(np.tile([0.5, 0.4], (200, 1)), v)
    relative = v - cursor_velocity
    np.testing.assert_allclose(a, -DAMPING * relative, rtol=1e-4, atol=1e-4)
    # Moving with the cursor, a particle feels nothing: it is carried, not braked.
    assert np.abs(probe([[0.5, 0.4]], [cursor_velocity])).max() < 1e-4


def test_inactive_force_is_zero(probes):
    probe = probes[2]
    probe.forcing.set(False)
    x, _ = ring_points([0.5, 0.4], np.linspace(0.0, RADIUS, 50))
    assert np.all(probe(x) == 0.0)


def test_3d_force_acts_around_the_ray_through_the_cursor(probes):
    probe = probes[3]
    camera, direction = np.array([0.2, 1.0, 2.0]), np.array([0.1, -0.4, -1.0])
    direction /= np.linalg.norm(direction)
    grab(probe, 1.0, camera.tolist(), direction.tolist())
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.5, 3.0, 300)  # in front of the camera, near and far
    side = rng.normal(size=(300, 3))
    side -= np.outer(side @ direction, direction)
    side /= np.linalg.norm(side, axis=1)[:, None]
    distance = rng.uniform(0.3, 0.9, 300) * RADIUS
    x = camera + depth[:, None] * direction + distance[:, None] * side
    a = probe(x)
    # Pulled straight towards the ray, never along it, the same at every depth.
    assert np.abs(a @ direction).max() < 1e-3 * STRENGTH
    towards = -(a * side).sum(1)
    assert np.all(towards > 0)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), towards, rtol=1e-4)
    far_from_ray = camera + 1.5 * direction + 1.2 * RADIUS * side[0]
    assert np.all(probe([far_from_ray]) == 0.0)


# --- a grab in a pool, through the window's pointer and the replay's frames ---------------------------
POOL = 0.24  # a 1 × 1 m box, 1.0 × 0.24 m of water at spacing 0.01 (2,400 particles)
LIFT = [0.5, 0.12], [0.5, 0.6]  # from inside the water to well above it
ABOVE = 0.4


class FlatView:
    """A window whose canvas is the 1 × 1 m box itself: cursor (u, v) is the world point (u, v)."""

    def screen_to_world(self, u, v):
        return [u, v]


class HandWindow:
    """The left button held, the cursor where the test puts it each frame."""

    def __init__(self):
        self.cursor, self.down = LIFT[0], {"LMB"}

    def get_cursor_pos(self):
        return self.cursor

    def is_pressed(self, *keys):
        return any(k in self.down for k in keys)


@pytest.fixture(scope="module", params=["muller03", "flip"])
def pool(request):
    from scenes import scene, simulation

    return simulation(scene(2, [{"lower": [0.0, 0.0], "upper": [1.0, POOL]}], fluid__spacing=0.01,
                            domain__upper=[1.0, 1.0], simulation__solver=request.param))


def drag_and_hold(sim, through_pointer: bool) -> tuple[int, int]:
    """A left drag straight up from inside the water in 0.074 s of simulated time (three times the
    speed the force carries fluid at: a hand in a window running in slow motion), then held still
    until t = 1 s. Returns the particles in the inner half of the ring at the start and those above
    ABOVE at the end. through_pointer=False is the control: the cursor's path given to the force as
    it is (as before the grab point chased the cursor)."""
    from taichi_sph.gui.controls import Panel
    from taichi_sph.gui.pointer import Pointer
    from taichi_sph.replay import apply_frame

    sim.reset()
    dt = sim.config["simulation"]["dt"]
    steps = max(1, round(0.074 / 20 / dt))  # a drag of 20 frames, or of 0.074 s in steps of dt
    frames = round(0.074 / (steps * dt))
    pointer, window, panel = Pointer(sim, FlatView()), HandWindow(), Panel(400, 300)
    panel.visible = False
    start, end = np.array(LIFT[0]), np.array(LIFT[1])
    x = sim.state()["x"]
    inner = int((np.linalg.norm(x - start, axis=1) < 0.5 * pointer.radius).sum())
    frame, previous = 0, start
    while sim.time < 1.0:
        window.cursor = tuple(start + (end - start) * min(frame / frames, 1.0))
        mouse = pointer.update(window, panel, steps, dt, pressed=frame == 0)
        if not through_pointer:  # the cursor moved straight, at the speed the velocity is capped to
            velocity = np.array(window.cursor) - previous
            velocity *= min(1.0, pointer.max_speed * steps * dt / max(np.linalg.norm(velocity), 1e-12))
            mouse.update(origin=[list(previous), list(window.cursor)],
                         velocity=list(velocity / (steps * dt)))
            previous = np.array(window.cursor)
        apply_frame(sim, {"steps": steps, "mouse": mouse})
        frame += 1
    return inner, int((sim.state()["x"][:, 1] > ABOVE).sum())


def test_a_grab_lifts_the_water_under_its_inner_ring_whatever_the_solver(pool):
    inner, lifted = drag_and_hold(pool, through_pointer=True)
    assert inner > 80
    # All that the inner half held comes up and stays (the outer half holds some more): measured
    # 1.5 times it with either solver.
    assert inner < lifted < 2.5 * inner, (inner, lifted)
    # Control: a grab point that outruns the fluid leaves most of it behind.
    inner, dropped = drag_and_hold(pool, through_pointer=False)
    assert dropped < 0.5 * inner, (inner, dropped)

"""How many solver steps each window frame takes.

Auto: as many as fill each frame up to the target frame rate, and at least as long stepping as
drawing, so that where drawing alone takes most of a frame (software Vulkan, a big 3D scene) the
fluid still moves rather than only the frame counter; never more than real time. Where the machine
is fast enough the fluid then moves at its natural pace, elsewhere in slow motion, and the status
line says how slow. Fixed: exactly N per frame, for reproducible sessions and tests.
"""
import math

TARGET_FPS = 30.0
MAX_STEPS = 500
SMOOTHING = 0.15  # weight of the newest frame in the running averages


class Pacer:
    def __init__(self, fixed: int | None = None):
        self.fixed = fixed
        self.auto = fixed is None
        self.steps = fixed or 1
        self.step_seconds = None  # running average: one solver step
        self.frame_seconds = None  # running average: the whole frame
        self.sim_rate = 0.0  # simulated seconds per wall second

    def update(self, steps: int, step_seconds: float, frame_seconds: float, dt: float):
        """Learn from the frame just shown; choose the next frame's steps."""
        if frame_seconds > 0:
            self.frame_seconds = _average(self.frame_seconds, frame_seconds)
            self.sim_rate = _average(self.sim_rate, steps * dt / frame_seconds)
        if steps > 0:
            self.step_seconds = _average(self.step_seconds, step_seconds / steps)
            if self.auto:
                other = max(self.frame_seconds - self.step_seconds * steps, 0.0)
                budget = max(1.0 / TARGET_FPS - other, other)
                real_time = math.ceil(self.frame_seconds / dt)
                wanted = min(int(budget / self.step_seconds), real_time)
                # Grow gently (one slow frame must not stall the window), shrink at once.
                self.steps = max(1, min(wanted, int(self.steps * 1.25) + 1, MAX_STEPS))
        if not self.auto:
            self.steps = self.fixed

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_seconds if self.frame_seconds else 0.0


def _average(old, new):
    return new if old is None else (1.0 - SMOOTHING) * old + SMOOTHING * new


class SessionTiming:
    """The averages over a whole session, said on exit (the first frames compile: left out)."""

    SKIP = 10

    def __init__(self):
        self.frames, self.steps, self.sim_seconds, self.started = 0, 0, 0.0, None

    def frame(self, steps: int, dt: float):
        import time

        self.frames += 1
        if self.frames == self.SKIP:
            self.started = time.perf_counter()
        elif self.frames > self.SKIP:
            self.steps += steps
            self.sim_seconds += steps * dt

    def summary(self, particles: int) -> str:
        import time

        counted = self.frames - self.SKIP
        if counted <= 0:
            return f"{self.frames} frames"
        wall = time.perf_counter() - self.started
        return (f"{self.frames} frames; after the first {self.SKIP}: {counted / wall:.1f} FPS, "
                f"{self.steps / counted:.1f} steps per frame, "
                f"{particles * self.steps / wall / 1e6:.2f} M particle-steps/s, "
                f"{self.sim_seconds / wall:.3g}x real time")

"""How many solver steps each window frame takes, and what the status line says about the pace.

Auto: the fluid runs in real time, and the frames come at TARGET_FPS or faster where the machine
allows. Real time is kept by an accumulator (a fixed-step game loop): each frame owes the simulation
the wall time the last frame took, and takes the whole steps that fit in what is owed, carrying the
rest (so a step longer than a frame is taken every other frame, and the fluid never runs ahead of
real time). Where the machine cannot keep real time at TARGET_FPS, real time is kept down to
FLOOR_FPS; below that the fluid goes in slow motion instead, each frame stepping to fill a
FLOOR_FPS frame, and at least as long as it draws (where drawing alone takes most of a frame, as
with software Vulkan and a big 3D scene, the fluid still moves). A debt of up to CATCH_UP frames'
steps is carried, so a frame that comes late now and then (an X server's stall) is caught up over
the next ones; beyond that, in slow motion, what is owed is forgiven, not caught up later (forgiving
every late frame at once held the demo's window at 0.95x real time). Fixed: exactly N per frame, for
reproducible sessions and tests.

Where real time at TARGET_FPS does not fit, `shortfall()` says which part is short: stepping (the
steps a TARGET_FPS frame of real time needs take longer than the frame), drawing (drawing and
showing a frame, everything but the steps, does), or the two together, and by how much. Where the
steps run beside the drawing (gui/stepping.py), a frame takes the longer of the two, not their sum:
the steps may fill a whole FLOOR_FPS frame, and only one of the two parts can be short.
"""
import math
import time

TARGET_FPS = 60.0
FLOOR_FPS = 30.0
MAX_STEPS = 500
CATCH_UP = 2  # frames of affordable steps that a debt may hold: one slow frame is caught up, not lost
SMOOTHING = 0.15  # weight of the newest frame in the running averages


class Pacer:
    def __init__(self, fixed: int | None = None):
        self.fixed = fixed
        self.auto = fixed is None
        self.steps = fixed or 1
        self.step_seconds = None  # running average: one solver step
        self.frame_seconds = None  # running average: the whole frame
        self.other_seconds = None  # running average: the frame but its steps (drawing, showing, panel)
        self.sim_rate = 0.0  # simulated seconds per wall second
        self.owed = 0.0  # simulated seconds real time is ahead of the fluid
        self.overlapped = False  # the steps run beside the drawing
        self.warm = False  # past the first frame that stepped (which compiled)

    def update(self, steps: int, step_seconds: float, frame_seconds: float, dt: float,
               running: bool = True, drawing: float | None = None):
        """Learn from the frame just shown; choose the next frame's steps. `running`: False while
        paused (real time owes nothing then). `drawing`: where the steps ran beside the drawing,
        the seconds of the frame not spent waiting for them; None where the drawing came after."""
        self.overlapped = drawing is not None
        if not self.warm and steps > 0:
            # The first frame that steps compiled the solver's kernels and the renderer's (a second
            # or more): no measure of either. Averaged in, it held the demo's window to one step a
            # frame, in slow motion, for the 25 frames the average took to forget it.
            self.warm = True
            self.steps = self.fixed or 1
            return
        if frame_seconds > 0:
            self.frame_seconds = _average(self.frame_seconds, frame_seconds)
            other = drawing if self.overlapped else max(frame_seconds - step_seconds, 0.0)
            self.other_seconds = _average(self.other_seconds, other)
            self.sim_rate = _average(self.sim_rate, steps * dt / frame_seconds)
        if steps > 0:
            self.step_seconds = _average(self.step_seconds, step_seconds / steps)
        if not self.auto:
            self.steps = self.fixed
            return
        if self.step_seconds is None:  # nothing stepped yet (paused from the start): one step
            self.steps = 1
            return
        # Real time: what this frame's wall time adds to the debt, less what was stepped.
        self.owed = max(self.owed + frame_seconds - steps * dt, 0.0) if running else 0.0
        due = int(self.owed / dt + 1e-9)
        other = self.other_seconds
        # Slow motion: a FLOOR_FPS frame, and at least as long stepping as drawing.
        budget = max(1.0 / FLOOR_FPS - (0.0 if self.overlapped else other), other)
        affordable = max(1, int(budget / self.step_seconds))
        # Grow gently (one slow frame must not stall the window), shrink at once.
        self.steps = min(due, affordable, int(self.steps * 1.25) + 1, MAX_STEPS)
        if due > self.steps:  # short of real time: what the next frames cannot catch up is forgiven
            self.owed = min(self.owed, CATCH_UP * affordable * dt)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_seconds if self.frame_seconds else 0.0

    def shortfall(self, dt: float) -> str | None:
        """Which part keeps the window from real time at TARGET_FPS, and by how much; None where
        it fits (or nothing is known yet)."""
        if self.step_seconds is None or self.other_seconds is None:
            return None
        frame = 1.0 / TARGET_FPS
        stepping = self.step_seconds * frame / dt  # a TARGET_FPS frame's worth of real time
        drawing = self.other_seconds
        if (max if self.overlapped else sum)((stepping, drawing)) <= frame:
            return None
        ms = lambda s: f"{1e3 * s:.1f}"  # noqa: E731
        # Short lines: the panel is narrow.
        if drawing > frame:
            return f"drawing short: {ms(drawing)} ms > {ms(frame)}"
        if stepping > frame:
            return f"stepping short: {ms(stepping)} ms per {ms(frame)} ({stepping / frame:.1f}x)"
        return f"short {ms(stepping + drawing - frame)} ms: step {ms(stepping)} + draw {ms(drawing)}"


def _average(old, new):
    return new if old is None else (1.0 - SMOOTHING) * old + SMOOTHING * new


class SessionTiming:
    """The averages over a whole session, said on exit (the first frames compile: left out)."""

    SKIP = 10

    def __init__(self):
        self.frames, self.steps, self.sim_seconds, self.started = 0, 0, 0.0, None
        self.stepping = self.drawing = self.waiting = 0.0
        self.overlapped = False

    def frame(self, steps: int, dt: float, stepping: float = 0.0, drawing: float = 0.0,
              waiting: float | None = None):
        """A frame shown: its steps, and the seconds it spent stepping and drawing (showing too);
        where the steps ran beside the drawing, `waiting`: the seconds the window waited for them."""
        self.overlapped = waiting is not None
        self.frames += 1
        if self.frames == self.SKIP:
            self.started = time.perf_counter()
        elif self.frames > self.SKIP:
            self.steps += steps
            self.sim_seconds += steps * dt
            self.stepping += stepping
            self.drawing += drawing
            self.waiting += waiting or 0.0

    def summary(self, particles: int) -> str:
        counted = self.frames - self.SKIP
        if counted <= 0:
            return f"{self.frames} frames"
        wall = time.perf_counter() - self.started
        ms = lambda seconds: f"{1e3 * seconds / counted:.1f} ms"  # noqa: E731
        line = (f"{self.frames} frames; after the first {self.SKIP}: {counted / wall:.1f} FPS, "
                f"{self.steps / counted:.1f} steps per frame, "
                f"{particles * self.steps / wall / 1e6:.2f} M particle-steps/s, "
                f"{self.sim_seconds / wall:.3g}x real time; "
                f"per frame {ms(self.stepping)} stepping, {ms(self.drawing)} drawing")
        if self.overlapped:  # the steps ran beside the rest
            return f"{line}, {ms(self.waiting)} waiting for the steps, {ms(wall - self.drawing - self.waiting)} else"
        return f"{line}, {ms(wall - self.stepping - self.drawing)} else"

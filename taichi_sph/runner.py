"""`taichi-sph run`: one scene headless, with the outputs of docs/cli.md.

Outputs are written as the run goes, so that whatever stops it (the end, a divergence, Ctrl-C, a
cluster's SIGTERM) leaves valid files: stats.csv flushed per row, the MP4 closed, everything else
written to a temporary name and renamed into place. Ctrl-C is taken between steps, never in the middle
of a frame; a second Ctrl-C stops at once.
"""
import contextlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence

from .errors import Diverged, Interrupted, resource_text
from .io import files
from .io.outdir import OutputDir
from .progress import Progress

STATS_COLUMNS = ["frame", "step", "time", "kinetic_energy", "mean_density", "mean_density_error",
                 "max_density_error", "max_speed"]
CHUNK_STEPS = 20  # steps between looks at Ctrl-C and the progress bar


class FrameSchedule(Sequence):
    """The step at which each output frame is taken: frame k at t = k / fps, the first at t = 0.
    Computed per frame, never built as a list: a long run must not hold millions of them."""

    def __init__(self, dt: float, steps: int, fps: float):
        self.dt, self.steps, self.fps = dt, steps, fps
        self.count = math.floor(steps * dt * fps + 1e-6) + 1

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(self.count))]
        if k < 0:
            k += self.count
        if not 0 <= k < self.count:
            raise IndexError(k)
        return min(self.steps, round(k / (self.fps * self.dt)))


def frame_steps(cfg) -> FrameSchedule:
    sim = cfg["simulation"]
    return FrameSchedule(sim["dt"], sim["steps"], cfg["render"]["fps"])


class Outputs:
    """Everything `run` writes per frame."""

    def __init__(self, out: str, cfg, sim):
        self.out, self.cfg, self.sim = out, cfg, sim
        output, render = cfg["output"], cfg["render"]
        self.renderer = self.video = self.vtk = None
        self.choice_seconds = 0.0  # render.renderer = "auto": the frames drawn to choose one
        if output["video"] or output["frames"]:
            from .rendering.offscreen import make_renderer

            self.renderer = make_renderer(sim, render, cfg.source)
            self.choice_seconds = getattr(self.renderer, "choice_seconds", 0.0)
        for folder in ("frames", "states", "ply"):
            if output[folder]:
                os.makedirs(os.path.join(out, folder), exist_ok=True)
        if output["vtk"]:
            from .io.vtk import VtkSeries

            self.vtk = VtkSeries(os.path.join(out, "vtk"))
        self.stats = files.StatsWriter(os.path.join(out, "stats.csv"), STATS_COLUMNS + sim.stats_columns)
        self.images = None  # encodes and writes the frames (and meshes) while the simulation goes on
        self.meshes = None
        if output["mesh"]:
            from .io.mesh import MeshWriter

            os.makedirs(os.path.join(out, "meshes"), exist_ok=True)
            self.meshes = MeshWriter(os.path.join(out, "meshes"), cfg)
        if self.renderer is not None or self.meshes is not None:
            from .io.frame_pipeline import FrameWriter

            if output["video"]:
                from .io.video import VideoWriter

                self.video = VideoWriter(os.path.join(out, "video.mp4"), render["width"], render["height"],
                                         render["fps"])
            self.images = FrameWriter(self.video, os.path.join(out, "frames") if output["frames"] else None,
                                      meshes=self.meshes)
        self.frames = 0
        self.draw_seconds = 0.0  # drawing frames and reading them back, on the simulation's thread

    def frame(self, index: int, stats: dict):
        sim, output = self.sim, self.cfg["output"]
        self.stats.write({"frame": index, "step": sim.step_count, "time": sim.time, **stats})
        name = f"frame_{index:05d}"
        if self.renderer is not None:
            started = time.perf_counter()
            self.images.write(index, self.renderer.render())
            self.draw_seconds += time.perf_counter() - started
        if self.meshes is not None:
            self.images.write_mesh(index, sim.particles.x.to_numpy()[:sim.n])
        if output["states"] or output["vtk"] or output["ply"]:
            state = sim.state()
            if output["states"]:
                files.write_npz(os.path.join(self.out, "states", name + ".npz"), state)
            if self.vtk is not None:
                self.vtk.write(index, state)
            if output["ply"]:
                from .io.ply import ply_bytes

                files.write_bytes(os.path.join(self.out, "ply", name + ".ply"), ply_bytes(state))
        self.frames += 1

    def frame_cost(self) -> dict:
        """What frames cost the run, in seconds: drawing them (the simulation's thread), choosing the
        renderer, and the CPU time of the writer thread and of the encoder, which take cores from
        the solver. Read after close() (the encoder's time is known when it has exited)."""
        images = self.images
        return {"draw": self.draw_seconds, "renderer_choice": self.choice_seconds,
                "writer_cpu": images.worker_seconds if images else 0.0,
                "encoder_cpu": images.encoder_seconds if images else 0.0}

    def close(self):
        try:
            if self.images is not None:
                self.images.close()  # every queued frame written, the MP4 closed
        finally:
            if self.renderer is not None:
                self.renderer.close()
            self.stats.close()


class StopRequests:
    """SIGINT (Ctrl-C), SIGTERM (a cluster's time limit) and SIGHUP (the terminal closed) ask the run
    to stop at the next safe point; a second signal stops it at once, but only once: from `shield()`
    on (the shutdown that writes the outputs), any number of further signals are only noted, so they
    cannot cut short the summary, the final state or the MP4's index."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __enter__(self):
        self.signum = None
        self.shielded = self._raised = False
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.signum is not None and not (self.shielded or self._raised):
            self._raised = True
            raise Interrupted(signum)
        self.signum = self.signum or signum

    def shield(self):
        self.shielded = True

    @contextlib.contextmanager
    def deferred(self):
        """Within it a second signal is only noted, as in the shutdown: a frame's outputs (its stats
        row, image and state) are written whole or not at all, and the run stops at the next check.
        (Raised between the stats row and the image, it left stats.csv a frame the MP4 lacked.)"""
        shielded, self.shielded = self.shielded, True
        try:
            yield
        finally:
            self.shielded = shielded

    def check(self):
        if self.signum is not None and not self.shielded:
            raise Interrupted(self.signum)

    def __exit__(self, *exc):
        if self.signum is not None:
            # Stopped by a signal: the process is on its way out with 128 + the signal. Further ones
            # are ignored until it has exited: the default handler (which Python's finalisation
            # puts back in place of ours) would kill it with that signal instead.
            for s in self._previous:
                signal.signal(s, signal.SIG_IGN)
            return
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def inject_fault(sim, fault: str):
    """debug.fault: break the state on purpose, to test what a divergence leaves behind."""
    dim = sim.dim
    if fault == "nan":
        sim.particles.v[0] = [float("nan")] * dim
    elif fault == "outside":
        upper = sim.config["domain"]["upper"]
        sim.particles.x[0] = [u + 1.0 for u in upper]


# What a run writes into its folder (outdir.py refuses any of these that its manifest does not list).
RUN_FILES = ("config.toml", "summary.json", "stats.csv", "video.mp4", "final_state.npz",
             "frames/frame_*.png", "states/frame_*.npz", "vtk/frame_*.vtp", "vtk/frames.pvd",
             "ply/frame_*.ply", "meshes/frame_*.ply")


def run(cfg, out: str, arch: str, quiet: bool = False, source=None, default_root: str | None = None,
        overwrite: bool = False) -> int:
    """`source`: an input source that drives the frames instead of the config's schedule (a replay
    of a window session, replay.py): `source.schedule(sim, outputs)` yields the step count at
    each output frame, having taken the steps itself, and `source.total_steps` is the last one.
    `default_root`: `out` is a default folder, which must lie inside this one (outdir.py).
    `overwrite`: replace what stands under the names a run writes, written by a run of ours or not
    (--overwrite)."""
    with OutputDir(out, RUN_FILES, default_root=default_root, overwrite=overwrite):
        return _run(cfg, out, arch, quiet, source)


def _run(cfg, out: str, arch: str, quiet: bool, source) -> int:
    files.write_text(os.path.join(out, "config.toml"), cfg.to_toml())
    from . import runtime

    actual = runtime.init(arch)
    from .simulation import Scene

    sim = Scene(cfg)
    started = time.perf_counter()
    outputs = Outputs(out, cfg, sim)
    total = cfg["simulation"]["steps"] if source is None else source.total_steps
    progress = Progress(total, label=cfg.name, quiet=quiet)
    status, code, message, stats = "ok", 0, None, {}
    failures = []  # what failed while closing: each step is still tried, the first error raised

    def attempt(step):
        try:
            step()
        except Exception as e:
            failures.append(e)

    # Signals stay deferred until the outputs are closed, so a Ctrl-C while closing cannot cut the MP4.
    with StopRequests() as stop:
        try:
            stats = (simulate(sim, outputs, progress, stop) if source is None
                     else replay(sim, outputs, progress, stop, source))
        except Diverged as e:
            status, code, message = "diverged", e.exit_code, str(e)
        except Interrupted as e:
            status, code = "interrupted", e.exit_code
            message = f"interrupted ({e}) at step {sim.step_count} (t = {sim.time:.6g} s)"
        except BaseException as e:
            status, message = "failed", _failure_text(e)
            raise
        finally:
            stop.shield()
            done = _done(sim) if source is None else sim.step_count
            attempt(lambda: progress.close(done, _progress_text(sim, cfg), work_unit="particle-steps"))
            attempt(outputs.close)
            wall = time.perf_counter() - started
            attempt(lambda: files.write_npz(os.path.join(out, "final_state.npz"), sim.state()))
            if failures and status == "ok":
                status, message = "failed", _failure_text(failures[0])
            attempt(lambda: files.write_json(os.path.join(out, "summary.json"),
                                             summary_of(sim, cfg, actual, outputs, wall, status, message,
                                                        stats)))
    if failures:
        raise failures[0]
    if code == 3:
        print(f"error: {message}", file=sys.stderr)
    elif code:
        print(message, file=sys.stderr)
    elif not quiet:
        print(f"wrote {out}/ ({outputs.frames} frames, {sim.step_count} steps, {wall:.1f} s)",
              file=sys.stderr)
    return code


def _failure_text(e: BaseException) -> str:
    if isinstance(e, (OSError, MemoryError)):
        return resource_text(e)
    return f"{type(e).__name__}: {e}"


def simulate(sim, outputs, progress, stop) -> dict:
    """Step to the end, writing each frame when its step comes; the last statistics."""
    if sim.solver.adaptive:
        return simulate_adaptive(sim, outputs, progress, stop)
    cfg = sim.config
    schedule, total = frame_steps(cfg), cfg["simulation"]["steps"]
    frame, stats = 0, {}
    while True:
        while frame < len(schedule) and schedule[frame] == sim.step_count:
            stats = _frame(sim, outputs, frame, stop)
            frame += 1
        if sim.step_count >= total:
            break
        target = schedule[frame] if frame < len(schedule) else total
        sim.advance(min(target - sim.step_count, CHUNK_STEPS))
        _update(sim, progress)
        stop.check()
    return stats if schedule[-1] == sim.step_count else sim.check()


def simulate_adaptive(sim, outputs, progress, stop) -> dict:
    """The same for a solver that picks its own steps (dfsph): frame k when the time is k/fps, on which
    the solver lands a step, and the end at simulation.duration; or, for a run counted in steps
    (simulation.steps given), at that step, with the frames up to the time it reached."""
    cfg = sim.config
    fps, duration = cfg["render"]["fps"], cfg["simulation"]["duration"]
    last = cfg["simulation"]["steps"] if "simulation.duration" in cfg.derived else None
    stats = {}
    for frame in range(len(frame_steps(cfg))):
        t = frame / fps
        sim.advance_to(t, last)
        if t - sim.time > 1e-6 * cfg["simulation"]["dt"]:
            break  # the steps ran out before this frame's time
        stats = _frame(sim, outputs, frame, stop)
        _update(sim, progress)
        stop.check()
    end = duration if last is None else math.inf
    if sim.time < end and (last is None or sim.step_count < last):
        sim.advance_to(end, last)
        stats = sim.check()
    return stats


def _frame(sim, outputs, index: int, stop) -> dict:
    debug = sim.config["debug"]
    if debug["fault"] != "none" and sim.step_count >= debug["fault_step"]:
        inject_fault(sim, debug["fault"])
    stats = sim.check()
    with stop.deferred():
        outputs.frame(index, stats)
    return stats


def _update(sim, progress):
    progress.update(_done(sim), _progress_text(sim, sim.config), work=sim.n * sim.step_count,
                    work_unit="particle-steps")


def _done(sim) -> float:
    """Progress in steps; for an adaptive solver, in steps of simulation.dt (its longest) so far."""
    return sim.time / sim.config["simulation"]["dt"] if sim.solver.adaptive else sim.step_count


def replay(sim, outputs, progress, stop, source) -> dict:
    """Frames as a recorded window session dictates them: the source steps, we write each frame."""
    stats = {}
    for index, _ in enumerate(source.schedule(sim, outputs)):
        stats = sim.check()
        with stop.deferred():
            outputs.frame(index, stats)
        progress.update(sim.step_count, _progress_text(sim, sim.config), work=sim.n * sim.step_count,
                        work_unit="particle-steps")
        stop.check()
    return stats


def _progress_text(sim, cfg) -> str:
    if sim.solver.adaptive:
        return f"t = {sim.time:.3f}/{cfg['simulation']['duration']:g} s  step {sim.step_count}"
    return f"t = {sim.time:.3f} s  step {sim.step_count}/{cfg['simulation']['steps']}"


def summary_of(sim, cfg, arch, outputs, wall, status, message, stats) -> dict:
    summary = {
        "status": status,
        "particles": sim.n,
        "steps": sim.step_count,
        "sim_time": sim.time,
        "wall_seconds": wall,
        "particle_steps_per_second": sim.n * sim.step_count / wall if wall > 0 else 0.0,
        "dim": cfg.dim,
        "solver": cfg["simulation"]["solver"],
        "arch": arch,
        "frames": outputs.frames,
        "renderer": outputs.renderer.name if outputs.renderer else None,
        "frame_seconds": sum(outputs.frame_cost().values()),  # what video and frames cost the run
        "frame_cost": outputs.frame_cost(),
        "renderer_ms": getattr(outputs.renderer, "measured_ms", None),  # auto: what each renderer took
        "renderer_choice": getattr(outputs.renderer, "choice", None),  # auto: "measured" or "remembered"
        "config": cfg.source,
        "final": {k: v for k, v in stats.items() if k != "problem"},
    }
    if outputs.meshes is not None:  # what the surface meshes cost the output worker
        m = outputs.meshes
        summary["meshes"] = {"written": m.written, "failed": outputs.images.mesh_failures,
                             "seconds": m.seconds, "seconds_per_mesh": m.seconds / m.written if m.written else None}
    if message:
        summary["message"] = message
    return summary

"""`taichi-sph run`: one scene headless, with the outputs of CONTRACT.md.

Outputs are written as the run goes, so that whatever stops it (the end, a divergence, Ctrl-C) leaves
valid files: stats.csv flushed per row, the MP4 closed, JSON and NPZ renamed into place.
"""
import math
import os
import sys
import time

from . import runtime
from .errors import Diverged, UserError
from .io import files

STATS_COLUMNS = ["frame", "step", "time", "kinetic_energy", "mean_density", "mean_density_error",
                 "max_density_error", "max_speed"]


def frame_steps(cfg) -> list[int]:
    """The step at which each output frame is taken: frame k at t = k / fps, the first at t = 0."""
    sim = cfg["simulation"]
    dt, steps, fps = sim["dt"], sim["steps"], cfg["render"]["fps"]
    count = math.floor(steps * dt * fps + 1e-6) + 1
    return [min(steps, round(k / (fps * dt))) for k in range(count)]


def prepare_out_dir(path: str) -> str:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise UserError(f"cannot create the output folder: {e.strerror}", source=path) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError("the output folder is not writable", source=path)
    return path


class Outputs:
    """Everything `run` writes per frame."""

    def __init__(self, out: str, cfg, sim):
        self.out, self.cfg, self.sim = out, cfg, sim
        output, render = cfg["output"], cfg["render"]
        self.renderer = None
        self.video = None
        if output["video"] or output["frames"]:
            from .render.offscreen import OffscreenRenderer

            self.renderer = OffscreenRenderer(sim, render["width"], render["height"], render["color_by"])
        if output["video"]:
            from .io.video import VideoWriter

            self.video = VideoWriter(os.path.join(out, "video.mp4"), render["width"], render["height"],
                                     render["fps"])
        for folder, wanted in (("frames", output["frames"]), ("states", output["states"])):
            if wanted:
                os.makedirs(os.path.join(out, folder), exist_ok=True)
        self.stats = files.StatsWriter(os.path.join(out, "stats.csv"), STATS_COLUMNS)
        self.frames = 0

    def frame(self, index: int, stats: dict):
        sim, output = self.sim, self.cfg["output"]
        self.stats.write({"frame": index, "step": sim.step_count, "time": sim.time, **stats})
        if self.renderer is not None:
            image = self.renderer.render()
            if self.video is not None:
                self.video.write(image)
            if output["frames"]:
                import imageio.v3 as iio

                iio.imwrite(os.path.join(self.out, "frames", f"frame_{index:05d}.png"), image)
        if output["states"]:
            files.write_npz(os.path.join(self.out, "states", f"frame_{index:05d}.npz"), sim.state())
        self.frames += 1

    def close(self):
        if self.video is not None:
            self.video.close()
        self.stats.close()


def run(cfg, out: str, arch: str, quiet: bool = False, source=None) -> int:
    """`source`: an input source that drives the frames instead of the config's schedule (a replay
    of a window session, gui/replay.py): `source.schedule(sim, outputs)` yields the step count at
    each output frame, having taken the steps itself, and `source.total_steps` is the last one."""
    out = prepare_out_dir(out)
    files.write_text(os.path.join(out, "config.toml"), cfg.to_toml())
    actual = runtime.init(arch)
    from .simulation import Simulation

    sim = Simulation(cfg)
    started = time.perf_counter()
    outputs = Outputs(out, cfg, sim)
    status, code, message = "ok", 0, None
    schedule = frame_steps(cfg) if source is None else source.schedule(sim, outputs)
    total = cfg["simulation"]["steps"] if source is None else source.total_steps
    try:
        for index, step in enumerate(schedule):
            sim.advance(step - sim.step_count)
            outputs.frame(index, sim.check())
            if not quiet:
                _progress(sim, total, started)
        sim.advance(total - sim.step_count)
        sim.check()
    except Diverged as e:
        status, code, message = "diverged", e.exit_code, str(e)
        print(f"error: {message}", file=sys.stderr)
    except KeyboardInterrupt:
        status, code, message = "interrupted", 130, f"interrupted at step {sim.step_count}"
        print(message, file=sys.stderr)
    finally:
        outputs.close()
        wall = time.perf_counter() - started
        files.write_npz(os.path.join(out, "final_state.npz"), sim.state())
        summary = {
            "status": status,
            "particles": sim.n,
            "steps": sim.step_count,
            "sim_time": sim.time,
            "wall_seconds": wall,
            "particle_steps_per_second": sim.n * sim.step_count / wall if wall > 0 else 0.0,
            "dim": cfg.dim,
            "solver": cfg["simulation"]["solver"],
            "arch": actual,
            "frames": outputs.frames,
            "config": cfg.source,
        }
        if message:
            summary["message"] = message
        files.write_json(os.path.join(out, "summary.json"), summary)
    if not quiet and code == 0:
        print(f"\nwrote {out}/ ({outputs.frames} frames, {sim.step_count} steps, {wall:.1f} s)",
              file=sys.stderr)
    return code


def _progress(sim, total: int, started: float):
    done = sim.step_count / max(total, 1)
    wall = time.perf_counter() - started
    eta = wall / done - wall if done > 0 else 0.0
    print(f"\r{100 * done:5.1f}%  t = {sim.time:.3f} s  step {sim.step_count}/{total}  ETA {eta:.0f} s",
          end="", file=sys.stderr, flush=True)

"""Milliseconds per frame of each renderer, on one simulation state, in one process.

    .venv/bin/python benchmarks/frames.py [CONFIG ...] [--steps N] [--reps R] [--reference REV]
                                          [--set KEY=VALUE ...] [--arch cpu] [--no-ggui] [--json FILE]
    .venv/bin/python benchmarks/frames.py --whole-run [CONFIG] [--set KEY=VALUE ...] [--rounds R]

`--whole-run`: what frames cost a whole `run` (issue 22: a 3D dam break of 30k particles, muller03,
0.5 s at 60 fps, 31 frames; the default): the run with video and without, alternated R times after
one untimed run (the kernel cache warm, auto's renderer choice made and remembered), each time's
wall seconds and its summary's frame_seconds; frames' share of the run is (with − without) / with,
of the best of each.

For each config: advance N steps (so the fluid has spread and splashed), then draw the same state
with every renderer (and the software renderer's surface style), R rounds interleaved (each
round draws one frame with each renderer), and report the best and the median frame time of a frame
as the window takes it (the software renderer's drawn and copied into GGUI's canvas format, GGUI's
offscreen drawn and read back). The reference is the software renderer as committed at REV (default
`main`; or a file of another version), loaded into this same process: on a shared machine, only a
comparison in one process, interleaved, sees the same load; in 2D also REV's surface style (its
water.py, drawn by its renderer), the surface rows' reference. The reference's frames are also
compared pixel by pixel with the current ones (max and mean absolute difference over the RGB
channels, and the share of pixels that differ by more than 8 levels in any channel). `CPU` is the median CPU time a frame took, all threads
together: on a machine loaded by others, CPU / cores is nearer what a quiet machine's frame takes
than the wall time.
"""
import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def reference_module(rev: str, file: str, required: bool = True):
    """rendering/`file` at git revision `rev` (or in file `rev`), as a module of this package (its
    relative imports then find the current ggui.py and obstacle_mesh.py); None where `rev` has no such
    file and it is not `required`."""
    if os.path.isfile(rev):  # a file of another version, e.g. one being tried out
        source = Path(rev).read_text()
    else:
        # The package was taichi_sph/render/ before it was taichi_sph/rendering/.
        shown = [subprocess.run(["git", "show", f"{rev}:taichi_sph/{package}/{file}"], cwd=ROOT,
                                capture_output=True, text=True) for package in ("rendering", "render")]
        found = [r for r in shown if r.returncode == 0]
        if not found:
            if not required:
                return None
            raise SystemExit(f"no {file} at {rev}: {shown[-1].stderr.strip()}")
        source = found[0].stdout
    # Taichi reads a kernel's source back from its file, so the old module must be a real file.
    stem = Path(file).stem
    path = Path(tempfile.mkdtemp()) / f"{stem}_reference.py"
    path.write_text(source)
    name = f"taichi_sph.rendering._{stem}_reference"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "taichi_sph.rendering"
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def reference_renderer(rev: str):
    """The SoftwareRenderer class of software.py at git revision `rev` (or in file `rev`)."""
    return reference_module(rev, "software.py").SoftwareRenderer


def timed(renderer):
    """Wall seconds for a frame as the window takes it (the software renderer's drawn and copied into
    the canvas's format: it draws the same state each time, so the tiles the fluid leaves in a moving
    frame are drawn once more there; GGUI's offscreen drawn and read back), and the CPU seconds the
    process spent on it (all threads: on a loaded machine, CPU seconds / cores bounds what the frame
    would take on a quiet one)."""
    import taichi as ti

    c, t = time.process_time(), time.perf_counter()
    if hasattr(renderer, "to_display"):
        renderer.draw()
        renderer.to_display()
    else:
        renderer.render()
    ti.sync()
    return time.perf_counter() - t, time.process_time() - c


def compare(a: np.ndarray, b: np.ndarray) -> dict:
    d = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return {"max": int(d.max()), "mean": float(d.mean()), "over_8": float((d.max(axis=2) > 8).mean())}


def whole_run(config: str, sets: list, rounds: int, json_path: str | None):
    base = ["--set", "simulation.duration=0.5", "--set", "render.fps=60"] + [a for kv in sets for a in ("--set", kv)]
    out = tempfile.mkdtemp()

    def run(video: bool) -> dict:
        folder = os.path.join(out, f"video-{video}")
        subprocess.run([sys.executable, "-m", "taichi_sph", "run", config, "--out", folder, "--quiet",
                        "--set", f"output.video={str(video).lower()}", *base], check=True, cwd=ROOT)
        summary = json.loads(Path(folder, "summary.json").read_text())
        return {"run_wall": summary["wall_seconds"], "frames": summary["frames"],
                "frame_seconds": summary["frame_seconds"], "frame_cost": summary.get("frame_cost"),
                "renderer": summary["renderer"], "particles": summary["particles"]}

    # Compiles (the kernel cache), and lets render.renderer = "auto" time and remember its choice,
    # as a first run of this size on a machine does (later runs take the remembered one).
    first = run(True)
    print(f"  first run (untimed): renderer choice {first['frame_cost']['renderer_choice']:.2f} s", flush=True)
    rows = {True: [], False: []}
    for _ in range(rounds):
        for video in (True, False):
            rows[video].append(run(video))
            r = rows[video][-1]
            print(f"  video={video!s:5s} run {r['run_wall']:6.1f} s  frames {r['frames']}  frame_seconds "
                  f"{r['frame_seconds']:.2f}  {r['frame_cost']}", flush=True)
    with_video = min(rows[True], key=lambda r: r["run_wall"])
    without = min(rows[False], key=lambda r: r["run_wall"])
    share = (with_video["run_wall"] - without["run_wall"]) / with_video["run_wall"]
    print(f"{config}: {with_video['particles']} particles, {with_video['frames']} frames "
          f"({with_video['renderer']}): {with_video['run_wall']:.1f} s with video, {without['run_wall']:.1f} s "
          f"without: frames {100 * share:.1f}% of the run; summary's frame_seconds "
          f"{with_video['frame_seconds']:.2f} s ({100 * with_video['frame_seconds'] / with_video['run_wall']:.1f}%)")
    if json_path:
        Path(json_path).write_text(json.dumps({"first": first, "with_video": rows[True], "without": rows[False],
                                               "share": share}, indent=2) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("configs", nargs="*")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--reference", default="main")
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--no-ggui", action="store_true", help="leave GGUI (Vulkan) out")
    ap.add_argument("--save", help="folder for each renderer's frame as PNG")
    ap.add_argument("--json", help="write the results to this file too")
    ap.add_argument("--whole-run", action="store_true", help="what frames cost a whole run (see above)")
    ap.add_argument("--rounds", type=int, default=2, help="--whole-run: runs with and without video")
    args = ap.parse_args()
    if args.whole_run:
        whole_run((args.configs or ["configs/dam_break_3d.toml"])[0], args.sets, args.rounds, args.json)
        return

    from taichi_sph import runtime
    from taichi_sph.config import load
    from taichi_sph.rendering.software import SoftwareRenderer
    from taichi_sph.simulation import Scene

    runtime.init(args.arch)
    args.configs = args.configs or ["configs/dam_break_3d.toml", "configs/dam_break_2d.toml"]
    Reference = reference_renderer(args.reference)
    water = None if os.path.isfile(args.reference) else reference_module(args.reference, "water.py", required=False)
    results = []
    for path in args.configs:
        cfg = load(path, args.sets)
        sim = Scene(cfg)
        sim.advance(args.steps)
        r = cfg["render"]
        size = (sim, r["width"], r["height"], r["color_by"])
        renderers = {"software": SoftwareRenderer(*size), f"software@{args.reference}": Reference(*size)}
        for rd in renderers.values():
            rd.view.style = "particles"  # whatever the config's style: these rows are the particles'
        renderers["software surface"] = SoftwareRenderer(*size)
        renderers["software surface"].view.style = "surface"
        if sim.dim == 2 and water is not None:  # the revision's 2D surface, drawn by its own renderer
            old = renderers[f"software surface@{args.reference}"] = Reference(*size)
            old.view.style = "surface"
            old.water = water.Water2D(old)
        if not args.no_ggui:
            from taichi_sph.rendering.offscreen import OffscreenRenderer, VulkanUnavailable

            try:
                renderers["ggui"] = OffscreenRenderer(*size)
            except VulkanUnavailable as e:
                print(f"note: no GGUI here ({e})", file=sys.stderr)
        times = {name: [] for name in renderers}
        cpu = {name: [] for name in renderers}
        for rd in renderers.values():  # compiles, first frames
            timed(rd)
        images = {name: rd.render() for name, rd in renderers.items()}
        for _ in range(args.reps):
            for name, rd in renderers.items():
                wall, used = timed(rd)
                times[name].append(wall)
                cpu[name].append(used)
        ref = f"software@{args.reference}"
        surface_ref = f"software surface@{args.reference}"
        case = {"config": path, "particles": sim.n, "dim": sim.dim, "size": [r["width"], r["height"]],
                "renderers": {}}
        for name, ts in times.items():
            best, median = min(ts), statistics.median(ts)
            # The surface rows against the revision's surface where it is drawn, the rest against its particles.
            against = surface_ref if "surface" in name and surface_ref in times else ref
            case["renderers"][name] = {"best_ms": 1e3 * best, "median_ms": 1e3 * median,
                                       "cpu_ms": 1e3 * statistics.median(cpu[name]),
                                       "reference_over_this": min(times[against]) / best}
        case["software_vs_reference"] = compare(images["software"], images[ref])
        if surface_ref in images:
            case["surface_vs_reference"] = compare(images["software surface"], images[surface_ref])
        results.append(case)
        print(f"{path}: {sim.n} particles, {sim.dim}D, {r['width']}x{r['height']}, best of {args.reps}")
        for name, c in case["renderers"].items():
            print(f"  {name:24s} {c['best_ms']:8.1f} ms (median {c['median_ms']:.1f}, CPU {c['cpu_ms']:.1f})  "
                  f"{c['reference_over_this']:6.2f}x the reference's speed")
        for what in ("software", "surface"):
            if f"{what}_vs_reference" in case:
                d = case[f"{what}_vs_reference"]
                print(f"  {what} vs reference: max |diff| {d['max']}, mean {d['mean']:.4f}, "
                      f"{100 * d['over_8']:.3f}% of pixels differ by more than 8")
        if args.save:
            import imageio.v3 as iio

            os.makedirs(args.save, exist_ok=True)
            for name, image in images.items():
                iio.imwrite(os.path.join(args.save, f"{Path(path).stem}-{name.replace('@', '_at_')}.png"), image)
        for rd in renderers.values():
            rd.close()
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

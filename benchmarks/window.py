"""The live window's pace under Xvfb: frame rate, x real time, and milliseconds stepping and drawing.

    .venv/bin/python benchmarks/window.py [--rows 2d,3d-flip] [--frames 300] [--rounds 1]
                                          [--reference REV] [--serial] [--json FILE]

Each row is `taichi-sph view CONFIG --max-frames N` in a private Xvfb (with Mesa's lavapipe for
GGUI), as a person would run it; the figures are the averages `view` prints on exit (after its first
10 frames, which compile). Rows: `2d` the demo (configs/dam_break_2d.toml, flip, 10k particles),
`3d-flip` configs/dam_break_3d.toml with simulation.solver = "flip" (30k), `3d-flip-surface` the same
drawn as the water's surface (render.style = "surface", what W switches to). `--reference REV` runs
each row also from the tree at git revision REV (extracted to a temporary folder, imported first),
alternating with the current tree, so that both see the same load: on a shared machine only
interleaved runs compare. `--serial` runs each row also with TAICHI_SPH_WINDOW_LOOP=serial (the
window steps in its own process, before it draws: gui/stepping.py), alternating likewise. A
revision whose `view` does not print its stepping and drawing shows "-" there. Prints a Markdown
table (the README's).
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROWS = {  # name: (config, --set overrides)
    "2d": ("configs/dam_break_2d.toml", []),
    "3d-flip": ("configs/dam_break_3d.toml", ['simulation.solver="flip"']),
    "3d-flip-surface": ("configs/dam_break_3d.toml", ['simulation.solver="flip"', 'render.style="surface"']),
}
SUMMARY = re.compile(r"(?P<frames>\d+) frames; after the first \d+: (?P<fps>[\d.]+) FPS, "
                     r"(?P<steps>[\d.]+) steps per frame, (?P<msteps>[\d.]+) M particle-steps/s, "
                     r"(?P<rate>[\d.e+-]+)x real time"
                     r"(?:; per frame (?P<stepping>[\d.]+) ms stepping, (?P<drawing>[\d.]+) ms drawing)?")


def start_xvfb():
    """A private X server; returns (process, environment for its clients)."""
    for tool in ("Xvfb", "xdotool"):
        if shutil.which(tool) is None:
            sys.exit(f"error: {tool} not found (apt-get install xvfb xdotool)")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1920x1080x24", "-nolisten",
                             "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    env = dict(os.environ, DISPLAY=f":{number}", XDG_RUNTIME_DIR=tempfile.mkdtemp(prefix="window-bench-"))
    for _ in range(60):
        if subprocess.run(["xdotool", "getdisplaygeometry"], env=env, capture_output=True).returncode == 0:
            break
        time.sleep(0.5)
    return proc, env


def extract(rev: str) -> Path:
    """The tree at git revision `rev`, in a temporary folder."""
    folder = Path(tempfile.mkdtemp(prefix="window-bench-ref-"))
    archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def run_view(tree: Path, row: str, frames: int, env: dict, serial: bool = False) -> dict:
    config, sets = ROWS[row]
    cmd = [sys.executable, "-m", "taichi_sph", "view", config, "--max-frames", str(frames)]
    for s in sets:
        cmd += ["--set", s]
    env = dict(env, PYTHONPATH=str(tree))  # this tree's package first, whatever is installed
    if serial:
        env["TAICHI_SPH_WINDOW_LOOP"] = "serial"
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=1800)
    match = SUMMARY.search(out.stderr)
    if out.returncode != 0 or not match:
        raise RuntimeError(f"{' '.join(cmd)} (in {tree}) exited {out.returncode}:\n{out.stderr[-2000:]}")
    result = {k: float(v) for k, v in match.groupdict().items() if v is not None}
    renderer = re.search(r"^renderer: .*$", out.stderr, re.M)
    result["renderer"] = renderer.group(0) if renderer else ""
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=1, help="runs of each row (and version), interleaved")
    ap.add_argument("--reference", help="also run the tree at this git revision, alternating")
    ap.add_argument("--serial", action="store_true", help="also run the serial loop, alternating")
    ap.add_argument("--json", help="write the results to this file too")
    args = ap.parse_args()
    rows = args.rows.split(",")
    for row in rows:
        if row not in ROWS:
            sys.exit(f"error: --rows: unknown row {row!r}: expected some of {', '.join(ROWS)}")
    trees = {"this tree": (ROOT, False)}
    if args.serial:
        trees["this tree, serial loop"] = (ROOT, True)
    if args.reference:
        trees[args.reference] = (extract(args.reference), False)
    xvfb, env = start_xvfb()
    results = []
    try:
        for _ in range(args.rounds):
            for row in rows:
                for name, (tree, serial) in trees.items():
                    r = run_view(tree, row, args.frames, env, serial)
                    results.append({"row": row, "tree": name, **r})
                    print(f"{row} ({name}): {r}", file=sys.stderr, flush=True)
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=30)
        for tree, _ in trees.values():
            if tree != ROOT:
                shutil.rmtree(tree, ignore_errors=True)
    ms = lambda r, k: f"{r[k]:.1f}" if k in r else "-"  # noqa: E731
    print(f"| scene | tree | FPS | x real time | steps/frame | ms stepping | ms drawing | renderer |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        config, sets = ROWS[r["row"]]
        scene = config + "".join(f" --set {s}" for s in sets)
        print(f"| `{scene}` | {r['tree']} | {r['fps']:.1f} | {r['rate']:.2f} | {r['steps']:.2f} | "
              f"{ms(r, 'stepping')} | {ms(r, 'drawing')} | {r['renderer'].removeprefix('renderer: ')} |")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()

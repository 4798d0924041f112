"""The Python API in a plain script: load a scene, run it, tilt its gravity halfway through (a live
key, as a slider of the window would), then save a frame and the state.

    .venv/bin/python apps/api_example.py [CONFIG] [--until SECONDS] [--tilt DEGREES] [--out DIR]

The same calls work in a notebook: apps/api_example.ipynb.
"""
import argparse
import math
import os
import sys

import imageio.v3 as iio
import numpy as np

import taichi_sph


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default="configs/dam_break_2d.toml")
    parser.add_argument("--until", type=float, default=1.0, help="simulated seconds (default 1)")
    parser.add_argument("--tilt", type=float, default=20.0, help="gravity tilt halfway (degrees)")
    parser.add_argument("--out", default="output/api_example", help="folder for frame.png, state.npz")
    args = parser.parse_args(argv)
    try:
        sim = taichi_sph.load(args.config)
    except taichi_sph.UserError as e:  # the message is the command line's `error:` text
        print(f"error: {e}", file=sys.stderr)
        return 2
    with sim:
        sim.advance_to(args.until / 2)
        g = sim.get("simulation.gravity")
        a = math.radians(args.tilt)
        sim.set("simulation.gravity", [g[0] * math.cos(a) - g[1] * math.sin(a),
                                       g[0] * math.sin(a) + g[1] * math.cos(a), *g[2:]])
        sim.advance_to(args.until)
        stats = sim.check()  # raises taichi_sph.Diverged if the state blew up
        state = sim.state()
        speed = np.linalg.norm(state["v"], axis=1)
        print(f"t = {sim.time:.3f} s after {sim.step_count} steps: {sim.n} particles, max speed "
              f"{speed.max():.3f} m/s, mean compression {stats['mean_density_error']:.3%}")
        os.makedirs(args.out, exist_ok=True)
        iio.imwrite(os.path.join(args.out, "frame.png"), taichi_sph.render(sim, 640, 360))
        np.savez(os.path.join(args.out, "state.npz"), **state)
        print(f"wrote {args.out}/frame.png and state.npz")
    return 0


if __name__ == "__main__":
    sys.exit(main())

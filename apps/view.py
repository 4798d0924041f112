"""The live window: `python apps/view.py [CONFIG] [--set KEY=VALUE]...`, the same as `taichi-sph view`."""
import sys

from taichi_sph.cli import main

if __name__ == "__main__":
    sys.exit(main(["view", *sys.argv[1:]]))

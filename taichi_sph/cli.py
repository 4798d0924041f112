"""The `taichi-sph` command line (docs/cli.md): parsing, dispatch, and exit codes.

Commands are thin: each parses its flags, loads the config and hands over to its module.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

from .display import imgui_ini_kept
from .errors import RESOURCE_EXIT, Diverged, Interrupted, UserError, is_allocation_failure, resource_text
from .paths import DEFAULT_CONFIG, find_config



class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is the one `error:` line of docs/cli.md (exit 2)."""

    def error(self, message):
        raise UserError(f"{message} (see `{self.prog} --help`)", source=self.prog)


def _add_set(p):
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key with a TOML value, e.g. --set fluid.viscosity=0.2")


def _path(text: str) -> str:
    """A path argument: an empty one is refused, never taken as 'the default' (argparse's error)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r} (it holds a null byte)")
    return text


def _add_overwrite(p, what: str):
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace files under the names {what} writes even where no taichi-sph run "
                        f"wrote them (by default such a folder is refused)")


def _add_arch(p):
    from .config.keys import ARCHS

    p.add_argument("--arch", choices=ARCHS, help="Taichi backend (default: simulation.arch, else cpu)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="taichi-sph", description="Particle-based fluids (SPH) in Taichi: a live "
                     "window, headless runs to PNG/MP4, sweeps and benchmarks.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("run", help="run one scene headless and write its outputs")
    p.add_argument("config", type=_path, help="scene TOML file")
    p.add_argument("--out", type=_path, help="output folder (default: output/<config name>/)")
    _add_overwrite(p, "a run")
    p.add_argument("--steps", type=int, help="time steps to take (overrides simulation.steps/duration)")
    _add_set(p)
    _add_arch(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--replay", type=_path, metavar="FILE", help="play back a session recorded with "
                   "`view --record-input FILE` (one output frame per window frame)")

    p = sub.add_parser("view", help="the live window: play with the fluid using the mouse")
    p.add_argument("config", type=_path, nargs="?", help=f"scene TOML file (default: {DEFAULT_CONFIG})")
    _add_set(p)
    _add_arch(p)
    p.add_argument("--max-frames", type=int, metavar="N", help="close the window after N frames")
    p.add_argument("--save-state", type=_path, metavar="FILE.npz",
                   help="write the final state on exit (the arrays of final_state.npz)")
    p.add_argument("--record", type=_path, metavar="FILE.mp4", help="record what the window shows to an MP4")
    _add_overwrite(p, "--record, --save-state or --record-input")
    p.add_argument("--record-input", type=_path, metavar="FILE",
                   help="record the session's inputs, for `run CONFIG --replay FILE`")
    p.add_argument("--substeps", type=int, metavar="N",
                   help="solver steps per frame (default: as many as keep about 30 FPS, at most "
                        "real time)")

    p = sub.add_parser("batch", help="a parameter sweep: many runs, in parallel, resumable")
    p.add_argument("sweep", type=_path, help="sweep TOML file (base = scene file, [sweep] key = [values])")
    p.add_argument("--out", type=_path, help="output folder (default: output/<sweep name>/)")
    _add_overwrite(p, "a sweep or its runs")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each a process (default 1)")
    p.add_argument("--shard", metavar="I/N", help="run only runs I, I+N, I+2N, ... (0 <= I < N)")
    _add_arch(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("check", help="validate a config and print it fully resolved as TOML")
    p.add_argument("config", type=_path, help="scene TOML file")
    _add_set(p)

    p = sub.add_parser("bench", help="time solver steps (JIT and warm-up excluded, rendering off)")
    p.add_argument("config", type=_path, nargs="?", help=f"scene TOML file (default: {DEFAULT_CONFIG})")
    p.add_argument("--steps", type=int, default=200, help="timed steps (default 200)")
    p.add_argument("--warmup", type=int, default=20, help="untimed steps first, at least 1: the first "
                   "compiles the kernels (default 20)")
    p.add_argument("--repeat", type=int, default=1,
                   help="time this many blocks of --steps and report the fastest (default 1)")
    _add_set(p)
    _add_arch(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--profile", action="store_true", help="print Taichi's kernel profile too")

    p = sub.add_parser("validate", help="the dam break against Martin & Moyce (1952) and the "
                       "hydrostatic tank: error tables, plots and a report")
    p.add_argument("--out", type=_path, default="output/validation",
                   help="output folder (default: output/validation/)")
    _add_overwrite(p, "validate")
    p.add_argument("--solver", action="append", help="a solver to validate (repeatable; default: all)")
    p.add_argument("--boundary", action="append", help="a boundary.method (repeatable; default: all)")
    p.add_argument("--resolution", type=int, action="append", help="a/Δx of the dam break "
                   "(repeatable; default: 20, 40 and 80)")
    p.add_argument("--until", type=float, help="simulate the dam break to T = t√(2g/a) (default 9.5)")
    p.add_argument("--quick", action="store_true", help="a/20 only, to T = 3.8 (the size CI runs)")
    _add_arch(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # Taichi prints a banner on import to stdout, where `check` and `bench --json` put their output.
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
    try:
        args = build_parser().parse_args(argv)
        return dispatch(args)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    except Diverged as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    except Interrupted as e:
        print(f"interrupted ({e})", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Whoever read our stdout went away (`check ... | head`): say nothing, and let the exit not
        # try to flush into the closed pipe either.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except (OSError, MemoryError) as e:
        # A full disk, a lost permission, a read-only file system, no memory: the README's exit 4.
        print(f"error: {resource_text(e)}", file=sys.stderr)
        return RESOURCE_EXIT
    except RuntimeError as e:
        if not is_allocation_failure(e):
            raise
        print(f"error: {resource_text(MemoryError())} (Taichi: {str(e).splitlines()[0][:200]})",
              file=sys.stderr)
        return RESOURCE_EXIT


def _positive(value, flag: str):
    from .config.limits import MAX_STEPS, check_flag

    check_flag(value, flag, lo=1, hi=MAX_STEPS, what="a positive integer")


def _load(args):
    from . import config

    overrides = list(args.overrides)
    if getattr(args, "steps", None) is not None and args.command == "run":
        _positive(args.steps, "--steps")
        overrides.append(f"simulation.steps={args.steps}")
    return config.load(find_config(args.config), overrides)


def _arch(args, cfg) -> str:
    arch = getattr(args, "arch", None)
    return cfg["simulation"]["arch"] if arch is None else arch


def dispatch(args) -> int:
    if args.command is None:
        return default_demo()
    if args.command == "check":
        cfg = _load(args)
        sys.stdout.write(cfg.to_toml())
        sys.stdout.flush()  # here, where a closed pipe is caught, not at exit
        return 0
    if args.command == "bench":
        from .bench import bench

        _positive(args.steps, "--steps")
        _positive(args.repeat, "--repeat")
        _positive(args.warmup, "--warmup")
        cfg = _load(args)
        return bench(cfg, arch=_arch(args, cfg), steps=args.steps, warmup=args.warmup,
                     as_json=args.json, profile=args.profile, repeat=args.repeat)
    if args.command == "run":
        cfg = _load(args)
        from .runner import run

        out = os.path.join("output", cfg.name) if args.out is None else args.out
        default_root = "output" if args.out is None else None
        source = None
        if args.replay is not None:
            from .replay import Replay

            if args.steps is not None:
                raise UserError("expected --steps or --replay, not both", source="--replay")
            source = Replay(args.replay, cfg)
        return run(cfg, out, arch=_arch(args, cfg), quiet=args.quiet, source=source,
                   default_root=default_root, overwrite=args.overwrite)
    if args.command == "view":
        from .gui.app import view

        _positive(args.max_frames, "--max-frames")
        _positive(args.substeps, "--substeps")
        cfg = _load(args)
        with imgui_ini_kept():
            return view(cfg, arch=_arch(args, cfg), max_frames=args.max_frames, save_state=args.save_state,
                        record=args.record, record_input=args.record_input, substeps=args.substeps,
                        overwrite=args.overwrite)
    if args.command == "batch":
        from .batch import batch

        return batch(args.sweep, args.out, jobs=args.jobs, shard=args.shard, arch=args.arch,
                     quiet=args.quiet, overwrite=args.overwrite)
    if args.command == "validate":
        from .validation import main as validate

        return validate(args)
    raise UserError(f"unknown command {args.command!r}")


def default_demo() -> int:
    """No arguments: the live window where there is a display, else a headless MP4 (docs/cli.md)."""
    from . import config
    from .gui.app import WindowUnavailable, has_display, view
    from .runner import run

    cfg = config.load(find_config(DEFAULT_CONFIG))
    if has_display():
        try:
            with imgui_ini_kept():
                return view(cfg, arch=cfg["simulation"]["arch"])
        except WindowUnavailable as e:
            print(f"note: {e.detail}; writing the demo as a video instead", file=sys.stderr)
    out = "media/demo"
    status = run(cfg, out, arch=cfg["simulation"]["arch"], quiet=False)
    if status == 0:
        print(f"the demo video is {os.path.join(out, 'video.mp4')}")
    return status

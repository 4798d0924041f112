"""The Python API: load a scene, step it, read its state, change live parameters, render frames.

    import taichi_sph

    sim = taichi_sph.load("configs/dam_break_2d.toml", {"fluid.spacing": 0.012})
    sim.advance_to(0.5)
    state = sim.state()                     # the arrays of final_state.npz
    sim.set("simulation.gravity", [0.0, -3.0])
    image = taichi_sph.render(sim, 640, 360, color_by="pressure")

The same config path as the command line: the same validation, derived defaults and error text
(an exception's message is what `taichi-sph` prints after `error: `), the same Simulation, the same
renderers. Importing this module does not import Taichi; the first `load` starts it. Nothing here
relies on `__main__`, signals or a terminal, so it runs the same in a script and in a notebook.
See the README's "Python API" section and apps/api_example.py.
"""
from __future__ import annotations

import functools
import math
import numbers
import os
import sys
import threading
import warnings

from . import config
from .errors import UserError
from .config.keys import BY_KEY, format_value
from .config.limits import MAX_CONFIG_BYTES, MAX_STEPS
from .paths import find_config

# Bounds on what a dict given for a TOML holds (a config file's own bound is MAX_CONFIG_BYTES).
MAX_DEPTH = 32  # nesting of lists and tables
MAX_ITEMS = 100_000  # values, lists and tables in all
MAX_KEY_LENGTH = 200  # characters of a key or a dotted override key


def load(source, overrides: dict | None = None, *, arch: str | None = None) -> Simulation:
    """Build a scene from a config and return it, at t = 0.

    `source`: a TOML file (a relative path not found from here is looked up in the repository, as
    the command line does), or a dict shaped like the TOML (`{"simulation": {"dim": 2}, "block":
    [{"lower": [0, 0], "upper": [0.4, 0.4]}]}`). `overrides`: dotted keys and values, as `--set`
    takes them (`{"fluid.viscosity": 0.2, "block.0.velocity": [1.0, 0.0]}`). Lists, tuples and
    numpy values are all taken as TOML lists and numbers.

    Taichi starts on the first call, on `arch` (one of `--arch`'s names), else the config's
    `simulation.arch`. It starts once per process: a later call asking for another backend warns
    and runs on the one already started.

    Raises UserError for bad input (a ValueError), with the message `taichi-sph` prints after
    `error: `, and TypeError for an argument of the wrong type. All of them name the argument.
    Like every call here, it must come from the thread Taichi was started on (UserError otherwise).
    """
    _on_taichi_thread("load")
    if isinstance(source, dict):
        raw, name = _plain(source, "load: source", _Budget()), "<dict>"
    elif isinstance(source, (str, os.PathLike)):
        name = find_config(_path_text(source))
        raw = config.read_toml(name)
    else:
        raise TypeError(f"load: source: expected a config file path or a dict, got {type(source).__name__}")
    if overrides is not None and not isinstance(overrides, dict):
        raise TypeError(f"load: overrides: expected a dict of dotted keys, got {type(overrides).__name__}")
    budget = _Budget()
    pairs = [(_key(key, "load: overrides"), _plain(value, f"load: overrides: {key}", budget))
             for key, value in ({} if overrides is None else overrides).items()]
    cfg = config.resolve_overridden(raw, pairs, name)
    if arch is not None:
        arch = config.check_value(BY_KEY["simulation.arch"], arch, cfg.dim, "load", "arch")
    return Simulation(cfg, _start_taichi(cfg["simulation"]["arch"] if arch is None else arch))


def _on_taichi_thread(where: str) -> None:
    """Taichi's one-thread rule: a process's Taichi runs on the thread that started it, and a call
    from any other breaks every simulation in the process (an assertion in Taichi, then fields of the
    wrong shapes). So such a call is refused here, before it touches Taichi."""
    runtime = sys.modules.get(f"{__package__}.runtime")
    owner = None if runtime is None else runtime.thread()
    if owner is not None and owner is not threading.current_thread():
        raise UserError(f"called from thread {threading.current_thread().name!r}, but Taichi runs on thread "
                        f"{owner.name!r}, which started it: expected every call of this process's "
                        f"simulations on that thread (Taichi's one-thread rule)", source=where)


def _taichi_call(method):
    """A method that touches Taichi: refused from another thread than Taichi's (`_on_taichi_thread`)."""
    @functools.wraps(method)
    def call(self, *args, **kwargs):
        _on_taichi_thread(f"sim.{method.__name__}")
        return method(self, *args, **kwargs)
    return call


class Simulation:
    """A scene built from a resolved config, stepped from Python. Made by `load`.

    It wraps the Simulation that `run` and the window use (`core`: fields, solver, walls), so the
    physics is theirs. Steps do not look for divergence; `check()` does, as `run` does per frame.
    """

    def __init__(self, cfg: config.Config, arch: str):
        if not isinstance(cfg, config.Config):
            raise TypeError(f"taichi_sph.Simulation: cfg: expected a resolved config (taichi_sph.load makes "
                            f"the Simulation), got {type(cfg).__name__}")
        _on_taichi_thread("taichi_sph.Simulation")
        from .simulation import Scene

        self.core = Scene(cfg)
        self.arch = arch  # the backend in use: "cpu", "cuda", "vulkan", "metal"
        # The live values as set (the fields hold float32 copies), for the stability check of set().
        self._live = {key: cfg.get(key) for key in self.core.live}
        self._renderers = {}  # one per distinct render settings, kept: building one compiles kernels

    # --- reading -------------------------------------------------------------------------------
    @property
    def config(self) -> config.Config:
        """The resolved config it was built from (`config.to_toml()` is what `check` prints); what
        `set` changed since is read with `get`."""
        return self.core.config

    @property
    def dim(self) -> int:
        return self.core.dim

    @property
    @_taichi_call
    def n(self) -> int:
        """Particles now (emitters add some as they run)."""
        return self.core.n

    @property
    def time(self) -> float:
        """Simulated seconds since t = 0: the sum of the steps taken."""
        return self.core.time

    @property
    def step_count(self) -> int:
        return self.core.step_count

    @property
    @_taichi_call
    def dt(self) -> float:
        """The time step now, in seconds: `simulation.dt` (or what `set` made it); for an adaptive
        solver (`dfsph`) the length of its last step."""
        return float(self.core.solver.dt[None])

    @property
    def live_keys(self) -> tuple[str, ...]:
        """The keys `set` takes in this scene (the window's sliders)."""
        return tuple(sorted(self.core.live))

    @_taichi_call
    def state(self) -> dict:
        """Host copies, as in final_state.npz: `x` (n×dim), `v` (n×dim), `density` (n), `pressure`
        (n), rows in particle-id order, and the scalars `time` and `step`."""
        return self.core.state()

    @_taichi_call
    def stats(self) -> dict:
        """What `run` writes to stats.csv for this state (kinetic energy, density errors, ...), plus
        `problem`: None, or what is wrong with a state that diverged."""
        return self.core.stats()

    @_taichi_call
    def check(self) -> dict:
        """`stats()`, but raises Diverged (exit 3's message) if the state has blown up."""
        return self.core.check()

    @_taichi_call
    def get(self, key: str):
        """The value of a live key now."""
        self._live_param(key, "sim.get")
        return self.core.get(key)

    # --- changing --------------------------------------------------------------------------------
    @_taichi_call
    def step(self, n: int = 1) -> None:
        """Take n ≥ 1 solver steps (`time` grows by the length of each)."""
        if isinstance(n, bool) or not isinstance(n, numbers.Integral):
            raise TypeError(f"sim.step: n: expected a whole number of steps, got {type(n).__name__}")
        if not 1 <= n <= MAX_STEPS:
            raise UserError(f"expected a whole number of steps ≥ 1 and ≤ {MAX_STEPS:.0e}, got {config.show(n)}",
                            source="sim.step", key="n")
        self.core.advance(int(n))

    @_taichi_call
    def advance_to(self, t: float) -> None:
        """Step until `time` is t: an adaptive solver lands its last step on t; a fixed-step one
        takes the nearest whole number of steps, so `time` ends within half a step of t. A t in the
        past takes no step; a t more than 10^10 of the scene's steps ahead is refused."""
        if isinstance(t, bool) or not isinstance(t, numbers.Real):
            raise TypeError(f"sim.advance_to: t: expected a time in seconds, got {type(t).__name__}")
        try:
            seconds = float(t)
        except OverflowError:
            seconds = math.inf
        dt = self.config["simulation"]["dt"]
        if not math.isfinite(seconds) or (seconds - self.time) / dt > MAX_STEPS:
            raise UserError(f"expected a finite time at most {MAX_STEPS:.0e} steps of {dt:.3g} s ahead, "
                            f"got {config.show(t)}", source="sim.advance_to", key="t")
        self.core.advance_to(seconds)

    @_taichi_call
    def set(self, key: str, value) -> None:
        """Change a live parameter (one of `live_keys`) from the next step on, as the window's
        sliders do. The value is checked as the config checks it, the time step against the
        solver's stability bound with the other live values as they are now; a refused value
        raises UserError and changes nothing."""
        param = self._live_param(key, "sim.set")
        value = config.check_value(param, _plain(value, f"sim.set: {key}", _Budget()), self.dim, "sim.set")
        live = {**self._live, key: value}
        config.stability_bound(self.config, live, "sim.set")  # the config's own check and message
        self.core.set(key, value)
        self._live = live

    @_taichi_call
    def reset(self) -> None:
        """Back to t = 0 and the initial particles; live parameters keep their values."""
        self.core.reset()

    @_taichi_call
    def close(self) -> None:
        """Release the renderers `render` made for this scene (a GGUI one holds a window)."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        sim = self.config["simulation"]
        return (f"<taichi_sph.Simulation {self.config.name}: {self.config.dim}D {sim['solver']}, "
                f"t = {self.time:.6g} s, step {self.step_count}, {self.arch}>")

    def _live_param(self, key: str, source: str):
        if not isinstance(key, str):
            raise TypeError(f"{source}: key: expected a key name (a str such as 'fluid.viscosity'), got "
                            f"{type(key).__name__}")
        if key in self.core.live:
            return BY_KEY[key]
        live = ", ".join(self.live_keys)
        if key not in BY_KEY:
            raise UserError(f"unknown key{config.suggest(key, self.core.live)}: expected one of {live}",
                            source=source, key=_shown(key))
        solver = format_value(self.config["simulation"]["solver"])
        why = ("live only in other scenes" if BY_KEY[key].live else
               "fixed when the scene is built (pass it to taichi_sph.load)")
        raise UserError(f"not a live key of this scene ({why}; simulation.solver = {solver}): expected "
                        f"one of {live}", source=source, key=key)

    def _renderer(self, settings: dict):
        key = tuple(sorted(settings.items()))
        if key not in self._renderers:
            from .rendering.offscreen import make_renderer

            self._renderers[key] = make_renderer(self.core, settings, self.config.source)
        return self._renderers[key]


def render(sim: Simulation, width: int = 1280, height: int = 720, **render_keys):
    """The current state as an (height, width, 3) uint8 RGB array, top row first: the frame `run`
    writes for it with the same render settings.

    `render_keys` are `render.*` keys by their short names (`color_by="pressure"`,
    `renderer="software"`, `particle_size=1.0`, `camera_azimuth=30.0`); the scene's config gives the
    rest. The renderer for each set of settings is built once and kept (`sim.close()` releases it);
    like `run`'s, its automatic colour scale follows the data from one call to the next (grows at
    once, shrinks slowly), so set `color_max` for frames whose colours do not depend on earlier ones.
    """
    _on_taichi_thread("render")
    if not isinstance(sim, Simulation):
        raise TypeError(f"render: sim: expected a taichi_sph.Simulation (from taichi_sph.load), got "
                        f"{type(sim).__name__}")
    settings = dict(sim.config["render"])
    names = list(settings)
    for name, value in {"width": width, "height": height, **render_keys}.items():
        if name not in names:
            raise UserError(f"unknown render key{config.suggest(name, names)}: expected one of "
                            f"{', '.join(names)}", source="render", key=_shown(name))
        settings[name] = config.check_value(BY_KEY[f"render.{name}"], _plain(value, f"render: {name}", _Budget()),
                                            sim.dim, "render", name)
    return sim._renderer(settings).render()


def _start_taichi(arch: str) -> str:
    from . import runtime

    before = runtime.started()
    actual = runtime.init(arch)
    if before is not None and arch != actual and not (arch == "gpu" and actual != "cpu"):
        warnings.warn(f"Taichi already runs on {actual} in this process and starts only once: "
                      f"arch {arch!r} is not used", stacklevel=3)
    return actual


class _Budget:
    """What one argument may hold in all: MAX_ITEMS values, and text within a config file's size."""

    def __init__(self):
        self.items, self.chars = MAX_ITEMS, MAX_CONFIG_BYTES

    def spend(self, where: str, chars: int = 0):
        self.items -= 1
        self.chars -= chars
        if self.items < 0 or self.chars < 0:
            raise UserError(f"holds more than {MAX_ITEMS:,} values or {MAX_CONFIG_BYTES // 2**20} MiB of "
                            f"text: expected what a scene's TOML holds", source=where)


def _plain(value, where: str, budget: _Budget, depth: int = 0):
    """A copy of a value as TOML would give it: tuples as lists, numpy arrays and scalars as Python
    values. Anything TOML cannot hold (None, sets, bytes, keys other than strings, objects) is a
    TypeError, and more than a TOML file could hold a UserError, each naming where it is."""
    budget.spend(where, len(value) if isinstance(value, str) else 0)
    if depth > MAX_DEPTH:
        raise UserError(f"nested more than {MAX_DEPTH} deep: expected what a scene's TOML holds",
                        source=where)
    if isinstance(value, dict):
        return {_key(key, where): _plain(v, f"{where}.{_shown(key)}", budget, depth + 1)
                for key, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]", budget, depth + 1) for i, v in enumerate(value)]
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):  # arrays and scalars
        if getattr(value, "size", 1) > MAX_ITEMS:
            raise UserError(f"holds more than {MAX_ITEMS:,} values: expected what a scene's TOML holds",
                            source=where)
        return _plain(value.tolist(), where, budget, depth)
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):  # a Fraction, say
        try:
            return float(value)
        except OverflowError:  # too large for any float key: the config refuses it as not finite
            return math.inf if value > 0 else -math.inf
    raise TypeError(f"{where}: expected a TOML value (a bool, number, string, list or dict), got "
                    f"{type(value).__name__}")


def _key(key, where: str) -> str:
    """A key of a table or an override: a string, of a sensible length."""
    if not isinstance(key, str):
        raise TypeError(f"{where}: expected keys that are strings, got {key!r} ({type(key).__name__})")
    if len(key) > MAX_KEY_LENGTH or "\0" in key:
        raise UserError(f"the key {_shown(key)} is not a key of a scene: expected at most {MAX_KEY_LENGTH} "
                        f"characters and no null byte", source=where)
    return key


def _shown(key) -> str:
    text = repr(key) if not isinstance(key, str) else key
    return text if len(text) <= 60 else text[:57] + "..."


def _path_text(source) -> str:
    """A path argument as text: an empty one, or one that the file system cannot name, is refused."""
    path = os.fspath(source)
    if isinstance(path, bytes):
        raise TypeError("load: source: expected a path as str or os.PathLike of str, got bytes")
    if not path:
        raise UserError("expected a config file path, got an empty string", source="load", key="source")
    if "\0" in path:
        raise UserError(f"expected a path without a null byte, got {_shown(path)!r}", source="load",
                        key="source")
    return path

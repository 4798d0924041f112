"""The config layer: a scene's TOML to a resolved Config, with no Taichi.

This module: loading, `--set` overrides, validation, derived defaults, and the resolved dump that
`check` prints. keys.py declares what each key may hold; scales.py derives the defaults all solvers
share, and each solver's spec (solvers/<name>_spec.py) its own, its stability bound and the keys it
reads; limits.py keeps a scene within 32-bit fields and this machine; geometry.py checks the shapes.
Every check reports one UserError naming the file, the key and what was expected.
"""
from __future__ import annotations

import difflib
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .. import geometry, solvers
from ..errors import UserError
from . import limits, scales
from .keys import (BY_KEY, DERIVED, SECTIONS, SOLVER_SECTIONS, TABLE_ARRAYS, Param, format_value, readers,
                   section_params, unread)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass
class Config:
    """A resolved scene: every key present, derived values filled in."""

    values: dict
    source: str = "<config>"
    derived: set = field(default_factory=set)  # keys whose values were derived

    def __getitem__(self, section):
        return self.values[section]

    @property
    def name(self) -> str:
        return Path(self.source).stem if self.source.endswith(".toml") else "scene"

    @property
    def dim(self) -> int:
        return self.values["simulation"]["dim"]

    def get(self, key: str):
        section, name = key.split(".", 1)
        return self.values[section][name]

    def to_toml(self) -> str:
        return dump_toml(self.values, self.derived)


# --- reading --------------------------------------------------------------------------------------
def read_toml(path: str | os.PathLike) -> dict:
    path = str(path)
    if "\0" in path:
        raise UserError("is not a path a file can have (it holds a null byte): expected a TOML file",
                        source=path.replace("\0", "\\0"))
    try:
        return tomllib.loads(limits.read_limited(path).decode("utf-8"))
    except UserError:
        raise
    except FileNotFoundError:
        raise UserError("no such file", source=path) from None
    except IsADirectoryError:
        raise UserError("is a directory, expected a TOML file", source=path) from None
    except PermissionError:
        raise UserError("cannot read the file (permission denied)", source=path) from None
    except UnicodeDecodeError:
        raise UserError("is not UTF-8 text, expected a TOML file", source=path) from None
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"invalid TOML: {e}", source=path) from None
    except RecursionError:
        raise UserError(NESTED_TOO_DEEPLY, source=path) from None
    except OSError as e:  # a loop of links, a name too long, an I/O error: it cannot be read
        raise UserError(f"cannot read the file ({e.strerror or type(e).__name__}): expected a readable "
                        f"TOML file", source=path) from None
    except ValueError as e:  # what tomllib lets through: an integer of more digits than Python reads
        raise UserError(f"invalid TOML: {e}", source=path) from None


NESTED_TOO_DEEPLY = "arrays or tables nested too deeply: expected a scene's TOML"
MAX_SUGGESTED = 100  # longer names get no "did you mean"


def parse_override(text: str, source: str = "--set") -> tuple[str, object]:
    """'fluid.viscosity=0.2' -> ('fluid.viscosity', 0.2). Values are TOML; a bare word is a string."""
    if "=" not in text:
        raise UserError(f"expected KEY=VALUE, got {text!r}", source=source)
    key, raw = (s.strip() for s in text.split("=", 1))
    word = bool(raw) and all(ch.isalnum() or ch in "_-" for ch in raw)
    if word and raw.lstrip("+-") in ("nan", "inf"):  # TOML floats, but no key takes them: a word
        return key, raw
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise UserError(NESTED_TOO_DEEPLY, source=source, key=key) from None
    except ValueError:  # TOMLDecodeError, or an integer of more digits than Python reads
        if not word:
            raise UserError(f"cannot parse {raw!r} as a TOML value", source=source, key=key) from None
        value = raw
    return key, value


def apply_override(raw: dict, key: str, value, source: str = "--set") -> None:
    """Write one dotted key into the raw TOML tree: 'fluid.viscosity' or 'block.0.lower'."""
    parts = key.split(".")
    if len(parts) == 3 and parts[0] in TABLE_ARRAYS and parts[1].isdigit():
        tables = raw.setdefault(parts[0], [])
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise UserError(f"expected an array of tables [[{parts[0]}]], got {show(tables)}",
                            source=source, key=parts[0])
        index = int(parts[1])
        if index >= len(tables):
            raise UserError(f"there are {len(tables)} [[{parts[0]}]] tables, no index {index}",
                            source=source, key=key)
        _check_known(f"{parts[0]}.{parts[2]}", source, shown=key)
        tables[index][parts[2]] = value
        return
    if len(parts) != 2:
        raise UserError("expected a key of the form section.name (or block.N.name)", source=source,
                        key=key)
    _check_known(key, source)
    raw.setdefault(parts[0], {})
    if not isinstance(raw[parts[0]], dict):
        raise UserError("expected a table", source=source, key=parts[0])
    raw[parts[0]][parts[1]] = value
    # The run's length is one or the other: setting one replaces the file's choice of the other.
    other = {"simulation.steps": "duration", "simulation.duration": "steps"}.get(key)
    if other:
        raw["simulation"].pop(other, None)


def _check_known(key: str, source: str, shown: str | None = None) -> None:
    if key not in BY_KEY:
        raise UserError(f"unknown key{suggest(key, BY_KEY)}", source=source, key=shown or key)


def suggest(name: str, candidates) -> str:
    if not isinstance(name, str) or len(name) > MAX_SUGGESTED:  # difflib's time grows with the length
        return ""
    match = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


# --- validation -----------------------------------------------------------------------------------
def check_value(p: Param, value, dim: int, source: str, shown_key: str | None = None):
    """The value converted to its declared type, or a UserError saying what was expected."""
    key = shown_key or p.key

    def bad():
        return UserError(f"expected {p.expectation()}, got {show(value)}", source=source, key=key)

    if p.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        if not -2**63 <= value < 2**63:  # TOML's integers, and numpy's
            raise UserError(f"expected a 64-bit integer, got {value}", source=source, key=key)
    elif p.kind == "float":
        if not limits.is_number(value) or not limits.finite(value):
            raise bad()
        if not limits.f32_number(value):
            raise UserError(f"expected {limits.F32_TEXT}, got {show(value)}", source=source, key=key)
        value = float(value)
    elif p.kind == "bool":
        if not isinstance(value, bool):
            raise bad()
    elif p.kind == "string":
        if not isinstance(value, str):
            raise bad()
    elif p.kind == "choice":
        if isinstance(value, bool) or value not in p.choices or type(value) is not type(p.choices[0]):
            raise bad()
    elif p.kind == "vector":
        length = dim if p.length == "dim" else p.length
        if (not isinstance(value, list) or len(value) != length
                or not all(limits.is_number(a) and limits.finite(a) for a in value)):
            raise UserError(f"expected a list of {length} numbers (simulation.dim = {dim}), "
                            f"got {show(value)}", source=source, key=key)
        if not all(limits.f32_number(a) for a in value):
            raise UserError(f"expected a list of {length} numbers, each {limits.F32_RANGE}, got "
                            f"{show(value)}", source=source, key=key)
        return [float(a) for a in value]
    if p.kind in ("int", "float"):
        if p.lo is not None and (value < p.lo or (p.lo_open and value == p.lo)):
            raise bad()
        if p.hi is not None and (value > p.hi or (p.hi_open and value == p.hi)):
            raise bad()
    return value


def show(value, limit: int = 80) -> str:
    """A value as an error message quotes it: one short line, however long the value."""
    text = format_value(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def resolve(raw: dict, source: str = "<config>") -> Config:
    """Validate a raw TOML tree and fill in every default: the one path from text to a scene."""
    for name, value in raw.items():
        if name in SECTIONS:
            if not isinstance(value, dict):
                raise UserError(f"expected a table [{name}], got {show(value)}", source=source, key=name)
        elif name in TABLE_ARRAYS:
            if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
                raise UserError(f"expected an array of tables [[{name}]]", source=source, key=name)
        else:
            known = list(SECTIONS) + list(TABLE_ARRAYS)
            hint = " (a sweep file? run it with `taichi-sph batch`)" if name in ("base", "sweep") else ""
            raise UserError(f"unknown section{suggest(name, known)}{hint}", source=source, key=name)
        tables = value if name in TABLE_ARRAYS else [value]
        for table in tables:
            for key in table:
                _check_known(f"{name}.{key}", source)

    given = {f"{s}.{k}" for s in SECTIONS for k in raw.get(s, {})}
    sim_raw = raw.get("simulation", {})
    dim = check_value(BY_KEY["simulation.dim"], sim_raw.get("dim", 2), 2, source)
    solver_param = BY_KEY["simulation.solver"]
    solver = check_value(solver_param, sim_raw.get("solver", solver_param.default), dim, source)
    ignored = unread(solver)
    values: dict = {}
    missing: set = set()
    for section in SECTIONS:
        values[section] = {}
        for p in section_params(section):
            if p.key in ignored:  # no value, set or derived: the scene has no such parameter
                if p.key in given:
                    raise _unread_error(p.key, solver, source)
            elif p.key in given:
                values[section][p.name] = check_value(p, raw[section][p.name], dim, source)
            elif p.default == DERIVED:
                missing.add(p.key)
            else:
                values[section][p.name] = p.default_for(dim)
    for array in TABLE_ARRAYS:
        values[array] = []
        for i, table in enumerate(raw.get(array, [])):
            resolved = {}
            for p in section_params(array):
                shown = f"{array}.{i}.{p.name}"
                if p.name in table:
                    resolved[p.name] = check_value(p, table[p.name], dim, source, shown)
                elif p.required:
                    raise UserError(f"missing, expected {p.expectation()}", source=source, key=shown)
                elif p.default == DERIVED:
                    missing.add(shown)
                else:
                    resolved[p.name] = p.default_for(dim)
            values[array].append(resolved)

    _check_scene(values, source)
    _check_friction(values, given, source)
    _check_render(values, source)
    _derive(values, missing, given, source)
    _check_emitters(values, missing, source)
    _check_stability(values, source)
    limits.check_scene(values, source, missing)
    return Config(values=values, source=source, derived=missing)


def _unread_error(key: str, solver: str, source: str) -> UserError:
    who = readers(key)
    return UserError(f"not read by simulation.solver = {format_value(solver)}: expected it left out "
                     f"({' and '.join(who)} {'reads' if len(who) == 1 else 'read'} it)", source=source, key=key)


def _check_friction(values: dict, given: set, source: str) -> None:
    """Friction is the boundary particles' (the reflecting walls have none): set to anything but its
    default 0 with `reflect` walls it would be silently ignored."""
    bnd = values["boundary"]
    if "boundary.friction" in given and bnd["method"] != "particles" and bnd.get("friction", 0.0) != 0.0:
        raise UserError(f"not read by boundary.method = {format_value(bnd['method'])}: expected it left out "
                        f"or 0 (boundary.method = \"particles\" reads it)", source=source, key="boundary.friction")


def _check_scene(values: dict, source: str) -> None:
    dom = values["domain"]
    lower, upper = dom["lower"], dom["upper"]
    if any(lo >= hi for lo, hi in zip(lower, upper)):
        raise UserError(f"expected domain.upper > domain.lower on every axis, got lower {lower}, "
                        f"upper {upper}", source=source, key="domain.upper")
    blocks = values["block"]
    if not blocks and not values["emitter"]:
        raise UserError("the scene has no fluid: expected at least one [[block]] with lower and upper "
                        "(or an [[emitter]])", source=source, key="block")
    geometry.check_blocks(blocks, dom, values["fluid"]["spacing"], source)
    geometry.check_obstacles(values["obstacle"], dom, source)
    spacing = values["fluid"]["spacing"]
    geometry.check_emitters(values["emitter"], dom, values["obstacle"], spacing, source)
    geometry.check_fluid_outside_obstacles(blocks, values["obstacle"], spacing, bool(values["emitter"]),
                                           source)


def _check_render(values: dict, source: str) -> None:
    render = values["render"]
    if values["output"]["mesh"] and values["simulation"]["dim"] != 3:
        raise UserError("a surface mesh is made of a 3D scene only: expected false with simulation.dim = 2",
                        source=source, key="output.mesh")
    if values["output"]["video"]:
        for name in ("width", "height"):
            if render[name] % 2:
                raise UserError(f"expected an even number of pixels (H.264 with yuv420p needs even frame "
                                f"sizes), got {render[name]}", source=source, key=f"render.{name}")


def _check_emitters(values: dict, derived: set, source: str) -> None:
    """Each emitter adds at least one particle while the run lasts, and all of them together no more
    than the container holds at rest (its volume, less the obstacles', over Δx^dim) with the blocks'
    fluid: beyond that the fluid could only be compressed without bound."""
    end = values["simulation"]["duration"]
    for i, t in enumerate(values["emitter"]):
        if t["start"] >= end:
            raise UserError(f"starts at {t['start']:g} s, at or after the end of the run (simulation.duration "
                            f"= {end:g} s): expected an emitter that runs", source=source, key=f"emitter.{i}.start")
        if t["capacity"] < 1:
            key = f"emitter.{i}.rate" if f"emitter.{i}.capacity" in derived else f"emitter.{i}.capacity"
            raise UserError(f"emits no particle between start = {t['start']:g} s and stop = {t['stop']:g} s at "
                            f"{t['rate']:g} per second: expected at least one", source=source, key=key)
    if not values["emitter"]:
        return
    dom, spacing = values["domain"], values["fluid"]["spacing"]
    volume = math.prod(hi - lo for lo, hi in zip(dom["lower"], dom["upper"]))
    volume -= sum(geometry.obstacle_volume(o, dom) for o in values["obstacle"])
    holds = volume / spacing ** len(dom["lower"])
    blocks = limits.particle_count({**values, "emitter": []})
    # What each emitter adds while the run lasts: its capacity, or rate × its time within the run.
    adds = [min(t["capacity"], math.floor(t["rate"] * (min(t["stop"], end) - t["start"]) + 1e-9))
            for t in values["emitter"]]
    if blocks + sum(adds) > holds:
        i = adds.index(max(adds))
        key = f"emitter.{i}.capacity" if f"emitter.{i}.capacity" not in derived else f"emitter.{i}.rate"
        raise UserError(f"the emitters add {sum(adds):,} particles by t = {end:g} s to the blocks' {blocks:,}, "
                        f"but the container holds about {holds:,.0f} at rest (its volume less the obstacles', "
                        f"over fluid.spacing^dim): expected at most {max(0, math.floor(holds + 1e-6) - blocks):,} "
                        f"emitted (a lower rate, an earlier stop or a capacity)", source=source, key=key)


def _derive(values: dict, missing: set, given: set, source: str) -> None:
    fluid, sim = values["fluid"], values["simulation"]
    if "fluid.smoothing_radius" in missing:
        fluid["smoothing_radius"] = scales.derive_smoothing_radius(fluid["spacing"])
    if fluid["smoothing_radius"] <= fluid["spacing"]:
        raise UserError(f"expected a support radius larger than fluid.spacing = {fluid['spacing']}, got "
                        f"{fluid['smoothing_radius']}", source=source, key="fluid.smoothing_radius")
    solvers.spec(sim["solver"]).derive(values, missing)
    scales.derive_interaction(values, missing)
    if "simulation.steps" in missing:
        sim["steps"] = _steps_for(sim["duration"], sim["dt"])
    elif "simulation.duration" in given:
        # Both: fine when they agree (a resolved config.toml has both), else ambiguous.
        if sim["steps"] != _steps_for(sim["duration"], sim["dt"]) and \
                sim["duration"] != _duration_for(sim["steps"], sim["dt"]):
            raise UserError(f"expected simulation.duration or simulation.steps, not both (unless they agree: "
                            f"{sim['duration']} s is {_steps_for(sim['duration'], sim['dt'])} steps of "
                            f"{sim['dt']} s)", source=source, key="simulation.steps")
    else:
        sim["duration"] = _duration_for(sim["steps"], sim["dt"])
        missing.add("simulation.duration")
        missing.discard("simulation.steps")
    scales.derive_emitters(values, missing)


def _steps_for(duration: float, dt: float) -> int:
    return max(1, math.ceil(duration / dt - 1e-9))


def _duration_for(steps: int, dt: float) -> float:
    return scales.round_sig(steps * dt, 6)


def _check_stability(values: dict, source: str) -> None:
    solver = values["simulation"]["solver"]
    bound, how = solvers.spec(solver).stability_bound(values)
    dt = values["simulation"]["dt"]
    if dt > bound:
        raise UserError(f"{dt:.4g} s is above the stability bound {bound:.4g} s of {solver} ({how}): "
                        f"expected a smaller time step (or leave it out to derive one)", source=source,
                        key="simulation.dt")


def _with_live(cfg: Config, live: dict) -> dict:
    """The config's values with live values (dotted keys: value) laid over them, as a new tree."""
    values = {name: dict(v) if isinstance(v, dict) else v for name, v in cfg.values.items()}
    for key, value in live.items():
        section, name = key.split(".")
        values[section][name] = value
    return values


def stability_bound(cfg: Config, live: dict, source: str | None = None) -> tuple[float, str]:
    """The solver's largest stable time step, and how it was estimated, for `cfg` with the live values
    `live` (dotted keys, as the window's sliders and `sim.set` hold them) laid over it. With a
    `source`, a time step above it is refused with the config's own UserError, naming `source`."""
    values = _with_live(cfg, live)
    if source is not None:
        _check_stability(values, source)
    return solvers.spec(values["simulation"]["solver"]).stability_bound(values)


def load(path: str | os.PathLike, overrides: list[str] = ()) -> Config:
    """A config file plus `--set` overrides, resolved."""
    return resolve_overridden(read_toml(path), (parse_override(text) for text in overrides), str(path))


def resolve_overridden(raw: dict, overrides, source: str) -> Config:
    """A raw TOML tree plus `--set` overrides as (key, value) pairs, resolved: an error in a value that
    an override set names `--set`, as the command line's does (the Python API comes here too)."""
    keys = set()
    for key, value in overrides:
        apply_override(raw, key, value)
        keys.add(key)
    try:
        return resolve(raw, source=source)
    except UserError as e:
        if e.key in keys:  # the value at fault came from the command line
            raise UserError(e.detail, source="--set", key=e.key) from None
        raise


# --- writing --------------------------------------------------------------------------------------
def dump_toml(values: dict, derived: set = frozenset()) -> str:
    """The resolved config as TOML, in the order of keys.py; derived values are marked, and so are the
    keys of shared sections that the solver does not read (as comments: they hold no value)."""
    lines = []
    solver = values["simulation"]["solver"]
    ignored = unread(solver)
    for section in SECTIONS:
        if section in SOLVER_SECTIONS and section != solver:
            continue  # another solver's parameters
        lines.append(f"[{section}]")
        for p in section_params(section):
            if p.key in ignored:
                lines.append(f"# {p.name}: unused ({solver} does not read it)")
            elif p.name in values[section]:
                note = "  # derived" if p.key in derived else ""
                lines.append(f"{p.name} = {format_value(values[section][p.name])}{note}")
        lines.append("")
    for array in TABLE_ARRAYS:
        for i, table in enumerate(values[array]):
            lines.append(f"[[{array}]]")
            for p in section_params(array):
                if table[p.name] is not None:  # None: a key another shape takes
                    note = "  # derived" if f"{array}.{i}.{p.name}" in derived else ""
                    lines.append(f"{p.name} = {format_value(table[p.name])}{note}")
            lines.append("")
    return "\n".join(lines)

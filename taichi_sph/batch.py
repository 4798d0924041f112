"""`taichi-sph batch SWEEP.toml`: a parameter sweep (docs/cli.md).

    base = "dam_break_2d.toml"            # relative to the sweep file
    [set]                                 # optional: overrides for every run
    "simulation.duration" = 1.0
    [sweep]                               # the runs are the cartesian product
    "fluid.viscosity" = [0.05, 0.2]
    "fluid.stiffness" = [500.0, 2000.0]

Every run is validated before the first one starts (a bad value is exit 2, not a failed run an hour
in). A swept key that a run's solver does not read (a sweep across solvers, or over `fluid.viscosity`
for `flip`) is left out of that run, with one `warning:` line for the sweep; set anywhere else, such a
key is an error, as in a scene. Each run is a worker process of our own `taichi-sph run` (its own
ti.init, its own crash), into DIR/<name from its values>/, with its stderr in run.log there. A run
whose summary.json says ok, with the same resolved config, is skipped, so an interrupted sweep resumes
where it stopped. DIR/summary.csv has a row per run of the sweep, rewritten whenever a run ends.
"""
from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from . import config
from .config.keys import BY_KEY, SOLVER_NAMES, format_value, unread
from .config.limits import MAX_RUNS
from .errors import UserError
from .io import files
from .io import outdir
from .io.outdir import OutputDir, check_name, open_file
from .progress import Progress
from .runner import RUN_FILES, StopRequests

SWEEP_KEYS = ("base", "set", "sweep")
POLL_SECONDS = 0.2
STOP_GRACE_SECONDS = 60.0  # how long stopped workers get to close their outputs
RESULT_COLUMNS = ["particles", "steps", "sim_time", "wall_seconds", "particle_steps_per_second"]
FINAL_COLUMNS = ["kinetic_energy", "mean_density_error", "max_density_error", "max_speed"]


@dataclass
class Run:
    index: int
    name: str
    values: dict  # swept key -> value
    overrides: dict  # every key set for this run (the sweep's [set] and its values)
    expected_config: str  # the resolved config.toml the run will write

    def dir(self, out: str) -> str:
        return os.path.join(out, self.name)


@dataclass
class Sweep:
    path: str
    base: str
    keys: list
    runs: list
    warning: str | None = None  # swept keys some runs' solver does not read


def load_sweep(path: str) -> Sweep:
    raw = config.read_toml(path)
    for key in raw:
        if key not in SWEEP_KEYS:
            raise UserError(f"unknown key{config.suggest(key, SWEEP_KEYS)}: expected base, [set] and "
                            f"[sweep]", source=path, key=key)
    base = raw.get("base")
    if not isinstance(base, str):
        raise UserError("expected the path of a scene TOML (relative to the sweep file), got "
                        + ("nothing" if base is None else config.show(base)), source=path, key="base")
    base_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), base))
    if not os.path.isfile(base_path):
        raise UserError(f"no such file {base_path}: expected the path of a scene TOML, relative to the "
                        f"sweep file", source=path, key="base")
    fixed, axes = raw.get("set", {}), raw.get("sweep")
    if not isinstance(fixed, dict):
        raise UserError("expected a table of KEY = value", source=path, key="set")
    if not isinstance(axes, dict) or not axes:
        raise UserError('expected a table [sweep] with at least one "KEY" = [values, ...]', source=path,
                        key="sweep")
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise UserError(f"expected a non-empty list of values, got {config.show(values)}",
                            source=path, key=f"sweep.{key}")
        if key in fixed:
            raise UserError("is both in [set] and in [sweep]: expected one of them", source=path,
                            key=f"sweep.{key}")
    count = math.prod(len(v) for v in axes.values())
    if count > MAX_RUNS:
        raise UserError(f"{count:,} runs (the product of the lists' lengths): expected at most {MAX_RUNS:,}",
                        source=path, key="sweep")
    base_raw = config.read_toml(base_path)
    keys = list(axes)
    names = _short_names(keys)
    runs, seen, unread_runs = [], {}, {}
    for index, combo in enumerate(itertools.product(*(axes[k] for k in keys))):
        values = dict(zip(keys, combo))
        name = "_".join(f"{names[k]}={_value_text(v)}" for k, v in values.items())
        if name in seen:
            raise UserError(f"runs {seen[name]} and {index} are both named {name!r}: expected distinct "
                            f"values", source=path, key="sweep")
        seen[name] = index
        check_name(name, path, "sweep")
        overrides = {**fixed, **values}
        solver = _solver(base_raw, overrides)
        for key in keys:
            if key in unread(solver):
                del overrides[key]
                unread_runs.setdefault(key, {}).setdefault(solver, []).append(index)
        cfg = _resolve(base_raw, base_path, overrides, path, name)
        runs.append(Run(index, name, values, overrides, cfg.to_toml()))
    warning = "; ".join(f"sweep.{key}: {' and '.join(by)} {'does' if len(by) == 1 else 'do'} not read it "
                        f"({sum(map(len, by.values()))} of {count} runs leave it out)"
                        for key, by in unread_runs.items())
    return Sweep(path=path, base=base_path, keys=keys, runs=runs,
                 warning=f"{path}: {warning}" if warning else None)


def _solver(base_raw: dict, overrides: dict) -> str:
    """The solver a run will have (the default where its value is not one: resolve then says so)."""
    sim = base_raw.get("simulation")
    solver = overrides.get("simulation.solver", sim.get("solver") if isinstance(sim, dict) else None)
    return solver if solver in SOLVER_NAMES else BY_KEY["simulation.solver"].default


def _resolve(base_raw: dict, base_path: str, overrides: dict, sweep_path: str, name: str):
    """One run's config; an error names the sweep file when the sweep set the key at fault."""
    raw = copy.deepcopy(base_raw)
    for key, value in overrides.items():
        config.apply_override(raw, key, value, source=sweep_path)
    try:
        return config.resolve(raw, source=base_path)
    except UserError as e:
        if e.key in overrides:
            raise UserError(f"{e.detail} (in run {name})", source=sweep_path, key=e.key) from None
        raise UserError(f"{e.detail} (in run {name} of {sweep_path})", source=e.source, key=e.key) from None


def _short_names(keys: list) -> dict:
    """'fluid.viscosity' -> 'viscosity', unless two swept keys end the same way."""
    last = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last)}


def _value_text(value) -> str:
    if isinstance(value, list):
        text = ",".join(_value_text(v) for v in value)
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = f"{value:g}" if float(f"{value:g}") == value else repr(value)
    else:
        text = str(value)
    return "".join(ch if ch.isalnum() or ch in ".,+-" else "-" for ch in text)


def parse_shard(text: str | None) -> tuple[int, int]:
    if text is None:
        return 0, 1
    try:
        i, n = (int(a) for a in text.split("/"))
    except ValueError:
        i, n = -1, 0
    if n < 1 or not 0 <= i < n:
        raise UserError(f"expected I/N with 0 <= I < N (e.g. 0/4), got {text!r}", source="--shard")
    return i, n


def _config_matches(run: Run, out: str) -> bool:
    try:
        with open(os.path.join(run.dir(out), "config.toml")) as f:
            return f.read() == run.expected_config
    except OSError:
        return False


def is_done(run: Run, out: str) -> bool:
    """The run finished ok before, with the config it would run with now."""
    return _read_summary(run, out).get("status") == "ok" and _config_matches(run, out)


def batch(path: str, out: str | None, jobs: int = 1, shard: str | None = None, arch: str | None = None,
          quiet: bool = False, overwrite: bool = False) -> int:
    """`overwrite` (--overwrite): the sweep's folder and its runs' replace what stands under the names
    they write, whoever wrote it; without it, a name there that no run of ours wrote is refused."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise UserError(f"expected a positive number of worker processes, got {jobs}", source="--jobs")
    shard_index, shard_count = parse_shard(shard)
    sweep = load_sweep(path)
    if sweep.warning:
        print(f"warning: {sweep.warning}", file=sys.stderr)
    default_root = "output" if out is None else None
    out = os.path.join("output", Path(path).stem) if out is None else out
    # The sweep's folder keeps its runs (a sweep resumes). It owns summary.csv and each run's run.log;
    # each run's worker owns the rest of its folder.
    claims = ["summary.csv"] + [f"{run.name}/run.log" for run in sweep.runs]
    with OutputDir(out, claims, default_root=default_root, clear=False, overwrite=overwrite):
        mine = [r for r in sweep.runs if r.index % shard_count == shard_index]
        todo = [r for r in mine if not is_done(r, out)]
        for run in todo:  # every run's folder, before any runs: a refused sweep starts nothing
            OutputDir(run.dir(out), RUN_FILES, flag="--out", overwrite=overwrite).check()
        return _batch(sweep, path, out, mine, todo, jobs, arch, quiet, overwrite)


def _batch(sweep, path, out, mine, todo, jobs, arch, quiet, overwrite) -> int:
    progress = Progress(len(todo), label=Path(path).stem, quiet=quiet, window=None)
    progress.message(f"{len(sweep.runs)} runs in the sweep, {len(mine)} in this shard, {len(mine) - len(todo)} "
                     f"already done, {len(todo)} to run, {min(jobs, max(len(todo), 1))} at a time, into {out}/")
    write_summary(sweep, out)
    results = {}
    running: dict = {}  # Run -> Popen
    started_at = {}
    pending = list(todo)
    interrupted = False
    work = sim_time = 0.0

    def finished(run, rc):
        nonlocal work, sim_time
        summary = _read_summary(run, out)
        status = summary.get("status", "failed") if summary else "failed"
        results[run.name] = status if rc in (0, 3, 129, 130, 143) else f"failed (exit {rc})"
        work += summary.get("particles", 0) * summary.get("steps", 0)
        sim_time += summary.get("sim_time", 0.0)
        wall = time.perf_counter() - started_at[run.name]
        progress.message(f"[{len(results)}/{len(todo)}] {run.name}: {results[run.name]} ({wall:.1f} s)"
                         + ("" if rc in (0, 129, 130, 143) else f", see {os.path.join(run.dir(out), 'run.log')}"))
        write_summary(sweep, out, running, results)

    with StopRequests() as stop:
        try:
            while pending or running:
                while pending and len(running) < jobs and stop.signum is None:
                    run = pending.pop(0)
                    running[run.name] = (run, _start(run, sweep, out, arch, overwrite, jobs))
                    started_at[run.name] = time.perf_counter()
                    write_summary(sweep, out, running)
                for name, (run, proc) in list(running.items()):
                    if proc.poll() is not None:
                        del running[name]
                        finished(run, proc.returncode)
                if stop.signum is not None and not interrupted:
                    interrupted = True
                    pending.clear()
                    for run, proc in running.values():
                        proc.send_signal(signal.SIGINT)
                progress.update(len(results), f"{len(results)}/{len(todo)} runs  {len(running)} running  "
                                f"{sim_time:.3g} s simulated", work=work, work_unit="particle-steps")
                time.sleep(POLL_SECONDS)
        finally:
            stop.shield()  # further signals must not cut short the workers' shutdown
            _stop_all(running)
            progress.close()
            for run, proc in running.values():
                results.setdefault(run.name, "interrupted")
            write_summary(sweep, out, results=results)
    statuses = list(results.values())
    counts = ", ".join(f"{statuses.count(s)} {s}" for s in sorted(set(statuses))) or "nothing ran"
    progress.message(f"wrote {os.path.join(out, 'summary.csv')} ({counts})")
    if interrupted:
        return 128 + stop.signum
    if any(s.startswith("failed") for s in statuses):
        return 1
    return 3 if "diverged" in statuses else 0


def _start(run: Run, sweep: Sweep, out: str, arch: str | None, overwrite: bool, jobs: int) -> subprocess.Popen:
    folder = run.dir(out)
    os.makedirs(folder, exist_ok=True)
    if outdir.listed(folder, "summary.json"):  # an old result must not stand for this run meanwhile
        try:
            os.remove(os.path.join(folder, "summary.json"))
        except FileNotFoundError:
            pass
    cmd = [sys.executable, "-m", "taichi_sph", "run", sweep.base, "--out", folder, "--quiet"]
    if overwrite:
        cmd.append("--overwrite")
    for key, value in run.overrides.items():
        cmd += ["--set", f"{key}={format_value(value)}"]
    if arch:
        cmd += ["--arch", arch]
    log = open_file(os.path.join(folder, "run.log"), "w")
    with log:
        # A session of its own: a Ctrl-C at the terminal reaches the batch, which stops each worker once.
        # Runs side by side leave their CPU workers to the scheduler (runtime.pin_workers): held to
        # cores, two processes' workers share every core (the test suite's two processes: 6% slower).
        from .runtime import PIN_ENV  # (here: the batch itself never starts Taichi)

        env = {**os.environ, PIN_ENV: "0"} if jobs > 1 else None
        return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, env=env)


def _stop_all(running: dict):
    """Give interrupted workers time to close their outputs; kill what is left after that."""
    deadline = time.perf_counter() + STOP_GRACE_SECONDS
    for run, proc in running.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for run, proc in running.values():
        try:
            proc.wait(max(0.1, deadline - time.perf_counter()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _read_summary(run: Run, out: str) -> dict:
    try:
        with open(os.path.join(run.dir(out), "summary.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def write_summary(sweep: Sweep, out: str, running=(), results=None):
    """DIR/summary.csv: a row per run of the sweep (all shards), from the runs' own summary.json; a run
    of this batch that left none says what became of it (`failed`, `interrupted`), not `not run`."""
    columns = ["name", "status"] + sweep.keys + RESULT_COLUMNS + FINAL_COLUMNS + ["dir"]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns)
    writer.writeheader()
    for run in sweep.runs:
        summary = _read_summary(run, out) if _config_matches(run, out) else {}
        ended = (results or {}).get(run.name, "not run").split(" (")[0]
        status = "running" if run.name in running else summary.get("status", ended)
        row = {"name": run.name, "status": status, "dir": run.name}
        row.update({k: format_value(v) if isinstance(v, list) else v for k, v in run.values.items()})
        row.update({k: summary.get(k, "") for k in RESULT_COLUMNS})
        row.update({k: summary.get("final", {}).get(k, "") for k in FINAL_COLUMNS})
        writer.writerow(row)
    files.write_text(os.path.join(out, "summary.csv"), buffer.getvalue())

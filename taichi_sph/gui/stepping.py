"""Who steps the window's scene: a process of its own, beside the window's drawing, or (the serial
loop) the window itself, before it draws.

Taichi runs a process's kernels one after another, from the thread it was started on (measured: a
Python thread stepping beside the drawing overlapped nothing), so the steps run beside the drawing
only in another process. The window keeps everything a person touches (keys, panel, mouse, camera,
drawing, recordings) and builds each frame's record as the input log writes it; the stepping
process owns the Scene, applies each record with replay.apply_frame (as a replay does), and sends
back the particles (positions, velocities, densities, pressures, in slot order), the statistics,
time and step count, which the window copies into fields of its own (a `Mirror` of the scene) for
the drawing. Frame k's record is sent before frame k - 1's state is drawn, so the two run at once;
the mouse read in frame k acts on the steps drawn in frame k + 1.

`TAICHI_SPH_WINDOW_LOOP=serial` steps in the window's process, before each frame is drawn (the
loop as it was: for comparisons, and for what needs one process).
"""
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from types import SimpleNamespace

import numpy as np
import taichi as ti

from ..errors import RESOURCE_EXIT, UserError, is_allocation_failure, resource_text
from ..replay import apply_frame

# Taichi threads: the window's kernels (the software renderer's) on one core, the steps on the
# rest, so that the two processes together ask for no more threads than there are cores. More
# threads than cores cost both: a parallel loop waits for its slowest thread, and one thread
# that is not running holds up the rest (measured on 2 cores shared with other work, the 2D demo
# at 6 steps a frame, 4 rounds: 1 + 1 threads 1.4-1.9x the serial loop's FPS, 2 + 1 threads
# 1.3-1.75x, below 1 + 1 in every round).
STEPPING_THREADS = max(1, (os.cpu_count() or 2) - 1)
WINDOW_THREADS = 1
POLL_SECONDS = 0.05  # how often a wait for the stepping process checks that it still runs


class SteppingFailed(Exception):
    """The stepping process failed or ended: one error line, exit `exit_code`."""

    def __init__(self, message: str, exit_code: int = 1):
        self.exit_code = exit_code
        super().__init__(message)


@dataclass
class Done:
    """What a frame's record did: its steps, the seconds they took, the statistics after them."""
    steps: int
    seconds: float
    stats: dict


def start(arch: str):
    """The window's stepping: a process beside it, unless TAICHI_SPH_WINDOW_LOOP=serial."""
    if os.environ.get("TAICHI_SPH_WINDOW_LOOP", "overlapped") == "serial":
        return Serial()
    return Process(arch)


def _step(sim, record: dict) -> tuple[float, dict]:
    """A frame's record applied to the Scene, in either loop: the seconds its steps took, and the
    statistics after them."""
    started = time.perf_counter()
    apply_frame(sim, record)
    ti.sync()
    return time.perf_counter() - started, sim.stats()


class Serial:
    """The Scene in the window's own process, each frame's steps taken before it is drawn."""

    overlapped = False

    def __init__(self):
        self.sim, self.done = None, None

    def load(self, cfg):
        from ..simulation import Scene

        self.sim, self.done = Scene(cfg), None
        return self.sim

    def submit(self, record: dict):
        self.done = Done(record["steps"], *_step(self.sim, record))

    def collect(self) -> Done | None:
        done, self.done = self.done, None
        return done

    def state(self) -> dict:
        return self.sim.state()

    def close(self):
        pass


class Mirror:
    """What the window reads of the scene the other process steps (the Scene's names): the config,
    the particles as of the last frame collected, in fields of this process, their time and step."""

    def __init__(self, cfg, info: dict):
        from ..particles import Particles

        self.config, self.dim = cfg, cfg.dim
        self.particles = Particles(self.dim, info["capacity"])
        self.live = info["live"]  # key: the value the scene started with
        self.solver = SimpleNamespace(name=info["solver"])
        self.emitters = SimpleNamespace(count=info["emitters"], enabled=info["enabled"])
        self.n, self.time, self.step_count = info["n"], 0.0, 0
        self.buffer = self.particles.rows()

    def get(self, key: str):
        return self.live[key]

    def observe(self):
        """Nothing to bring up to date: the density came with the positions."""

    def take(self, info: dict):
        """The state now in `buffer` (received with `info`) into the fields the drawing reads."""
        self.particles.n[None] = self.n = info["n"]
        self.particles.unpack(self.buffer)
        self.time, self.step_count = info["time"], info["step_count"]
        self.emitters.enabled = info["enabled"]


class Process:
    """The Scene in a child process (`python -m taichi_sph.gui.stepping`), fed through a socket.
    `submit` sends a frame's record and returns at once; `collect` waits for its steps."""

    overlapped = True

    def __init__(self, arch: str):
        ours, theirs = socket.socketpair()
        # A session of its own, as ffmpeg's: a Ctrl-C at the terminal reaches the window only, which
        # finishes the frame in hand with it.
        self.child = subprocess.Popen([sys.executable, "-m", "taichi_sph.gui.stepping", str(theirs.fileno()),
                                       arch, str(STEPPING_THREADS)],
                                      pass_fds=(theirs.fileno(),), start_new_session=True)
        theirs.close()
        self.conn = Connection(ours.detach())
        self.sim, self.pending = None, None  # the Mirror; the steps of the record in flight

    def load(self, cfg):
        self._send(("load", cfg))
        info = self._receive()
        self.sim = Mirror(cfg, info)
        self._receive_state(info)
        return self.sim

    def submit(self, record: dict):
        self._send(("frame", record))
        self.pending = record["steps"]

    def collect(self) -> Done | None:
        if self.pending is None:
            return None
        info = self._receive()
        self._receive_state(info)
        steps, self.pending = self.pending, None
        return Done(steps, info["seconds"], info["stats"])

    def state(self) -> dict:
        self._send(("state",))
        return self._receive()

    def close(self):
        self.conn.close()  # the child's loop ends at end of input
        try:
            self.child.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.child.kill()
            self.child.wait()

    # --- the socket ------------------------------------------------------------------------------
    def _send(self, message):
        try:
            self.conn.send(message)
        except OSError:
            raise self._ended() from None

    def _receive(self):
        try:
            while not self.conn.poll(POLL_SECONDS):
                if self.child.poll() is not None:
                    raise self._ended()
            reply = self.conn.recv()
        except (OSError, EOFError):
            raise self._ended() from None
        if isinstance(reply, tuple) and reply and reply[0] == "failed":
            raise SteppingFailed(reply[2], reply[1])
        return reply

    def _receive_state(self, info: dict):
        try:
            self.conn.recv_bytes_into(self.sim.buffer.reshape(-1))  # flat: it sizes a buffer by its rows
        except (OSError, EOFError):
            raise self._ended() from None
        self.sim.take(info)

    def _ended(self) -> SteppingFailed:
        try:
            code = self.child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        how = ("is not answering" if code is None else f"was killed by {signal.Signals(-code).name}"
               if code < 0 else f"exited with status {code}")
        return SteppingFailed(f"the window's stepping process {how}: the window closes "
                              f"(TAICHI_SPH_WINDOW_LOOP=serial steps in the window's own process)")


# --- the child ----------------------------------------------------------------------------------------
def _publish(conn, sim, buffer: np.ndarray, ids: np.ndarray, reply: dict):
    """The reply, then the live slots' rows of `buffer` (Particles.rows), in slot order."""
    count = sim.emitters.count
    reply.update(n=sim.n, time=sim.time, step_count=sim.step_count,
                 enabled=[int(e) for e in sim.emitters.enabled.to_numpy()[:count]] if count else [])
    sim.particles.pack(buffer, ids)
    conn.send(reply)
    conn.send_bytes(buffer[:reply["n"]])


def _serve(conn, arch: str, threads: int):
    import contextlib
    import io

    from .. import runtime
    from ..simulation import Scene

    with contextlib.redirect_stderr(io.StringIO()):  # the window says it if the backend falls back
        runtime.init(arch, threads=threads)
    sim = None
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):  # the window closed its end, or went away
            return
        what = message[0]
        if what == "load":
            sim = Scene(message[1])  # a scene switched to: the last one's fields stay, as in one process
            buffer, ids = sim.particles.rows(), np.zeros(sim.particles.capacity, np.int32)
            sim.observe()  # the first frame draws the densities too
            _publish(conn, sim, buffer, ids,
                     {"capacity": sim.particles.capacity, "solver": sim.solver.name,
                      "emitters": sim.emitters.count, "live": {key: sim.get(key) for key in sim.live}})
        elif what == "frame":
            seconds, stats = _step(sim, message[1])
            _publish(conn, sim, buffer, ids, {"seconds": seconds, "stats": stats})
        elif what == "state":
            conn.send(sim.state())


def main(argv: list[str]) -> int:
    fd, arch, threads = int(argv[0]), argv[1], int(argv[2])
    conn = Connection(fd)
    try:
        _serve(conn, arch, threads)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return 0  # the window went away
    except Exception as e:  # noqa: BLE001 - said to the window, which ends with one error line
        if isinstance(e, UserError):
            failure = (e.exit_code, str(e))
        elif isinstance(e, (OSError, MemoryError)) or is_allocation_failure(e):
            failure = (RESOURCE_EXIT, resource_text(e if not isinstance(e, RuntimeError) else MemoryError()))
        else:
            failure = (1, f"the window's stepping process failed: {type(e).__name__}: "
                          f"{str(e).splitlines()[0] if str(e) else ''}")
        try:
            conn.send(("failed", *failure))
        except OSError:
            pass
        return failure[0]
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

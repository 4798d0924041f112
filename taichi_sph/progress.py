"""Progress on stderr: a bar redrawn in place on a terminal, a plain line now and then otherwise
(logs, CI, a cluster's job output), nothing when quiet.

The rate and the ETA of a run come from its last few seconds, so the start (Taichi compiling kernels)
does not skew them for the whole run; a sweep's come from its whole time so far.
"""
import os
import shutil
import sys
import time
from collections import deque

REDRAW_SECONDS = 0.2  # terminal
LINE_SECONDS = 10.0  # not a terminal; TAICHI_SPH_PROGRESS_SECONDS overrides it
RATE_WINDOW_SECONDS = 10.0


class Progress:
    def __init__(self, total: float, label: str = "", quiet: bool = False, stream=None,
                 line_seconds: float | None = None, window: float | None = RATE_WINDOW_SECONDS):
        """`window`: the seconds the rate and ETA look back over; None: since the start (for work that
        arrives in lumps, like the runs of a sweep)."""
        self.total = max(total, 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        if line_seconds is None:
            line_seconds = float(os.environ.get("TAICHI_SPH_PROGRESS_SECONDS", LINE_SECONDS))
        self.line_seconds = line_seconds
        self.start = time.perf_counter()
        self.last_shown = -1e9 if self.tty else self.start  # plain lines: the first after line_seconds
        self.window = window
        self.samples = deque()
        self.drawn = False

    def update(self, done: float, detail: str = "", work: float | None = None, work_unit: str = ""):
        """`done` of `total` (what the ETA counts); `work` (e.g. particle-steps) gives a rate."""
        if self.quiet:
            return
        now = time.perf_counter()
        self.samples.append((now, done, work if work is not None else done))
        while len(self.samples) > 2 and (self.window is None or now - self.samples[1][0] > self.window):
            if self.window is None:
                del self.samples[1]  # keep the first and the last
            else:
                self.samples.popleft()
        if now - self.last_shown < (REDRAW_SECONDS if self.tty else self.line_seconds):
            return
        self.last_shown = now
        self._show(done, detail, work_unit)

    def message(self, text: str):
        """A line of its own, above the bar."""
        if self.quiet:
            return
        if self.tty and self.drawn:
            self.stream.write("\r\033[K")
        self.stream.write(text + "\n")
        self.stream.flush()
        self.drawn = False

    def close(self, done: float | None = None, detail: str = "", work_unit: str = ""):
        """The final state, and on a terminal a new line after the bar."""
        if self.quiet:
            return
        if done is not None:
            self._show(done, detail, work_unit)
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
        self.drawn = False

    # ---------------------------------------------------------------------------------------------
    def _rates(self):
        (t0, d0, w0), (t1, d1, w1) = self.samples[0], self.samples[-1]
        if t1 - t0 <= 0:
            return None, None
        return (d1 - d0) / (t1 - t0), (w1 - w0) / (t1 - t0)

    def _show(self, done: float, detail: str, work_unit: str):
        fraction = min(max(done / self.total, 0.0), 1.0)
        speed, work_rate = self._rates()
        parts = [f"{100 * fraction:5.1f}%"]
        if detail:
            parts.append(detail)
        if work_rate and work_unit:
            parts.append(f"{work_rate:.3g} {work_unit}/s")
        elapsed = time.perf_counter() - self.start
        if fraction >= 1.0:
            parts.append(f"took {_clock(elapsed)}")
        elif speed:
            parts.append(f"ETA {_clock((self.total - done) / speed)}")
        text = "  ".join(parts)
        if self.tty:
            width = shutil.get_terminal_size((100, 20)).columns
            bar_width = max(10, min(30, width - len(text) - len(self.label) - 6))
            filled = int(round(fraction * bar_width))
            bar = "█" * filled + "·" * (bar_width - filled)
            line = f"{self.label} {bar} {text}".strip()
            self.stream.write("\r\033[K" + line[: width - 1])
            self.drawn = True
        else:
            self.stream.write(f"{self.label}: {text}\n" if self.label else text + "\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"

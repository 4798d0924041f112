"""The errors the command line turns into one `error:` line and an exit code (docs/cli.md)."""
import signal


class UserError(ValueError):
    """Bad input: a config, a sweep, a file or the command line. Exit 2. A ValueError, which is what a
    Python caller of the API expects a wrong value to raise."""

    exit_code = 2

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.source, self.key, self.detail = source, key, message
        parts = [_short(p) for p in (source, key) if p]
        super().__init__(": ".join(parts + [message]))


def _short(text: str, limit: int = 200) -> str:
    """A file name or key as a message shows it: a path a megabyte long makes no one-line error."""
    return text if len(text) <= limit else f"{text[:limit // 2]}...{text[-limit // 4:]}"


class Diverged(Exception):
    """The simulation blew up (a non-finite value, a particle outside the domain). Exit 3."""

    exit_code = 3

    def __init__(self, step: int, time: float, what: str):
        self.step, self.time, self.what = step, time, what
        super().__init__(f"the simulation diverged at step {step} (t = {time:.6g} s): {what}")


class Interrupted(Exception):
    """SIGINT (Ctrl-C) or SIGTERM stopped a run or a sweep, outputs closed. Exit 128 + the signal."""

    def __init__(self, signum: int):
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(signal.Signals(signum).name)


# The machine refused: a file could not be written (a full disk, a lost permission, a read-only file
# system) or memory could not be allocated. One `error:` line naming the file (resource_text).
RESOURCE_EXIT = 4


def resource_text(e: BaseException) -> str:
    """The one-line text of an OSError, a MemoryError or a Taichi allocation failure."""
    if isinstance(e, OSError):
        name = e.filename if e.filename is not None else "output"
        what = e.strerror or str(e) or type(e).__name__
        hint = {28: "free some space or write elsewhere with --out",
                13: "expected a folder this user can write",
                30: "expected a writable file system"}.get(e.errno, "expected a file that can be written")
        return f"{name}: {what}: {hint}"
    if isinstance(e, MemoryError):
        return "out of memory: expected a scene that fits (a larger fluid.spacing or a smaller domain)"
    return f"{e}"


def is_allocation_failure(e: BaseException) -> bool:
    """A Taichi RuntimeError that says the device ran out of memory."""
    text = str(e).lower()
    return isinstance(e, RuntimeError) and any(w in text for w in ("out of memory", "allocat", "oom"))

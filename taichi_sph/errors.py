"""The errors the command line turns into one `error:` line and an exit code (docs/cli.md)."""
import signal


class UserError(Exception):
    """Bad input: a config, a sweep, a file or the command line. Exit 2."""

    exit_code = 2

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.source, self.key, self.detail = source, key, message
        parts = [p for p in (source, key) if p]
        super().__init__(": ".join(parts + [message]))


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

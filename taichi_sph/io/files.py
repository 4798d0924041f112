"""Files written so that a crash, a full disk or a lost permission never leaves a half-written one: a
temporary name, then a rename. Every path is claimed from its output folder (outdir.py): recorded in
its manifest, and never written through a symbolic link."""
import csv
import io
import json
import os

import numpy as np

from .outdir import claim, open_file, open_new


def _atomic(path: str, write):
    path = claim(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        write(tmp)
        os.replace(tmp, path)  # a rename replaces a link standing at `path`, never its target
    except OSError as e:
        raise named(e, path) from None
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)


def named(e: OSError, path: str) -> OSError:
    """The error with the file it is about (a write's own error names none)."""
    return e if e.filename is not None else OSError(e.errno, e.strerror, path)


def write_json(path: str, data: dict):
    def write(tmp):
        with open_new(tmp) as f:
            json.dump(data, f, indent=2)
            f.write("\n")

    _atomic(path, write)


def write_text(path: str, text: str):
    def write(tmp):
        with open_new(tmp) as f:
            f.write(text)

    _atomic(path, write)


def write_bytes(path: str, data: bytes):
    def write(tmp):
        with open_new(tmp, "wb") as f:
            f.write(data)

    _atomic(path, write)


def write_npz(path: str, arrays: dict):
    def write(tmp):
        with open_new(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez(f, **arrays)

    _atomic(path, write)


class StatsWriter:
    """stats.csv: a header, then one row per output frame, on disk as soon as it is written. A row that
    cannot be written whole (a full disk) is cut off again, so the file always ends with a whole row."""

    def __init__(self, path: str, columns: list[str]):
        self.columns, self.path = columns, path
        self._file = open_file(path, "wb", buffering=0)
        self._good = 0
        self._buffer = io.StringIO()
        self._csv = csv.DictWriter(self._buffer, fieldnames=columns, extrasaction="ignore")
        self._row(self._csv.writeheader)

    def write(self, row: dict):
        self._row(lambda: self._csv.writerow({k: _fmt(row.get(k, "")) for k in self.columns}))

    def _row(self, write):
        self._buffer.seek(0)
        self._buffer.truncate()
        write()
        data = self._buffer.getvalue().encode()
        fd = self._file.fileno()
        try:
            while data:
                data = data[os.write(fd, data):]
        except OSError as e:
            try:
                os.ftruncate(fd, self._good)
                os.lseek(fd, self._good, os.SEEK_SET)
            except OSError:
                pass
            raise named(e, self.path) from None
        self._good = os.lseek(fd, 0, os.SEEK_CUR)

    def close(self):
        self._file.close()


def _fmt(value):
    return f"{value:.9g}" if isinstance(value, float) else value

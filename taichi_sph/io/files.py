"""Files written so that a crash never leaves a half-written one: a temporary name, then a rename."""
import csv
import json
import os

import numpy as np


def _atomic(path: str, write):
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path: str, data: dict):
    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")

    _atomic(path, write)


def write_text(path: str, text: str):
    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    _atomic(path, write)


def write_bytes(path: str, data: bytes):
    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(data)

    _atomic(path, write)


def write_npz(path: str, arrays: dict):
    def write(tmp):
        with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez(f, **arrays)

    _atomic(path, write)


class StatsWriter:
    """stats.csv: a header, then one row per output frame, flushed as it is written."""

    def __init__(self, path: str, columns: list[str]):
        self.columns = columns
        self._file = open(path, "w", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=columns, extrasaction="ignore")
        self._csv.writeheader()
        self._file.flush()

    def write(self, row: dict):
        self._csv.writerow({k: _fmt(row.get(k, "")) for k in self.columns})
        self._file.flush()

    def close(self):
        self._file.close()


def _fmt(value):
    return f"{value:.9g}" if isinstance(value, float) else value

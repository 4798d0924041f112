"""The experiment: Martin & Moyce (1952), the surge front of a collapsing water column.

A column a wide and n²a = 2a high is released at the back wall of a dry tank. The data are Fig. 3 of
the paper (two widths, a = 1.125 in and 2.25 in), digitised and published by PySPH; the CSV beside
this file is a verbatim copy of ../shared/validation/ with its provenance in the header.

The dimensionless variables are the paper's:
    T = t·√(2g/a)   and  Z = x/a   for the front (Z = 1 at T = 0),
    τ = t·√(g/a)    and  H = y/a   for the residual column height at the back wall (H = 2 at τ = 0).
"""
import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA = Path(__file__).with_name("martin_moyce_1952_front_fig3.csv")
COLUMN_ASPECT = 2.0  # n² = 2: the column is 2a high
G = 9.81  # m/s²: g, for times in seconds at the experiment's scale (the scenes' default gravity)


def front_time(t, a: float, g: float):
    """T = t·√(2g/a)."""
    return np.asarray(t) * math.sqrt(2.0 * g / a)


def height_time(t, a: float, g: float):
    """τ = t·√(g/a)."""
    return np.asarray(t) * math.sqrt(g / a)


@dataclass(frozen=True)
class FrontData:
    width_inch: np.ndarray  # which series each point belongs to
    T: np.ndarray
    Z: np.ndarray

    def series(self):
        """(width in inches, T, Z) per column width, in the file's order."""
        for w in dict.fromkeys(self.width_inch.tolist()):
            keep = self.width_inch == w
            yield w, self.T[keep], self.Z[keep]


def martin_moyce_front(path: Path = DATA) -> FrontData:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    col = lambda name: np.array([float(r[name]) for r in rows])  # noqa: E731
    return FrontData(width_inch=col("a_inch"), T=col("T"), Z=col("Z"))

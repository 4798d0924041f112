"""VTK XML PolyData (.vtp) point clouds, for ParaView, and a .pvd collection giving their times.

Points are vertices of one Verts cell each (so ParaView shows them without a Glyph filter); point data
holds velocity, speed, density, pressure and the particle id. 2D points get z = 0. Arrays are inline
base64 "binary" (uncompressed: one UInt64 byte count, then the raw little-endian data).
"""
import base64
import os
from xml.sax.saxutils import quoteattr

import numpy as np

from . import files

_TYPES = {np.dtype(np.float32): "Float32", np.dtype(np.float64): "Float64",
          np.dtype(np.int32): "Int32", np.dtype(np.int64): "Int64"}


def _array(values: np.ndarray, name: str | None = None) -> str:
    values = np.ascontiguousarray(values.astype(values.dtype.newbyteorder("<")))
    raw = values.tobytes()
    encoded = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    comps = values.shape[1] if values.ndim == 2 else 1
    label = f" Name={quoteattr(name)}" if name else ""
    return (f'<DataArray type="{_TYPES[values.dtype]}"{label} NumberOfComponents="{comps}" '
            f'format="binary">{encoded}</DataArray>')


def points_3d(x: np.ndarray) -> np.ndarray:
    """N×dim positions as N×3 (2D in the z = 0 plane)."""
    out = np.zeros((len(x), 3), np.float32)
    out[:, : x.shape[1]] = x
    return out


def vtp_text(state: dict) -> str:
    x, v = state["x"], state["v"]
    n = len(x)
    point_data = "".join([
        _array(points_3d(v), "velocity"),
        _array(np.linalg.norm(v, axis=1).astype(np.float32), "speed"),
        _array(state["density"].astype(np.float32), "density"),
        _array(state["pressure"].astype(np.float32), "pressure"),
        _array(np.arange(n, dtype=np.int32), "id"),
    ])
    return (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        "<PolyData>\n"
        f'<FieldData><DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" format="ascii">'
        f'{float(state["time"])!r}</DataArray></FieldData>\n'
        f'<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" '
        f'NumberOfPolys="0">\n'
        f'<PointData Scalars="density" Vectors="velocity">{point_data}</PointData>\n'
        f"<Points>{_array(points_3d(x))}</Points>\n"
        f'<Verts>{_array(np.arange(n, dtype=np.int64), "connectivity")}'
        f'{_array(np.arange(1, n + 1, dtype=np.int64), "offsets")}</Verts>\n'
        "</Piece>\n</PolyData>\n</VTKFile>\n"
    )


class VtkSeries:
    """vtk/frame_NNNNN.vtp per frame, and vtk/frames.pvd listing them with their simulated times."""

    def __init__(self, folder: str):
        self.folder = folder
        os.makedirs(folder, exist_ok=True)
        self.entries = []

    def write(self, index: int, state: dict):
        name = f"frame_{index:05d}.vtp"
        files.write_text(os.path.join(self.folder, name), vtp_text(state))
        self.entries.append(f'<DataSet timestep="{float(state["time"])!r}" file="{name}"/>')
        files.write_text(os.path.join(self.folder, "frames.pvd"),
                         '<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0">\n<Collection>\n'
                         + "\n".join(self.entries) + "\n</Collection>\n</VTKFile>\n")

"""The fluid's surface as a triangle mesh per output frame (`output.mesh`), for Blender, ParaView,
Houdini: reconstructed from the particles by splashsurf (pysplashsurf; Löschner et al.), the
reference SPH surface reconstruction, written as binary PLY in the scene's metres.

splashsurf interpolates an SPH "colour field" from the particles and extracts its iso-surface by
marching cubes. Its lengths are multiples of a particle radius; ours is the radius of the sphere
whose volume is the particle's, Δx³ (r = (3/4π)^⅓ Δx ≈ 0.62 Δx), so that splashsurf's particle
volume is ours. Measured on a resting lattice tank (tests/test_mesh.py): the mesh is closed and
encloses the particles' volume N Δx³ to about 1% with the defaults.
"""
import math
import pickle
import subprocess
import sys
import time

import numpy as np

from . import files


def particle_radius(spacing: float) -> float:
    return spacing * (3.0 / (4.0 * math.pi)) ** (1.0 / 3.0)


class MeshWriter:
    """Writes `meshes/frame_NNNNN.ply` from particle positions (an (N, 3) array): `write` returns the
    mesh's size, or raises what the reconstruction raised."""

    def __init__(self, folder: str, cfg):
        output, fluid = cfg["output"], cfg["fluid"]
        self.folder = folder
        self.radius = particle_radius(float(fluid["spacing"]))
        self.settings = dict(rest_density=float(fluid["rest_density"]),
                             smoothing_length=float(output["mesh_smoothing_length"]),
                             cube_size=float(output["mesh_cube_size"]),
                             iso_surface_threshold=float(output["mesh_iso_level"]),
                             mesh_smoothing_iters=int(output["mesh_smoothing_iterations"]) or None)
        self.written = 0
        self.seconds = 0.0  # reconstruction and writing, in the output worker
        # The process that runs splashsurf: started now, so that its imports overlap the compiling.
        self._child = None
        self._start()

    def _start(self):
        # A session of its own, as ffmpeg's: a Ctrl-C at the terminal reaches only us, and we close it.
        self._child = subprocess.Popen([sys.executable, "-m", "taichi_sph.io.mesh"], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, start_new_session=True)

    def reconstruct(self, x: np.ndarray):
        """The surface of the particles at x: (vertices (V, 3) float32, triangles (T, 3) int32),
        computed in a child process (`python -m taichi_sph.io.mesh`, fed through a pipe):
        pysplashsurf holds the GIL while it works (measured: the calling process's other threads
        stall for the whole reconstruction, ~1 s at 30k), and the simulation's thread must go on
        stepping meanwhile. A child that died is replaced at the next call."""
        if self._child is None or self._child.poll() is not None:
            self._start()
        try:
            _send(self._child.stdin, (np.ascontiguousarray(x, np.float32), self.radius, self.settings))
            reply = _receive(self._child.stdout)
        except (OSError, EOFError):
            self.close()
            raise RuntimeError("the surface reconstruction's process stopped") from None
        if reply[0] != "ok":
            raise RuntimeError(reply[1])
        return reply[1], reply[2]

    def write(self, index: int, x: np.ndarray) -> int:
        """Reconstruct and write frame `index`; its number of triangles. A failed reconstruction
        raises MeshFailed (nothing written), a failed write its OSError."""
        started = time.perf_counter()
        try:
            vertices, triangles = self.reconstruct(x)
        except Exception as e:
            raise MeshFailed(f"{type(e).__name__}: {e}") from e
        files.write_bytes(f"{self.folder}/frame_{index:05d}.ply", ply_mesh_bytes(vertices, triangles))
        self.seconds += time.perf_counter() - started
        self.written += 1
        return len(triangles)

    def close(self):
        if self._child is not None:
            try:
                self._child.stdin.close()  # the child's loop ends at end of input
                self._child.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                self._child.kill()
            self._child = None


class MeshFailed(RuntimeError):
    pass


def _send(stream, obj):
    data = pickle.dumps(obj, protocol=5)
    stream.write(len(data).to_bytes(8, "little") + data)
    stream.flush()


def _receive(stream):
    head = stream.read(8)
    if len(head) < 8:
        raise EOFError
    size = int.from_bytes(head, "little")
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


def _serve():
    """The child: reconstruct each (x, radius, settings) read from stdin, reply on stdout."""
    import pysplashsurf

    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    while True:
        try:
            x, radius, settings = _receive(stdin)
        except EOFError:
            return
        try:
            mesh, _ = pysplashsurf.reconstruction_pipeline(x, particle_radius=radius, mesh_cleanup=True, **settings)
            tri = mesh.mesh if hasattr(mesh, "mesh") else mesh
            reply = ("ok", np.asarray(tri.vertices, np.float32), np.asarray(tri.triangles, np.int32))
        except Exception as e:  # splashsurf's own failure: the parent's one-line warning says it
            said = str(e).split("Stack backtrace")[0]  # its Rust error chain, then a backtrace
            reply = ("error", "; ".join(line.strip() for line in said.splitlines() if line.strip()))
        _send(stdout, reply)


def ply_mesh_bytes(vertices: np.ndarray, triangles: np.ndarray) -> bytes:
    """A binary little-endian PLY of a triangle mesh (what Blender's and ParaView's readers take)."""
    header = ["ply", "format binary_little_endian 1.0", "comment taichi-sph fluid surface (splashsurf)",
              f"element vertex {len(vertices)}", "property float x", "property float y", "property float z",
              f"element face {len(triangles)}", "property list uchar int vertex_indices", "end_header"]
    faces = np.empty(len(triangles), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"], faces["v"] = 3, triangles
    return ("\n".join(header) + "\n").encode("ascii") + np.asarray(vertices, "<f4").tobytes() + faces.tobytes()


def read_ply_mesh(path: str):
    """The (vertices, triangles) of a PLY written by ply_mesh_bytes."""
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").split("\n")
    n_v = int(next(h for h in head if h.startswith("element vertex")).split()[-1])
    n_f = int(next(h for h in head if h.startswith("element face")).split()[-1])
    vertices = np.frombuffer(data, "<f4", 3 * n_v, end).reshape(n_v, 3)
    faces = np.frombuffer(data, [("n", "u1"), ("v", "<i4", (3,))], n_f, end + 12 * n_v)
    return vertices, faces["v"]


def enclosed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """The volume a closed, outward-oriented triangle mesh encloses (the divergence theorem: the sum
    of the signed tetrahedra from the origin to each triangle)."""
    v = np.asarray(vertices, np.float64)
    a, b, c = v[triangles[:, 0]], v[triangles[:, 1]], v[triangles[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def open_edges(triangles: np.ndarray) -> int:
    """Edges not shared by exactly two triangles (0: the mesh is closed and manifold)."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts != 2).sum())


if __name__ == "__main__":
    _serve()

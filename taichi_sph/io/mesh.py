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
        # The child process starts (and imports splashsurf) now, while the scene compiles.
        self._pool = None
        self._start()

    def _start(self):
        from concurrent.futures import ProcessPoolExecutor
        import multiprocessing

        # Spawned, not forked: the parent runs Taichi's threads.
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        self._pool.submit(surface, None, 0.0, {})

    def reconstruct(self, x: np.ndarray):
        """The surface of the particles at x: (vertices (V, 3) float32, triangles (T, 3) int32),
        computed in a child process: pysplashsurf holds the GIL while it works (measured: the
        calling process's other threads stall for the whole reconstruction, ~1 s at 30k), and the
        simulation's thread must go on stepping meanwhile."""
        from concurrent.futures.process import BrokenProcessPool

        if self._pool is None:
            self._start()
        try:
            return self._pool.submit(surface, np.ascontiguousarray(x, np.float32), self.radius,
                                     self.settings).result()
        except BrokenProcessPool:  # the child died (e.g. out of memory): a new one for the next frame
            self._pool = None
            raise

    def write(self, index: int, x: np.ndarray) -> int:
        """Reconstruct and write frame `index`; its number of triangles. A failed reconstruction
        raises MeshFailed (nothing written), a failed write its OSError."""
        import time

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
        if self._pool is not None:
            self._pool.shutdown()
            # The child process starts (and imports splashsurf) now, while the scene compiles.
        self._pool = None
        self._start()

    def _start(self):
        from concurrent.futures import ProcessPoolExecutor
        import multiprocessing

        # Spawned, not forked: the parent runs Taichi's threads.
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        self._pool.submit(surface, None, 0.0, {})


class MeshFailed(RuntimeError):
    pass


def surface(x: np.ndarray, radius: float, settings: dict):
    """splashsurf's surface of particles at x (run in MeshWriter's child process; x None: only
    import it)."""
    import pysplashsurf

    if x is None:
        return None

    mesh, _ = pysplashsurf.reconstruction_pipeline(x, particle_radius=radius, mesh_cleanup=True, **settings)
    tri = mesh.mesh if hasattr(mesh, "mesh") else mesh
    return np.asarray(tri.vertices, np.float32), np.asarray(tri.triangles, np.int32)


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

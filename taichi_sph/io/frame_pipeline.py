"""`run`'s frames finished off the simulation's thread: H.264 encoding, PNG writing and surface
meshes (output.mesh) overlap the next steps.

Drawing and reading the frame back stay on the caller's thread (Taichi kernels are launched from one
thread only, and the next steps would overwrite the state being drawn); what is left is handed to one
worker thread through a bounded queue, so frames are encoded and written in the order they were
drawn, and a simulation faster than the encoder waits for it only once the queue is full (its memory
stays bounded). `close()` drains the queue and closes the MP4, so a run that ends early (divergence,
Ctrl-C) still leaves every frame it drew, playable.
"""
import os
import queue
import resource
import sys
import threading
import time

QUEUE_FRAMES = 8  # frames drawn but not yet written: 8 × 2.8 MB at 1280×720


class FrameWriter:
    """Writes images to a video (an object with `write(image)` and `close()`, or None) and, given a
    folder, as `frame_NNNNN.png` files there, and surface meshes through `meshes` (io/mesh.py's
    MeshWriter, or None), in a worker thread, in the order `write` and `write_mesh` got them. A mesh
    that fails is one `warning:` line on stderr, and the run goes on."""

    def __init__(self, video=None, png_folder: str | None = None, queue_frames: int = QUEUE_FRAMES,
                 meshes=None):
        self.video, self.png_folder, self.meshes = video, png_folder, meshes
        self.mesh_failures = 0
        # What the frames cost beyond the simulation's thread: CPU seconds of this worker (frames
        # piped to the encoder, PNGs compressed; meshes not counted: MeshWriter counts those), and
        # of the encoder process (ffmpeg, taken when it exits at close()).
        self.worker_seconds = 0.0
        self.encoder_seconds = 0.0
        self.written = 0  # frames the worker has finished (video and PNG)
        self._queue = queue.Queue(maxsize=queue_frames)
        self._error = None
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="frame-writer", daemon=True)
        self._thread.start()

    def write(self, index: int, image):
        """Queue frame `index` (an (h, w, 3) uint8 array this writer now owns); raises what the worker
        raised on an earlier frame."""
        self._raise_error()
        self._queue.put((self._finish, index, image))

    def write_mesh(self, index: int, positions):
        """Queue the surface mesh of frame `index` from particle positions (an (N, 3) array this
        writer now owns)."""
        self._raise_error()
        self._queue.put((self._mesh, index, positions))

    def close(self):
        """Wait for every queued frame, then close the video. Raises what the worker raised."""
        if not self._closed:
            self._closed = True
            self._queue.put(None)
            self._thread.join()
            if self.video is not None:
                before = _children_cpu()
                self.video.close()  # ffmpeg exits and is reaped here: its CPU time is the children's
                self.encoder_seconds = _children_cpu() - before
            if self.meshes is not None:
                self.meshes.close()
        self._raise_error()

    def _raise_error(self):
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _work(self):
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                continue  # keep taking frames so that the simulation never blocks on a dead writer
            try:
                work, index, payload = item
                started = time.thread_time()
                work(index, payload)
                if work == self._finish:
                    self.worker_seconds += time.thread_time() - started
            except BaseException as e:  # handed to the simulation's thread by write() or close()
                self._error = e

    def _finish(self, index: int, image):
        if self.video is not None:
            self.video.write(image)
        if self.png_folder is not None:
            import imageio.v3 as iio

            from . import files

            png = iio.imwrite("<bytes>", image, extension=".png")
            files.write_bytes(os.path.join(self.png_folder, f"frame_{index:05d}.png"), png)
        self.written += 1

    def _mesh(self, index: int, positions):
        from .mesh import MeshFailed

        try:
            self.meshes.write(index, positions)
        except MeshFailed as e:  # one frame's surface lost, not the run (a failed write still stops it)
            self.mesh_failures += 1
            print(f"warning: the surface mesh of frame {index} failed ({e}); the run goes on", file=sys.stderr)


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime

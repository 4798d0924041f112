"""MP4 (H.264, yuv420p) streamed to ffmpeg through imageio-ffmpeg, one frame at a time."""
import numpy as np

from .outdir import claim


class VideoWriter:
    """Frames go straight to the encoder; nothing is held in memory. Always `close()` it (or use
    `with`): ffmpeg writes the index of the MP4 only when its input ends. ffmpeg starts with the first
    frame, so a run stopped before its first frame leaves no (unplayable, empty) file at all.
    ffmpeg runs in a process group of its own (imageio-ffmpeg does that), so a Ctrl-C at the terminal
    reaches only us, and we close the file."""

    def __init__(self, path: str, width: int, height: int, fps: float):
        if width % 2 or height % 2:
            raise ValueError("yuv420p needs even frame sizes")  # config.py says so to the user first
        # ffmpeg opens the file itself: claim it first (recorded in its folder's manifest, no link there).
        self.path, self.size, self.fps = claim(path), (width, height), fps
        self.frames = 0
        self._writer = None

    def _start(self):
        import imageio_ffmpeg

        self._writer = imageio_ffmpeg.write_frames(
            self.path, self.size, fps=self.fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=2, quality=7, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        self._writer.send(None)  # start ffmpeg

    def write(self, frame: np.ndarray):
        if frame.shape != (self.size[1], self.size[0], 3):
            raise ValueError(f"expected a {self.size[1]}×{self.size[0]}×3 frame, got {frame.shape}")
        if self._writer is None:
            self._start()
        self._writer.send(np.ascontiguousarray(frame, dtype=np.uint8))
        self.frames += 1

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

"""MP4 (H.264, yuv420p) streamed to ffmpeg through imageio-ffmpeg, one frame at a time."""
import numpy as np


class VideoWriter:
    """Frames go straight to the encoder; nothing is held in memory. Always `close()` it (or use
    `with`): ffmpeg writes the index of the MP4 only when its input ends."""

    def __init__(self, path: str, width: int, height: int, fps: float):
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise ValueError("yuv420p needs even frame sizes")
        self.path = path
        self.frames = 0
        self._writer = imageio_ffmpeg.write_frames(
            path, (width, height), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            macro_block_size=2, quality=7, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        self._writer.send(None)  # start ffmpeg

    def write(self, frame: np.ndarray):
        self._writer.send(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

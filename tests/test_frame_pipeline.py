"""run's frames are encoded and written in a worker thread (io/frame_pipeline.py): every frame, in
order, in a valid H.264 file; the simulation's thread does not wait for the encoder; what goes wrong
in the worker is raised on the simulation's thread."""
import threading

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest

from taichi_sph.io.frame_pipeline import FrameWriter
from taichi_sph.io.video import VideoWriter

from cli_helpers import video_info

W, H = 64, 48


def numbered(k: int) -> np.ndarray:
    """Frame k: a flat grey whose level says k (levels 12 apart survive H.264 with room to spare)."""
    return np.full((H, W, 3), 20 + 12 * k, np.uint8)


def level_of(frame: np.ndarray) -> int:
    return round((float(frame.mean()) - 20) / 12)


class BlockedVideo:
    """A video whose encoder is stuck until `go` is set; records what it got."""

    def __init__(self):
        self.go = threading.Event()
        self.got, self.closed = [], False

    def write(self, image):
        self.go.wait(timeout=10)  # a writer that waits for its encoder would wait here
        self.got.append(level_of(image))

    def close(self):
        self.closed = True


def test_the_video_has_every_frame_in_order_as_h264(tmp_path):
    path = tmp_path / "video.mp4"
    writer = FrameWriter(VideoWriter(str(path), W, H, fps=10), queue_frames=3)  # smaller than the run
    frames = 17
    for k in range(frames):
        writer.write(k, numbered(k))
    writer.close()
    info = video_info(path)
    assert info["codec"] == "h264" and info["pix_fmt"] == "yuv420p" and not info["decode_errors"]
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (W, H)
    levels = [level_of(np.frombuffer(raw, np.uint8).reshape(H, W, 3)) for raw in reader]
    assert levels == list(range(frames))
    assert writer.written == frames


def test_drawing_goes_on_while_the_encoder_is_busy(tmp_path):
    # The encoder takes nothing until released; the simulation's thread can still hand over a
    # queue's worth of frames (plus the one the worker holds) without waiting.
    video = BlockedVideo()
    writer = FrameWriter(video, str(tmp_path), queue_frames=4)
    for k in range(5):
        writer.write(k, numbered(k))
    assert video.got == [] and writer.written == 0
    video.go.set()
    writer.close()
    assert video.got == list(range(5)) and video.closed
    pngs = sorted(p.name for p in tmp_path.glob("frame_*.png"))
    assert pngs == [f"frame_{k:05d}.png" for k in range(5)]
    assert level_of(iio.imread(tmp_path / "frame_00003.png")) == 3


def test_a_failure_in_the_worker_is_raised_in_the_caller(tmp_path):
    class BrokenVideo(BlockedVideo):
        def write(self, image):
            if level_of(image) == 2:
                raise OSError("disk full")
            super().write(image)

    video = BrokenVideo()
    video.go.set()
    writer = FrameWriter(video)
    with pytest.raises(OSError, match="disk full"):  # from a later write(), or at the latest close()
        try:
            for k in range(4):
                writer.write(k, numbered(k))
        finally:
            writer.close()
    assert video.got == [0, 1] and video.closed  # the frames before it are in the file, which is closed

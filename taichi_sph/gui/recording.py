"""Recording the window: each frame as shown (fluid, ring and panel) into a streamed MP4.

`--record FILE.mp4` starts at the first frame; V starts and stops recordings (new files in
recordings/, named after the scene and the time). The file is closed on every way out, so it always
plays.
"""
import os
import sys
import time

import numpy as np

from ..io.video import VideoWriter

FOLDER = "recordings"  # for the V key, in the working folder


def window_rgb(window) -> np.ndarray:
    """What the window shows, as an (height, width, 3) uint8 image, top row first."""
    rgba = window.get_image_buffer_as_numpy()  # (width, height, 4) floats, y up
    rgb = np.clip(rgba[:, :, :3] * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(np.flipud(rgb.transpose(1, 0, 2)))


class ScreenRecorder:
    def __init__(self, fps: float):
        self.fps = fps
        self.writer = None
        self.size = None

    @property
    def active(self) -> bool:
        return self.writer is not None

    def start(self, path: str, width: int, height: int):
        self.stop()
        folder = os.path.dirname(path)
        if folder:
            os.makedirs(folder, exist_ok=True)
        self.size = (width - width % 2, height - height % 2)  # H.264 in yuv420p needs even sizes
        self.writer = VideoWriter(path, *self.size, self.fps)
        print(f"recording to {path}", file=sys.stderr)

    def toggle(self, scene: str, width: int, height: int):
        if self.active:
            self.stop()
        else:
            self.start(os.path.join(FOLDER, f"{scene}-{time.strftime('%Y%m%d-%H%M%S')}.mp4"), width, height)

    def capture(self, window):
        if self.writer is None:
            return
        image = window_rgb(window)
        w, h = self.size
        frame = np.zeros((h, w, 3), np.uint8)  # crop or pad: the window may have been resized
        frame[:min(h, image.shape[0]), :min(w, image.shape[1])] = image[:h, :w]
        self.writer.write(frame)

    def stop(self):
        if self.writer is not None:
            self.writer.close()
            print(f"wrote {self.writer.path} ({self.writer.frames} frames)", file=sys.stderr)
            self.writer = None

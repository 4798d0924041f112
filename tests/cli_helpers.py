"""Running the real command line in a subprocess, tiny scenes for it, and reading what it wrote."""
import os
import re
import subprocess
import sys

import numpy as np

from taichi_sph.config.keys import format_value
from taichi_sph.rendering.ggui import BACKGROUND, BOX_COLOR

BG = np.array(BACKGROUND) * 255
BOX = np.array(BOX_COLOR) * 255


def taichi_sph(*args, env=None, timeout=300, **kwargs) -> subprocess.CompletedProcess:
    """`python -m taichi_sph ARGS...`: the same program as the `taichi-sph` console script."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-m", "taichi_sph", *map(str, args)], capture_output=True,
                          text=True, env=full_env, timeout=timeout, **kwargs)


def popen(*args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "taichi_sph", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def error_line(result) -> str:
    """Bad input: exit 2, and stderr is exactly one line, starting `error:` (no traceback)."""
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def toml_text(sections: dict, blocks=()) -> str:
    lines = []
    for section, values in sections.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {format_value(v)}" for k, v in values.items()]
    for block in blocks:
        lines.append("[[block]]")
        lines += [f"{k} = {format_value(v)}" for k, v in block.items()]
    return "\n".join(lines) + "\n"


def tiny_2d(**overrides) -> str:
    """A small 2D dam break: 20×12 = 240 particles in a 2:1 box, a 160×80 frame."""
    sections = {
        "simulation": {"dim": 2, "duration": 0.5},
        "fluid": {"spacing": 0.02},
        "domain": {"lower": [0.0, 0.0], "upper": [1.0, 0.5]},
        "render": {"width": 160, "height": 80, "fps": 20.0},
    }
    blocks = [{"lower": [0.0, 0.0], "upper": [0.4, 0.24]}]
    for key, value in overrides.items():
        section, name = key.split("__")
        sections.setdefault(section, {})[name] = value
    return toml_text(sections, blocks)


def tiny_3d(**overrides) -> str:
    """A small 3D dam break: 8×10×8 = 640 particles, a 160×96 frame."""
    sections = {
        "simulation": {"dim": 3, "duration": 0.2},
        "fluid": {"spacing": 0.05},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [1.0, 0.8, 0.6]},
        "render": {"width": 160, "height": 96, "fps": 10.0},
    }
    blocks = [{"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.5, 0.4]}]
    for key, value in overrides.items():
        section, name = key.split("__")
        sections.setdefault(section, {})[name] = value
    return toml_text(sections, blocks)


def fluid_mask(image: np.ndarray) -> np.ndarray:
    """Pixels that are neither the background nor a container line: fluid."""
    img = image[..., :3].astype(float)
    far_from_bg = np.linalg.norm(img - BG, axis=-1) > 40
    far_from_box = np.linalg.norm(img - BOX, axis=-1) > 30
    return far_from_bg & far_from_box


def video_info(path) -> dict:
    """Codec, pixel format, size and the number of frames that decode, from ffmpeg itself."""
    import imageio_ffmpeg

    exe = imageio_ffmpeg.get_ffmpeg_exe()
    probe = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True, text=True)
    stream = re.search(r"Stream #\S+.*Video: (\w+).*?, (\w+)\(?.*?, (\d+)x(\d+)", probe.stderr)
    assert stream, probe.stderr
    decode = subprocess.run([exe, "-v", "error", "-i", str(path), "-f", "null", "-"], capture_output=True,
                            text=True)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    return {"codec": stream.group(1), "pix_fmt": stream.group(2),
            "size": (int(stream.group(3)), int(stream.group(4))), "frames": frames,
            "decode_errors": decode.returncode != 0 or decode.stderr.strip()}

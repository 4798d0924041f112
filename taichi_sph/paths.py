"""Where the repository's own files are: the default scene, and configs found from any folder.

Its own module because the command line and the window both need it, and the window must not
import the command line (that made an import cycle).
"""
from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = "configs/dam_break_2d.toml"


def find_config(path: str | os.PathLike | None) -> str:
    """A config path as given, or else relative to the repository (so the default works anywhere)."""
    path = str(path or DEFAULT_CONFIG)
    if not os.path.exists(path) and not os.path.isabs(path) and (REPO_ROOT / path).exists():
        return str(REPO_ROOT / path)
    return path

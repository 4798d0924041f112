"""Where the repository's own files are: the default scene, and configs found from any folder.

Its own module because the command line and the window both need it, and the window must not
import the command line (that made an import cycle).
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import UserError

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG = "configs/dam_break_2d.toml"


def find_config(path: str | os.PathLike | None) -> str:
    """A config path as given, or else relative to the repository (so the default works anywhere).
    None is the default scene; an empty path is refused, never taken for the default."""
    path = DEFAULT_CONFIG if path is None else os.fspath(path)
    if not path:
        raise UserError("expected a config file path, got an empty string", source="config")
    if not os.path.exists(path) and not os.path.isabs(path) and os.path.exists(REPO_ROOT / path):
        return str(REPO_ROOT / path)
    return path  # read_toml says what is wrong with it, if anything

"""The window's environment: what it needs there, and what its libraries leave there.

Is there a display to open a window on? Asked before Taichi's GLFW is: GLFW ends the whole process
(exit 1, "cannot initialize GLFW") when DISPLAY names no X server, so no `except` could catch it.
`problem()` says what is missing, in words, or None. It only looks for the server's socket and
connects to it (no X library, no handshake): a server that answers but refuses us is left to GLFW.

GGUI's Dear ImGui writes imgui.ini into the working folder: `imgui_ini_kept` puts back what was there.
"""
from __future__ import annotations

import contextlib
import os
import re
import socket
import sys

X11_SOCKETS = "/tmp/.X11-unix"
X11_TCP_BASE = 6000
PROBE_SECONDS = 2.0
# DISPLAY is [host]:number[.screen]; host may be empty, "unix", a name, an IPv4 address or [IPv6].
_DISPLAY = re.compile(r"^(?P<host>.*?):(?P<number>\d+)(?:\.\d+)?$")


def problem() -> str | None:
    """None where a window can be tried; else why not (one line, for `error:`)."""
    if sys.platform in ("darwin", "win32"):
        return None
    display, wayland = os.environ.get("DISPLAY"), os.environ.get("WAYLAND_DISPLAY")
    if display:
        return _x11(display)
    if wayland:
        return _wayland(wayland)
    return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def _x11(display: str) -> str | None:
    match = _DISPLAY.match(display)
    if match is None:
        return f"DISPLAY={display!r} is not of the form [host]:number[.screen]"
    host, number = match["host"], int(match["number"])
    if host.startswith("/"):  # a socket path (XQuartz's launchd form, some containers)
        return _connect_unix(display, host.rsplit(":", 1)[0])
    if host in ("", "unix"):
        path = f"{X11_SOCKETS}/X{number}"
        # Linux X servers also listen on an abstract socket of the same name (not a file).
        if sys.platform.startswith("linux") and _connect_unix(display, "\0" + path) is None:
            return None
        return _connect_unix(display, path)
    if X11_TCP_BASE + number > 65535:
        return f"DISPLAY={display!r} names display {number}: no such port"
    try:
        with socket.create_connection((host.strip("[]"), X11_TCP_BASE + number), PROBE_SECONDS):
            return None
    except (OSError, UnicodeError) as e:
        return f"no X server answers at DISPLAY={display!r} ({host}:{X11_TCP_BASE + number}: {_why(e)})"


def _wayland(name: str) -> str | None:
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if not os.path.isabs(name):
        if not runtime:
            return f"WAYLAND_DISPLAY={name!r} but XDG_RUNTIME_DIR is not set, where its socket would be"
        name = os.path.join(runtime, name)
    return _connect_unix(f"WAYLAND_DISPLAY={os.environ['WAYLAND_DISPLAY']!r}", name, server="Wayland compositor")


def _connect_unix(display: str, path: str, server: str = "X server") -> str | None:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(PROBE_SECONDS)
    try:
        sock.connect(path)
        return None
    except (OSError, ValueError) as e:
        shown = path.lstrip("\0")
        where = display if display.startswith("WAYLAND") else f"DISPLAY={display!r}"
        return f"no {server} answers at {where} ({shown}: {_why(e)})"
    finally:
        sock.close()


def _why(e: BaseException) -> str:
    return getattr(e, "strerror", None) or str(e) or type(e).__name__


IMGUI_INI = "imgui.ini"


@contextlib.contextmanager
def imgui_ini_kept():
    """The window's Dear ImGui (inside Taichi's GGUI) saves its panel layout to imgui.ini in the working
    folder, a name Taichi offers no way to change; the folder is the user's, so what stood there
    before the window (or nothing) is what stays after it."""
    try:
        with open(IMGUI_INI, "rb") as f:
            before = f.read()
    except FileNotFoundError:
        before = None
    except OSError:  # a folder or an unreadable file of that name: ImGui cannot write it either
        yield
        return
    try:
        yield
    finally:
        try:
            if before is None:
                if os.path.isfile(IMGUI_INI) and not os.path.islink(IMGUI_INI):
                    os.remove(IMGUI_INI)
            else:
                with open(IMGUI_INI, "rb") as f:
                    changed = f.read() != before
                if changed:  # written back as ImGui wrote it (through a link, if one stands there)
                    with open(IMGUI_INI, "wb") as f:
                        f.write(before)
        except OSError:
            pass

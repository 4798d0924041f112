"""The output folder of `run`, `batch`, `validate` and `view --record`: one mechanism that owns it.

An OutputDir
- resolves the folder once; a default folder (`output/<config name>/`) must resolve inside its root,
  so a config named `...toml` cannot make the run write into, and clear, the folder above;
- locks it (flock on a lock file holding our PID): a second run into the same folder is refused,
  naming the process that holds it;
- writes only inside it and never through a symbolic link (`claim` checks every path, files.py
  opens with O_NOFOLLOW and renames into place);
- keeps a manifest of every file it wrote, appended as each is claimed, so a later run into the same
  folder removes exactly those files, and never a file it did not write: a folder that holds one of
  our output names that no run of ours wrote is refused rather than overwritten.

While open, an OutputDir is registered here, and files.py claims every path it writes under it.
"""
from __future__ import annotations

import errno
import fcntl
import fnmatch
import os

from ..errors import UserError

LOCK_NAME = ".taichi-sph.lock"
MANIFEST_NAME = ".taichi-sph-files"
NAME_MAX = 255  # bytes in one file name on the usual file systems (ext4, xfs, tmpfs, btrfs)

_open_dirs: list[OutputDir] = []


def _within(path: str, root: str) -> bool:
    return os.path.commonpath([path, root]) == root


def check_name(name: str, source: str, key: str) -> None:
    """A file or folder name that the file system can hold: one component, not too long."""
    if not name or name in (".", "..") or os.sep in name or "\0" in name:
        raise UserError(f"{name!r} is not a file name: expected a name of one path component",
                        source=source, key=key)
    if len(os.fsencode(name)) > NAME_MAX:
        raise UserError(f"the name {name[:40]}... is {len(os.fsencode(name))} bytes long: expected at "
                        f"most {NAME_MAX} (the file system's limit on a file name)", source=source, key=key)


class OutputDir:
    """A folder that a run owns while it is open (a context manager).

    `claims`: the names, relative to the folder, that this kind of run writes (glob patterns allowed,
    e.g. "frames/frame_*.png"); any of them already there that no run of ours wrote is refused.
    `default_root`: for a default folder, the folder it must lie inside (e.g. "output").
    `clear`: remove what an earlier run of ours wrote here (a sweep's folder keeps its runs).
    `marker`: files that, all present, show a folder written before runs kept a manifest (or a
    function of the folder saying so); its claimed files then count as ours."""

    def __init__(self, path: str, claims=(), default_root: str | None = None, flag: str = "--out",
                 clear: bool = True, marker=()):
        self.given, self.flag, self.claims, self.clear = path, flag, tuple(claims), clear
        self.marker = marker if callable(marker) else tuple(marker)
        self.default_root = default_root
        self.root = None
        self._lock = self._manifest = None
        self._written: set[str] = set()

    # --- opening --------------------------------------------------------------------------------
    def __enter__(self) -> OutputDir:
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    def _bad(self, what: str) -> UserError:
        return UserError(what, source=self.given, key=self.flag)

    def open(self) -> OutputDir:
        self.root = os.path.realpath(self.given)
        if self.default_root is not None:
            top = os.path.realpath(self.default_root)
            if not _within(self.root, top) or self.root == top:
                raise UserError(f"the default output folder (named after the file) resolves to "
                                f"{self.root}, outside {self.default_root}{os.sep}: expected a file name "
                                f"that makes a folder name, or a folder given with --out", source=self.given)
        try:
            os.makedirs(self.root, exist_ok=True)
            self._take_lock()
        except OSError as e:
            raise self._bad(f"cannot write there ({e.strerror or e}): expected a folder that can be "
                            f"created and written") from None
        try:
            previous = self._read_manifest()
            self._check_claims(previous)
            if self.clear:
                self._remove(previous)
                previous = set()
            self._manifest = _open_nofollow(os.path.join(self.root, MANIFEST_NAME),
                                            os.O_WRONLY | os.O_CREAT | os.O_APPEND
                                            | (os.O_TRUNC if self.clear else 0))
            self._written = set(previous)
        except BaseException:
            self.close()
            raise
        _open_dirs.append(self)
        return self

    def _take_lock(self):
        path = os.path.join(self.root, LOCK_NAME)
        fd = _open_nofollow(path, os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                os.close(fd)
                raise
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise self._bad(f"another run (process {holder}) is writing into {self.root}: expected a "
                            f"folder that no other run is using") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock = fd

    def _read_manifest(self) -> set[str]:
        path = os.path.join(self.root, MANIFEST_NAME)
        if os.path.islink(path):
            raise self._bad(f"{MANIFEST_NAME} is a symbolic link: expected the folder of a taichi-sph run")
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                names = {line.rstrip("\n") for line in f}
        except FileNotFoundError:
            return self._legacy()
        # Only plain relative names inside the folder count: a manifest cannot point elsewhere.
        return {n for n in names if n and not os.path.isabs(n) and ".." not in n.split("/")}

    def _legacy(self) -> set[str]:
        if callable(self.marker):
            ours = self.marker(self.root)
        else:
            ours = bool(self.marker) and all(_plain_file(os.path.join(self.root, m)) for m in self.marker)
        return set(self._existing()) if ours else set()

    def _existing(self):
        """The claimed names present in the folder (relative, '/'-separated), links included."""
        for pattern in self.claims:
            parts = pattern.split("/")
            folder = os.path.join(self.root, *parts[:-1])
            if os.path.isdir(folder):
                for name in fnmatch.filter(os.listdir(folder), parts[-1]):
                    yield "/".join(parts[:-1] + [name])

    def _check_claims(self, ours: set[str]):
        """Refuse names this run will write that are symbolic links, or files no run of ours wrote."""
        for pattern in self.claims:
            if not self._inside(os.path.join(self.root, pattern)):
                folder = pattern.rsplit("/", 1)[0]
                raise self._bad(f"{folder} is a symbolic link: expected to write only inside the output "
                                f"folder")
        for rel in self._existing():
            path = os.path.join(self.root, rel)
            if os.path.islink(path):
                raise self._bad(f"{rel} is a symbolic link: expected to write only inside the output "
                                f"folder, never through a link")
            if rel not in ours and os.path.isfile(path):
                raise self._bad(f"{rel} is already there and no taichi-sph run wrote it: expected an "
                                f"empty folder or one of an earlier run (another --out keeps it)")

    def _remove(self, names: set[str]):
        folders = set()
        for rel in sorted(names):
            path = os.path.join(self.root, rel)
            if not self._inside(path):
                continue  # under a folder that is now a link: not ours to follow
            if os.path.isfile(path) and not os.path.islink(path):
                os.remove(path)
            folders.add(os.path.dirname(rel))
        for rel in sorted(folders, key=len, reverse=True):
            if rel:
                try:
                    os.rmdir(os.path.join(self.root, rel))
                except OSError:
                    pass  # not empty: something of the user's is in it

    def _inside(self, path: str) -> bool:
        """No link between the root and `path` (the path itself may be absent)."""
        rel = os.path.relpath(path, self.root)
        folder = self.root
        for part in rel.split(os.sep)[:-1]:
            folder = os.path.join(folder, part)
            if os.path.islink(folder):
                return False
        return not rel.startswith("..")

    # --- writing --------------------------------------------------------------------------------
    def claim(self, path: str) -> str:
        """Record that this run writes `path` (inside the folder), after checking no link is on the way."""
        path = os.path.join(os.path.realpath(os.path.dirname(path)), os.path.basename(path))
        rel = os.path.relpath(path, self.root)
        if rel.startswith("..") or not self._inside(os.path.join(self.root, rel)) or os.path.islink(path):
            raise _link_error(path)
        rel = rel.replace(os.sep, "/")
        if rel not in self._written:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            try:
                os.write(self._manifest, (rel + "\n").encode())
            except OSError as e:  # a full disk: name the file, as every write's error does
                raise OSError(e.errno, e.strerror, os.path.join(self.root, MANIFEST_NAME)) from None
            self._written.add(rel)
        return path

    def close(self):
        if self in _open_dirs:
            _open_dirs.remove(self)
        for fd in (self._manifest, self._lock):
            if fd is not None:
                os.close(fd)  # closing the lock file releases the flock
        self._manifest = self._lock = None


def owner(path: str) -> OutputDir | None:
    """The open OutputDir that `path` lies in, if any."""
    real = os.path.realpath(os.path.dirname(os.path.abspath(path)))
    for d in reversed(_open_dirs):
        if _within(real, d.root):
            return d
    return None


def claim(path: str) -> str:
    """files.py calls this for every path it writes: recorded in its folder's manifest, if one is open,
    and refused if a symbolic link stands there."""
    d = owner(path)
    if d is not None:
        return d.claim(path)
    if os.path.islink(path):
        raise _link_error(path)
    return path


def _link_error(path: str) -> UserError:
    """A link where a run writes: someone else's file may stand behind it. Bad input, exit 2."""
    return UserError("a symbolic link stands where the run writes, or on the way there: expected to "
                     "write only inside the output folder, never through a link", source=path)


def _plain_file(path: str) -> bool:
    return os.path.isfile(path) and not os.path.islink(path)


def _open_nofollow(path: str, flags: int, mode: int = 0o644) -> int:
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, mode)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise OSError(errno.ELOOP, "is a symbolic link: refusing to write through it", path) from None
        raise


def open_file(path: str, mode: str = "w", **kwargs):
    """open() for writing a claimed path, never through a symbolic link."""
    path = claim(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if "a" in mode else os.O_TRUNC)
    return os.fdopen(_open_nofollow(path, flags), mode, **kwargs)


def open_new(path: str, mode: str = "w", **kwargs):
    """A file that must not exist yet (a temporary name): O_EXCL, so no link or stale file is used."""
    return os.fdopen(_open_nofollow(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL), mode, **kwargs)

"""The output folder of `run`, `batch`, `validate` and `view --record`: one mechanism that owns it.

An OutputDir
- resolves the folder once; a default folder (`output/<config name>/`) must resolve inside its root,
  so a config named `...toml` cannot make the run write into, and clear, the folder above;
- locks it (flock on a lock file holding our PID): a second run into the same folder is refused,
  naming the process that holds it;
- writes only inside it and never through a symbolic link (`claim` checks every path, files.py
  opens with O_NOFOLLOW and renames into place);
- keeps a manifest of every file it wrote, appended as each is claimed. Only that manifest makes a
  folder's files ours: a later run into the folder removes exactly the files it lists, and a folder
  holding one of our output names that the manifest does not list (or that has no manifest) is
  refused, whatever the names or contents look like, unless the user said `overwrite` (--overwrite);
- leaves nothing behind when it refuses: the checks run before anything is created, and a run
  refused later (a UserError out of its `with` block) takes back what it made (its files, the lock,
  the manifest and the folders it created).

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


def listed(folder: str, name: str) -> bool:
    """Whether `folder`'s manifest says a run of ours wrote `name` there."""
    try:
        names = _manifest_names(os.path.realpath(folder))
    except OSError:  # a link or an unreadable file: not a list of ours
        return False
    return names is not None and name in names


class OutputDir:
    """A folder that a run owns while it is open (a context manager).

    `claims`: the names, relative to the folder, that this kind of run writes (glob patterns allowed
    in the last component, e.g. "frames/frame_*.png"); any of them already there that the folder's
    manifest does not list is refused, unless `overwrite`.
    `default_root`: for a default folder, the folder it must lie inside (e.g. "output").
    `clear`: remove what an earlier run of ours wrote here (a sweep's folder keeps its runs); with
    `overwrite`, also the claimed names no run of ours wrote."""

    def __init__(self, path: str, claims=(), default_root: str | None = None, flag: str = "--out",
                 clear: bool = True, overwrite: bool = False):
        self.given, self.flag, self.claims, self.clear = path, flag, tuple(claims), clear
        self.overwrite = overwrite
        self.default_root = default_root
        self.root = None
        self._lock = self._manifest = None
        self._written: set[str] = set()
        self._made: list[str] = []  # what open() created, to take back if the run is refused
        self._new: set[str] = set()  # files this run added to the manifest

    # --- opening --------------------------------------------------------------------------------
    def __enter__(self) -> OutputDir:
        self.open()
        return self

    def __exit__(self, kind, exc, tb):
        self.close(refused=isinstance(exc, UserError))

    def _bad(self, what: str) -> UserError:
        return UserError(what, source=self.given, key=self.flag)

    def check(self) -> None:
        """What open() would refuse, found without creating anything (a sweep checks its runs' folders
        before it starts any)."""
        self.root = os.path.realpath(self.given)
        if self.default_root is not None:
            top = os.path.realpath(self.default_root)
            if not _within(self.root, top) or self.root == top:
                raise UserError(f"the default output folder (named after the file) resolves to "
                                f"{self.root}, outside {self.default_root}{os.sep}: expected a file name "
                                f"that makes a folder name, or a folder given with --out", source=self.given)
        if os.path.lexists(self.root) and not os.path.isdir(self.root):
            raise self._bad("is not a folder: expected a folder, or a name for a new one")
        if os.path.isdir(self.root):
            self._check_claims()

    def open(self) -> OutputDir:
        self.check()  # before anything is created: a refused run leaves nothing
        try:
            self._make_folders()
            self._take_lock()
        except OSError as e:
            self.close(refused=True)
            raise self._bad(f"cannot write there ({e.strerror or e}): expected a folder that can be "
                            f"created and written") from None
        except BaseException:
            self.close(refused=True)
            raise
        try:
            previous = self._check_claims()  # again, now that no other run can change the folder
            if self.clear:
                self._remove(previous | (set(self._existing()) if self.overwrite else set()))
                previous = set()
            path = os.path.join(self.root, MANIFEST_NAME)
            if not os.path.lexists(path):
                self._made.append(path)
            self._manifest = _open_nofollow(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND
                                            | (os.O_TRUNC if self.clear else 0))
            self._written = set(previous)
        except BaseException as e:
            self.close(refused=isinstance(e, UserError))
            raise
        _open_dirs.append(self)
        return self

    def _make_folders(self):
        missing, folder = [], self.root
        while not os.path.lexists(folder):
            missing.append(folder)
            folder = os.path.dirname(folder)
        for folder in reversed(missing):
            os.mkdir(folder)
            self._made.append(folder)

    def _take_lock(self):
        path = os.path.join(self.root, LOCK_NAME)
        existed = os.path.lexists(path)
        fd = _open_nofollow(path, os.O_RDWR | os.O_CREAT)
        if not existed:
            self._made.append(path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                os.close(fd)
                raise
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if path in self._made:  # theirs now, not ours to take back
                self._made.remove(path)
            raise self._bad(f"another run (process {holder}) is writing into {self.root}: expected a "
                            f"folder that no other run is using") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock = fd

    def _read_manifest(self) -> set[str] | None:
        if os.path.islink(os.path.join(self.root, MANIFEST_NAME)):
            raise self._bad(f"{MANIFEST_NAME} is a symbolic link: expected the folder of a taichi-sph run")
        return _manifest_names(self.root)

    def _existing(self):
        """The claimed names present in the folder (relative, '/'-separated), links included."""
        for pattern in self.claims:
            parts = pattern.split("/")
            folder = os.path.join(self.root, *parts[:-1])
            if os.path.isdir(folder):
                for name in fnmatch.filter(os.listdir(folder), parts[-1]):
                    yield "/".join(parts[:-1] + [name])

    def _check_claims(self) -> set[str]:
        """The names the manifest lists; refuses names this run will write that are symbolic links or
        not plain files, and (unless `overwrite`) files the manifest does not list."""
        manifest = self._read_manifest()
        ours = set() if manifest is None else manifest
        for pattern in self.claims:
            if not self._inside(os.path.join(self.root, pattern)):
                folder = pattern.rsplit("/", 1)[0]
                raise self._bad(f"{folder} is a symbolic link: expected to write only inside the output "
                                f"folder")
            folder = pattern.rsplit("/", 1)[0] if "/" in pattern else ""
            if folder and os.path.lexists(os.path.join(self.root, folder)) and \
                    not os.path.isdir(os.path.join(self.root, folder)):
                raise self._bad(f"{folder} is there and is not a folder: expected to write {pattern} "
                                f"into it (another {self.flag} keeps it)")
        for rel in self._existing():
            path = os.path.join(self.root, rel)
            if os.path.islink(path):
                raise self._bad(f"{rel} is a symbolic link: expected to write only inside the output "
                                f"folder, never through a link")
            if not os.path.isfile(path):
                raise self._bad(f"{rel} is there and is not a file: expected to write a file of that name "
                                f"(another {self.flag} keeps it)")
            if rel not in ours and not self.overwrite:
                why = (f"there is no {MANIFEST_NAME} list of a run's files" if manifest is None
                       else f"{MANIFEST_NAME} does not list it")
                raise self._bad(f"{rel} is already there and no taichi-sph run wrote it ({why}): expected "
                                f"an empty folder or one of an earlier run (another {self.flag} keeps it; "
                                f"--overwrite replaces it)")
        return ours

    def _remove(self, names):
        folders = set()
        for rel in sorted(names):
            path = os.path.join(self.root, rel)
            if not self._inside(path):
                continue  # under a folder that is now a link: not ours to follow
            if _plain_file(path):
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
            self._new.add(rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            try:
                os.write(self._manifest, (rel + "\n").encode())
            except OSError as e:  # a full disk: name the file, as every write's error does
                raise OSError(e.errno, e.strerror, os.path.join(self.root, MANIFEST_NAME)) from None
            self._written.add(rel)
        return path

    def close(self, refused: bool = False):
        """Release the folder. `refused`: the run was refused (bad input), so take back what it made."""
        if self in _open_dirs:
            _open_dirs.remove(self)
        for fd in (self._manifest, self._lock):
            if fd is not None:
                os.close(fd)  # closing the lock file releases the flock
        self._manifest = self._lock = None
        if refused and self.root is not None:
            self._remove(self._new)
            for path in reversed(self._made):
                try:
                    os.rmdir(path) if os.path.isdir(path) and not os.path.islink(path) else os.remove(path)
                except OSError:
                    pass  # a folder the user has put something into meanwhile stays
        self._made, self._new = [], set()


def _manifest_names(root: str) -> set[str] | None:
    """The names a folder's manifest lists (None: it has none)."""
    try:
        fd = _open_nofollow(os.path.join(root, MANIFEST_NAME), os.O_RDONLY)
    except OSError as e:
        if e.errno in (errno.ENOENT, errno.ENOTDIR):
            return None
        raise
    with open(fd, encoding="utf-8", errors="replace") as f:
        names = {line.rstrip("\n") for line in f}
    # Only plain relative names inside the folder count: a manifest cannot point elsewhere.
    return {n for n in names if n and not os.path.isabs(n) and ".." not in n.split("/")}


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

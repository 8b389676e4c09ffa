"""What the commands write: one output layer, so that nothing is lost and nothing is written
outside the output directory.

Every command's ``--out`` (``run``, ``compare``, ``sensitivity``, ``limit``, and the sweep
engine) and ``wbc report DIR`` write through this module. Two modes:

**Replace** (:class:`OutputDirectory`: ``run``, ``compare``, ``sensitivity``, ``limit``)::

    with OutputDirectory(out, kind="comparison") as output:
        (output.path / "metrics.csv").write_text(...)   # output.path: the staging directory
    # here out is the new directory, complete, or (on any error or signal) the old one

1. The target is resolved first (:func:`resolve_target`: absolute, ``.`` and ``..`` removed,
   symbolic links of its parents followed) and refused when it is a symbolic link, the root,
   the current directory or one of its parents, inside the output of another wbc command, a
   file, or a directory holding anything that is not listed in its manifest (below): an
   empty directory, or one every entry of which wbc wrote, may be replaced; ``thesis.tex``
   beside an old ``metrics.csv`` stops the command before any run.
2. The target is locked (:class:`TargetLock`): a second writer fails at once, naming the
   process that holds it. The lock file beside the target is removed on release (a killed
   writer's is taken over by the next one).
3. The staging directories and old copies left beside the target by killed commands are
   removed (or, if the target is missing because a command was killed between the two
   renames of step 5, the old copy is put back).
4. The results are written into a staging directory beside the target (same filesystem),
   ``.NAME.wbc-staging.HOST.PID.XXXX``: nothing is written into the target meanwhile.
5. On success the manifest is written into the staging directory, the old target is renamed
   aside (``.NAME.wbc-old.HOST.PID.XXXX``), the staging directory renamed to the target
   (SIGINT and SIGTERM are held back between the two renames), and the old copy deleted. On
   an error or a signal the staging directory is deleted and the target was never touched.

**In place** (:class:`ResumableDirectory`: the sweep engine, ``wbc report``): a directory
written file by file and kept across runs, so that an interrupted writer can resume::

    with ResumableDirectory(out, kind="sweep") as output:   # made if missing or empty; locked
        done = output.files                  # what earlier writers listed and wrote
        output.write("runs/000123.parquet", data)
        output.remove(["runs/000001.parquet"])  # deleted, then unlisted
        scratch = temporary_directory(output.path)  # other programs' files (Dask's)

The lock is held while the object is open (the leftovers of step 3 are removed on opening,
so an interrupted swap is undone first). Each file is first listed in the manifest, then
written atomically (:func:`write_atomic`), so a killed writer leaves at most a listed file
missing, never an unlisted one or a partial one; several files can be listed at once
(:meth:`ResumableDirectory.add`) before they are written by other means into
:meth:`ResumableDirectory.file` (atomically: a temporary name, then a rename). A directory of
another kind is refused, and so is overwriting a file that is not listed. No staging.
Temporary files and directories (``.NAME.XXXX.wbc-tmp``: :func:`temporary_file`,
:func:`temporary_directory`) are never listed: a writer removes its own, and the next
:class:`ResumableDirectory` of the directory removes those a killed writer left.

**Manifest** (:data:`MANIFEST`, JSON): the kind of output and every file and directory the
command wrote, relative to the directory. It alone decides whether a directory may be
replaced, and what :class:`ResumableDirectory` may overwrite.

**Names** (:func:`check_name`): the scenario names and run labels that name files are
checked when a scenario is loaded: :data:`NAME_RULE`.

Files and directories get the permissions the user's umask gives a new file or directory
(``0o644`` and ``0o755`` under the usual ``022``), although they are made as private
temporaries (``tempfile`` makes them ``0o600`` and ``0o700``) and renamed into place.
The lock (``fcntl.flock``) needs a POSIX system; over NFS it holds as far as the mount's
locking does.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import re
import secrets
import shutil
import signal
import socket
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePosixPath
from typing import NamedTuple

from wbc.exceptions import OutputError, brief, shorten

__all__ = [
    "MANIFEST",
    "MAX_NAME_LENGTH",
    "NAME_RULE",
    "Manifest",
    "OutputDirectory",
    "ResumableDirectory",
    "TargetLock",
    "check_name",
    "make_output_dir",
    "make_public",
    "move_into_place",
    "mujoco_log",
    "read_manifest",
    "resolve_target",
    "temporary_directory",
    "temporary_file",
    "write_atomic",
]

logger = logging.getLogger("wbc.outputs")

MANIFEST = "wbc-manifest.json"
"""The manifest's file name, in the directory it describes."""

MAX_NAME_LENGTH = 64
"""Longest scenario name or run label, characters."""

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")

NAME_RULE = (
    f"1 to {MAX_NAME_LENGTH} characters among the letters A-Z and a-z, the digits, '.', '_' "
    "and '-', starting with a letter or a digit, without '__' (which separates the scenario "
    "and the label in log names)"
)
"""What :func:`check_name` accepts, as error messages and docs say it."""

_FORMAT = "wbc-output"
_TEMPORARY_SUFFIX = ".wbc-tmp"
_STAGING, _OLD, _LOCK = "wbc-staging", "wbc-old", "wbc-lock"
_HELD = (signal.SIGINT, signal.SIGTERM)


def check_name(name: object) -> str:
    """``name`` if it is a safe file name (:data:`NAME_RULE`).

    Raises:
        ValueError: It is not; the message says why (the value shortened).
    """
    if not isinstance(name, str):
        raise ValueError(f"must be a string, got {brief(name)}")
    if not name:
        raise ValueError("must not be empty")
    if len(name) > MAX_NAME_LENGTH or not _NAME.fullmatch(name) or "__" in name:
        raise ValueError(f"{brief(name)} is not a safe file name: use {NAME_RULE}")
    return name


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_public(path: Path | str) -> None:
    """Give a file or directory made by ``tempfile`` the mode of a plain new one (see the
    module docstring)."""
    base = 0o777 if Path(path).is_dir() else 0o666
    os.chmod(path, base & ~_umask())


def write_atomic(path: Path | str, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename.

    Readers see either the previous file or the complete new one, never a partial write; on
    failure the temporary file is removed and an existing ``path`` is left untouched. A
    temporary file left by a killed process (``.NAME.XXXX.wbc-tmp``) is removed by the next
    :class:`OutputDirectory` or :class:`ResumableDirectory` of that directory.

    Args:
        path: Destination; its parent directory is created if missing.
        data: Text (written as UTF-8, line ends as given) or bytes.

    Returns:
        ``path``.
    """
    path = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    tmp = temporary_file(path)
    try:
        tmp.write_bytes(payload)
        move_into_place(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def temporary_file(path: Path | str) -> Path:
    """A new empty file beside ``path``, named as :func:`write_atomic`'s temporary files
    (``.NAME.XXXX.wbc-tmp``), for a writer of its own (ffmpeg, say); :func:`move_into_place`
    then gives it its name. The caller removes it on failure.

    Args:
        path: The file it will become (or one in the same directory); its parent directory
            is created if missing.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=_TEMPORARY_SUFFIX, dir=path.parent)
    os.close(fd)
    return Path(name)


def temporary_directory(parent: Path | str, name: str = "scratch") -> Path:
    """A new empty directory in ``parent``, named as the temporary files
    (``.NAME.XXXX.wbc-tmp``), for files of other programs that are not part of the output
    (a Dask worker's): never listed in a manifest, removed by the caller when done, or else by
    the next :class:`ResumableDirectory` of ``parent``. Private (mode ``0o700``).
    """
    return Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=_TEMPORARY_SUFFIX, dir=parent))


def move_into_place(temporary: Path | str, path: Path | str) -> Path:
    """Flush a complete :func:`temporary_file` to disk, give it the mode of a plain new file
    and rename it to ``path`` (in the same directory) at once; returns ``path``."""
    with open(temporary, "rb+") as written:
        os.fsync(written.fileno())
    make_public(temporary)
    os.replace(temporary, path)
    return Path(path)


def make_output_dir(path: Path | str) -> Path:
    """Create ``path`` and its parents if missing (the bench's output directories).

    Raises:
        OutputError: It cannot be made: a file is in its place or on its way, or the
            permission is missing.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"cannot make the output directory {path}: a file is in its place")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the output directory {path}: {exc}") from exc
    return path


# ---------------------------------------------------------------------------- targets
def _inside(path: Path, directory: Path) -> bool:
    return path == directory or directory in path.parents


def resolve_target(path: Path | str, replace: bool = True) -> Path:
    """The absolute, normalised output directory ``path`` names, refused when unsafe.

    ``.`` and ``..`` are removed as the system would read the path (the parents' symbolic
    links followed); the last component itself must not be a symbolic link.

    Args:
        path: The output directory as given.
        replace: It is to be replaced, so it must not be, or contain, the current directory.

    Raises:
        OutputError: ``path`` is empty or holds a NUL character, is the root, a symbolic link
            (even a dangling one), the current directory or one of its parents (``replace``),
            or lies inside the output of another wbc command (a directory with a manifest).
    """
    text = os.fspath(path)
    if not text or "\0" in text:
        raise OutputError(f"{brief(text)} is not an output directory path")
    absolute = Path(os.path.abspath(text))
    parent = Path(os.path.realpath(absolute.parent))
    target = parent / absolute.name if absolute.name else parent
    if target == Path(target.anchor):
        raise OutputError(f"will not write to {text}: it is the root of the filesystem")
    if target.is_symlink():
        raise OutputError(
            f"will not write to {text}: it is a symbolic link (to "
            f"{brief(os.readlink(target))}); give the directory it points to, or another path"
        )
    try:
        cwd = Path(os.path.realpath(os.getcwd()))
    except OSError:  # the current directory was deleted: nothing to protect
        cwd = None
    if replace and cwd is not None and _inside(cwd, target):
        where = "the current directory" if cwd == target else "a parent of the current directory"
        raise OutputError(
            f"will not replace {text}: it is {where}; give a path outside it (e.g. a new "
            "subdirectory)"
        )
    for ancestor in target.parents:
        if (ancestor / MANIFEST).is_file():
            raise OutputError(
                f"will not write to {text}: it is inside {ancestor}, the output of another wbc "
                "command; give a path outside it"
            )
    return target


# ---------------------------------------------------------------------------- manifest
class Manifest(NamedTuple):
    """What a wbc command wrote into a directory.

    Attributes:
        kind: The output's kind (``"comparison"``, ``"sensitivity"``, ``"limit"``,
            ``"sweep"``).
        files: Files, relative POSIX paths.
        directories: Directories, relative POSIX paths.
    """

    kind: str
    files: frozenset[str]
    directories: frozenset[str]

    def lists(self, relative: str, is_dir: bool) -> bool:
        """Whether the entry ``relative`` (a POSIX path) is listed."""
        return relative in (self.directories if is_dir else self.files)


def read_manifest(directory: Path) -> Manifest | None:
    """The manifest of ``directory``, None when it has none.

    Raises:
        OutputError: The manifest cannot be read or is not one (damaged, or not wbc's).
    """
    path = Path(directory) / MANIFEST
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise OutputError(f"cannot read {path}: {exc.strerror}") from exc
    try:
        document = json.loads(text)
        if document.get("format") != _FORMAT or document.get("version") != 1:
            raise ValueError("not a wbc manifest")
        kind, files, directories = document["kind"], document["files"], document["directories"]
        if not isinstance(kind, str) or not all(isinstance(p, str) for p in [*files, *directories]):
            raise ValueError("wrong types")
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise OutputError(f"{path} is damaged or not a wbc manifest ({brief(exc)})") from exc
    return Manifest(kind, frozenset(files), frozenset(directories))


def _write_manifest(directory: Path, manifest: Manifest) -> None:
    document = {
        "format": _FORMAT,
        "version": 1,
        "kind": manifest.kind,
        "files": sorted(manifest.files),
        "directories": sorted(manifest.directories),
    }
    write_atomic(directory / MANIFEST, json.dumps(document, indent=1) + "\n")


def _entries(directory: Path) -> Iterator[tuple[str, os.DirEntry]]:
    """Every entry below ``directory`` as (relative POSIX path, entry), without following
    symbolic links; the manifest itself is left out."""
    pending = [(directory, "")]
    while pending:
        folder, prefix = pending.pop()
        with os.scandir(folder) as scan:
            for entry in scan:
                relative = f"{prefix}{entry.name}"
                if relative == MANIFEST:
                    continue
                yield relative, entry
                if entry.is_dir(follow_symlinks=False):
                    pending.append((Path(entry.path), relative + "/"))


def _manifest_of(directory: Path, kind: str) -> Manifest:
    """A manifest listing everything below ``directory`` (a staging directory)."""
    files: set[str] = set()
    directories: set[str] = set()
    for relative, entry in _entries(directory):
        (directories if entry.is_dir(follow_symlinks=False) else files).add(relative)
    return Manifest(kind, frozenset(files), frozenset(directories))


def _check_replaceable(target: Path) -> None:
    """Refuse to replace ``target`` unless it is missing, empty, or wholly wbc's (and every
    directory in it can be emptied)."""
    try:
        mode = os.lstat(target).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputError(f"cannot use {target} as the output directory: {exc.strerror}") from exc
    if not stat.S_ISDIR(mode):
        raise OutputError(f"cannot write the output to {target}: a file is in its place")
    if os.path.ismount(target):
        raise OutputError(f"will not replace {target}: it is a mount point")
    try:
        manifest = read_manifest(target)
        entries = _entries(target)
        first = next(entries, None)
        if first is None:
            return  # empty (or holding only a manifest)
        if manifest is None:
            raise OutputError(
                f"will not replace {target}: it is not empty and no wbc command wrote it (no "
                f"{MANIFEST}); give a new or empty directory"
            )
        for relative, entry in [first, *entries]:
            is_dir = entry.is_dir(follow_symlinks=False)
            if entry.is_symlink() or not (is_dir or entry.is_file(follow_symlinks=False)):
                problem = "a symbolic link" if entry.is_symlink() else "not a regular file"
                raise OutputError(
                    f"will not replace {target}: {relative} is {problem}, which wbc never "
                    "writes; move it away or give another directory"
                )
            if not manifest.lists(relative, is_dir):
                raise OutputError(
                    f"will not replace {target}: {shorten(relative, 200)} was not written by "
                    f"wbc (it is not in {MANIFEST}); move it away or give another directory"
                )
        for folder in [target, *(target / r for r, e in _entries(target) if e.is_dir())]:
            if not os.access(folder, os.W_OK | os.X_OK):
                raise OutputError(
                    f"will not replace {target}: {folder} is not writable, so its files "
                    "could not be removed (make it writable, or give another directory)"
                )
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot inspect {target}: {exc}") from exc


# ---------------------------------------------------------------------------- lock
def _host() -> str:
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:40] or "host"


class TargetLock:
    """An exclusive lock on an output directory: ``fcntl.flock`` on ``.NAME.wbc-lock``
    beside it, which holds the owner's pid and host; removed when released.

    Args:
        target: The output directory (resolved; it need not exist, its parent must).

    Raises:
        OutputError: (on :meth:`acquire`) Another process holds the lock, or the lock file
            cannot be made.
    """

    def __init__(self, target: Path) -> None:
        self.target = target
        self.path = target.parent / f".{target.name}.{_LOCK}"
        self._fd: int | None = None

    def acquire(self) -> TargetLock:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise OutputError(
                    f"cannot lock the output directory {self.target} ({self.path}): {exc.strerror}"
                ) from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                owner = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown"
                os.close(fd)
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise OutputError(f"cannot lock {self.path}: {exc.strerror}") from exc
                raise OutputError(
                    f"another wbc command is writing {self.target} ({owner}); wait for it to "
                    "finish, or give another directory"
                ) from None
            try:  # the lock file may have been removed and made again meanwhile
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> TargetLock:
        return self.acquire()

    def __exit__(self, *exc_info: object) -> None:
        self.release()


# ---------------------------------------------------------------------------- leftovers
def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(target: Path, role: str) -> Iterator[Path]:
    """Staging directories or old copies of ``target`` (``role``) made on this host by a
    process that has died."""
    prefix = f".{target.name}.{role}."
    host = _host()
    try:
        names = os.listdir(target.parent)
    except OSError:
        return
    for name in names:
        if not name.startswith(prefix):
            continue
        parts = name[len(prefix) :].split(".")
        if len(parts) != 3 or not parts[1].isdigit():
            continue
        if parts[0] != host or _pid_alive(int(parts[1])):
            logger.warning("%s: left as it is (its writer may be alive)", target.parent / name)
            continue
        yield target.parent / name


def _clean_leftovers(target: Path) -> None:
    """Remove what killed writers of ``target`` left beside it (call with the lock held):
    their staging directories and old copies, or put an old copy back if a writer was
    killed between the two renames of a swap."""
    for old in _leftovers(target, _OLD):
        if not os.path.lexists(target):
            logger.warning("%s: restored from %s (a swap was interrupted)", target, old.name)
            os.rename(old, target)
        else:
            shutil.rmtree(old, ignore_errors=True)
    for staging in _leftovers(target, _STAGING):
        logger.info("removing %s, left by a killed command", staging)
        shutil.rmtree(staging, ignore_errors=True)


def _clean_temporaries(directory: Path) -> None:
    """Remove the temporary files (:func:`write_atomic`) and directories
    (:func:`temporary_directory`) killed writers left below ``directory`` (call with the lock
    held)."""
    with contextlib.suppress(OSError):
        for relative, entry in list(_entries(directory)):
            name = PurePosixPath(relative).name
            if not (name.startswith(".") and name.endswith(_TEMPORARY_SUFFIX)):
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)
            elif entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM received in the block are delivered after it, to the handlers in
    place before it (a signal mask would not do: the kernel gives a signal to any thread that
    does not block it, and Python then runs its handler in the main thread at once). Only the
    main thread runs Python's handlers: elsewhere nothing needs holding."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {n: signal.signal(n, lambda s, f: received.append(s)) for n in _HELD}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
        for signum in received:
            os.kill(os.getpid(), signum)


def _make_parents(target: Path) -> list[Path]:
    """Make the missing parents of ``target``; returns those made, deepest first."""
    missing = []
    for folder in target.parents:
        if os.path.lexists(folder):
            break
        missing.append(folder)
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except OSError as exc:
            _remove_empty(missing)
            raise OutputError(f"cannot make the output directory {target}: {exc}") from exc
    if not target.parent.is_dir():
        raise OutputError(
            f"cannot make the output directory {target}: {target.parent} is not a directory"
        )
    return missing


def _remove_empty(folders: Iterable[Path]) -> None:
    for folder in folders:
        with contextlib.suppress(OSError):
            folder.rmdir()


def _resolved_path(root: Path, relative: str | Path) -> Path:
    """``root / relative`` for a relative path that stays inside ``root``."""
    parts = PurePosixPath(os.fspath(relative)).parts
    if (
        not parts
        or PurePosixPath(os.fspath(relative)).is_absolute()
        or any(p in ("..", ".", "") or "\0" in p for p in parts)
    ):
        raise OutputError(f"{brief(os.fspath(relative))} is not a path inside {root}")
    return root.joinpath(*parts)


# ---------------------------------------------------------------------------- replace
class OutputDirectory:
    """An output directory written whole into a staging directory, then swapped in (the
    replace mode of the module docstring). A context manager: on a clean exit the results
    replace the target, on an exception (a signal included) the target is left as it was.

    Args:
        target: The output directory (see :func:`resolve_target`).
        kind: What is written, recorded in the manifest (``"comparison"``, ...).

    Attributes:
        target: The resolved output directory.
        path: The staging directory, where everything is written (while open).

    Raises:
        OutputError: (on entering) The target is refused, locked by another writer, or the
            staging directory cannot be made beside it; nothing is then written.
    """

    def __init__(self, target: Path | str, kind: str) -> None:
        self.requested = os.fspath(target)
        self.kind = kind
        self.target = resolve_target(target)
        self.path = self.target  # set to the staging directory on entering
        self._lock: TargetLock | None = None
        self._made: list[Path] = []

    def __enter__(self) -> OutputDirectory:
        self._made = _make_parents(self.target)
        try:
            self._lock = TargetLock(self.target).acquire()
            _clean_leftovers(self.target)
            _check_replaceable(self.target)
            self.path = self._mkdtemp(_STAGING)
        except BaseException:
            self._close()
            raise
        return self

    def _sibling(self, role: str, suffix: str = "") -> Path:
        """``.NAME.ROLE.HOST.PID.SUFFIX`` beside the target (see :func:`_leftovers`)."""
        return self.target.parent / f".{self.target.name}.{role}.{_host()}.{os.getpid()}.{suffix}"

    def _mkdtemp(self, role: str) -> Path:
        prefix = self._sibling(role).name
        try:
            path = Path(tempfile.mkdtemp(prefix=prefix, dir=self.target.parent))
        except OSError as exc:
            raise OutputError(f"cannot write beside {self.target}: {exc.strerror}") from exc
        make_public(path)
        return path

    def file(self, relative: str | Path) -> Path:
        """The path of ``relative`` in the staging directory (its parents made)."""
        path = _resolved_path(self.path, relative)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def write(self, relative: str | Path, data: str | bytes) -> Path:
        """Write one file of the output (atomically, :func:`write_atomic`)."""
        return write_atomic(self.file(relative), data)

    def __exit__(self, exc_type: object, exc: object, traceback: object) -> None:
        try:
            if exc_type is None:
                self._commit()
        except OutputError:
            raise
        except OSError as error:  # a full disk while the manifest is written, say
            exc = error
        finally:
            self._close()
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(
                f"cannot write the output directory {self.target} (left as it was): {exc}"
            ) from exc

    def _commit(self) -> None:
        _write_manifest(self.path, _manifest_of(self.path, self.kind))
        try:
            _check_replaceable(self.target)  # again: someone may have added a file meanwhile
        except OutputError as exc:
            kept = self._keep_staging()
            raise OutputError(f"{exc}; the new output is in {kept}") from exc
        old = None
        try:
            with _signals_held():
                if os.path.lexists(self.target):
                    old = self._sibling(_OLD, secrets.token_hex(4))
                    os.rename(self.target, old)
                os.rename(self.path, self.target)
        except OSError as exc:
            if old is not None and not os.path.lexists(self.target):
                os.rename(old, self.target)
                old = None
            raise OutputError(f"cannot move the output into {self.target}: {exc}") from exc
        finally:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)  # a killed run's: see _clean_leftovers
        self.path = self.target

    def _keep_staging(self) -> Path:
        kept = self.target.with_name(f"{self.target.name}.new")
        n = 1
        while os.path.lexists(kept):
            n += 1
            kept = self.target.with_name(f"{self.target.name}.new{n}")
        os.rename(self.path, kept)
        self.path = kept
        return kept

    def _close(self) -> None:
        if self.path != self.target and self.path.name.startswith(f".{self.target.name}."):
            shutil.rmtree(self.path, ignore_errors=True)
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        if not os.path.lexists(self.target):
            _remove_empty(self._made)
        self._made = []


# ---------------------------------------------------------------------------- in place
class ResumableDirectory:
    """An output directory written in place, file by file, under a lock (the in-place mode
    of the module docstring): a sweep's results, or ``wbc report`` rewriting ``index.html``.

    Args:
        target: The output directory (see :func:`resolve_target`; being, or containing, the
            current directory is allowed here: nothing but what wbc listed is ever removed).
        kind: The kind of output; an existing directory must have a manifest of this kind,
            or be empty (with ``create``).
        create: Make the directory when missing, or use it when empty (else refuse it).

    Attributes:
        target: The resolved directory; ``path`` is the same.
        files: The listed files that exist (finished by earlier writers or by this one).

    Raises:
        OutputError: (on entering) The directory is missing (``create=False``), not empty
            and not wbc's, of another kind, or locked by another writer.
    """

    def __init__(self, target: Path | str, kind: str, create: bool = True) -> None:
        self.kind, self.create = kind, create
        self.target = self.path = resolve_target(target, replace=False)
        self._lock: TargetLock | None = None
        self._manifest = Manifest(kind, frozenset(), frozenset())

    def __enter__(self) -> ResumableDirectory:
        target = self.target
        if not self.create and not target.parent.is_dir():
            raise OutputError(f"{target}: no such directory")
        made = _make_parents(target)
        created = began = False
        try:
            self._lock = TargetLock(target).acquire()
            _clean_leftovers(target)  # an interrupted swap's old copy is put back first
            if os.path.lexists(target) and not target.is_dir():
                raise OutputError(f"cannot write the output to {target}: a file is in its place")
            if not target.is_dir():
                if not self.create:
                    raise OutputError(f"{target}: no such directory")
                try:
                    target.mkdir()
                except OSError as exc:
                    raise OutputError(f"cannot make {target}: {exc.strerror}") from exc
                created = True
            if self.create and not os.listdir(target):
                began = True
                _write_manifest(target, self._manifest)
            manifest = read_manifest(target)
            if manifest is None:
                raise OutputError(
                    f"{target} is not a {self.kind} directory written by wbc (no {MANIFEST})"
                    + ("; it is not empty: give a new or empty directory" if self.create else "")
                )
            if manifest.kind != self.kind:
                raise OutputError(
                    f"{target} is not a {self.kind} directory: wbc wrote a {manifest.kind} there"
                )
            self._manifest = manifest
            _clean_temporaries(target)
        except BaseException:
            if began:
                with contextlib.suppress(OSError):
                    (target / MANIFEST).unlink()
            if created:
                _remove_empty([target])
            self.close()
            _remove_empty(made)
            raise
        return self

    @property
    def files(self) -> frozenset[str]:
        return frozenset(f for f in self._manifest.files if (self.target / f).is_file())

    def add(self, relatives: Iterable[str | Path]) -> None:
        """List files (and their directories) in the manifest before they are written.

        Raises:
            OutputError: A path leaves the directory, or names an existing entry that is not
                listed (never overwritten), or the manifest cannot be written.
        """
        files, directories = set(self._manifest.files), set(self._manifest.directories)
        for relative in relatives:
            path = _resolved_path(self.target, relative)
            posix = path.relative_to(self.target).as_posix()
            if posix == MANIFEST:
                raise OutputError(f"{MANIFEST} is the manifest's own name")
            if posix not in files and os.path.lexists(path):
                raise OutputError(
                    f"will not overwrite {path}: it was not written by wbc (not in {MANIFEST})"
                )
            files.add(posix)
            directories.update(p.as_posix() for p in PurePosixPath(posix).parents if p.parts)
        self._record(Manifest(self.kind, frozenset(files), frozenset(directories)))

    def file(self, relative: str | Path) -> Path:
        """The path of a listed file (its parents made), for a writer of its own."""
        path = _resolved_path(self.target, relative)
        if path.relative_to(self.target).as_posix() not in self._manifest.files:
            raise OutputError(f"{path} is not listed in {MANIFEST}: add() it first")
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def write(self, relative: str | Path, data: str | bytes) -> Path:
        """List one file, then write it atomically (:func:`write_atomic`)."""
        self.add([relative])
        return write_atomic(self.file(relative), data)

    def remove(self, relatives: Iterable[str | Path]) -> None:
        """Delete listed files, then unlist them (a writer killed in between leaves a listed
        file missing, never an unlisted one).

        Raises:
            OutputError: A path is not a listed file, or cannot be deleted, or the manifest
                cannot be written.
        """
        files = set(self._manifest.files)
        for relative in relatives:
            path = _resolved_path(self.target, relative)
            posix = path.relative_to(self.target).as_posix()
            if posix not in files:
                raise OutputError(f"will not remove {path}: it is not listed in {MANIFEST}")
            try:
                path.unlink(missing_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot remove {path}: {exc.strerror}") from exc
            files.discard(posix)
        self._record(self._manifest._replace(files=frozenset(files)))

    def _record(self, manifest: Manifest) -> None:
        """Write ``manifest`` if it differs from the one on disk."""
        if manifest != self._manifest:
            try:
                _write_manifest(self.target, manifest)
            except OSError as exc:
                raise OutputError(f"cannot write {self.target / MANIFEST}: {exc}") from exc
            self._manifest = manifest

    def close(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# ---------------------------------------------------------------------------- MuJoCo
@contextlib.contextmanager
def mujoco_log(directory: Path | None) -> Iterator[None]:
    """MuJoCo's warnings and errors go to ``directory / "MUJOCO_LOG.TXT"`` (None: to no
    file, only to the console), not to the current directory, for the block's duration.
    The setting is the process's: workers set it themselves (:func:`set_mujoco_log`)."""
    import mujoco

    previous = mujoco.MjLogConfig.get()
    saved = (previous.logfile, previous.logto_file)
    set_mujoco_log(directory)
    try:
        yield
    finally:
        config = mujoco.MjLogConfig.get()
        config.logfile, config.logto_file = saved
        config.set()


def set_mujoco_log(directory: Path | None) -> None:
    """Send MuJoCo's log file into ``directory`` (None: no file) for this process."""
    import mujoco

    config = mujoco.MjLogConfig.get()
    if directory is None:
        config.logto_file = False
    else:
        config.logfile = os.fspath(Path(directory) / "MUJOCO_LOG.TXT")
        config.logto_file = True
    config.set()

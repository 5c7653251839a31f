"""Output files written atomically: a temporary file in the same folder, renamed into place.

Every file nanofb writes (netCDF, PNG, TOML, the report, JUnit XML, cache entries)
goes through this module. A reader, or the user after Ctrl-C, sees either the
old file or the complete new one, never a partial one: the data go to a hidden
temporary file ``.NAME.XXXX.part`` beside the target, are flushed to disk, and
``os.replace`` renames it onto the target (atomic on POSIX and Windows within
one file system). If the writer raises (or is interrupted), the temporary file
is removed and the target is untouched.

:func:`atomic_path` serves libraries that write by file name (xarray,
matplotlib): it yields the temporary path to hand them. The suffix of the
target is kept on the temporary name, so a library that picks its format from
the suffix picks the same one.

:func:`output_path` checks a target before any work is done, so that a bad
``-o`` fails in a second with one line rather than after a long run:
:class:`OutputPathError` says what is wrong (missing folder, a folder in place
of the file, a parent that is a file, no write permission, a full disk).

One writer per target
---------------------
Every write holds an exclusive lock on ``.NAME.lock`` beside the target
(``fcntl.flock``; POSIX only, elsewhere there is no lock): :func:`output_lock`
takes it without waiting -- a command takes it when it checks its ``-o``, before
any work, and holds it to the end, so that a second process writing the same
file is told at once (:class:`OutputBusyError`) instead of both finishing and
the last one winning -- and :func:`atomic_path` takes it for the write itself
unless this process holds it already (waiting up to :data:`LOCK_WAIT_S`).

Because a temporary file exists only while its writer holds the lock, whoever
acquires the lock knows that every ``.NAME.XXXXXXXX.part*`` beside the target
belongs to a writer that died (SIGKILL, power loss) and removes it: the
temporary files of a killed run are removed by the next run on the same target.
The lock file is removed on release (and a lock won on a file that was removed
meanwhile is retried), so no lock file stays behind either.

A full disk (``ENOSPC``, ``EDQUOT``, or a library's own error while the file
system has no space left, such as netCDF's "HDF error") is an
:class:`OutputPathError` naming the target and the reason; so is any other
``OSError`` of the write (``EIO``, ``EROFS``): the command line reports it in one
line with exit 2.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import signal
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks
    fcntl = None  # type: ignore[assignment]

__all__ = ["atomic_path", "atomic_text_stream", "atomic_write_bytes", "atomic_write_text", "atomic_savefig",
           "output_path", "output_dir", "output_lock", "OutputPathError", "OutputBusyError", "private_key",
           "LOCK_WAIT_S"]

#: Longest wait of :func:`atomic_path` for another process's write of the same target [s].
LOCK_WAIT_S = 30.0
#: Below this many free bytes a writer's failure is reported as a full disk.
_FULL_BYTES = 1 << 20


class OutputPathError(OSError):
    """An output path that cannot be written; ``str(err)`` is one line naming the path and the reason."""

    def __init__(self, path: str | os.PathLike[str], reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"cannot write {self.path!r}: {reason}")

    def __str__(self) -> str:
        return f"cannot write {self.path!r}: {self.reason}"


class OutputBusyError(OutputPathError):
    """Another process is writing the same target (it holds the lock beside it)."""


def output_path(path: str | os.PathLike[str], *, make_parents: bool = False) -> Path:
    """Check that a file can be written at ``path`` (without writing it) and return it.

    Parameters
    ----------
    path : str or path-like
        The file to be written.
    make_parents : bool
        Create missing parent folders (else a missing folder is an error).

    Raises
    ------
    OutputPathError
        The path names an existing folder, its folder is missing (or is a
        file), or the folder is not writable.
    """
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise OutputPathError(path, "not a file name")
    if p.is_dir():
        raise OutputPathError(p, "is a folder, expected a file name")
    parent = p.parent
    for anc in (parent, *parent.parents):
        if anc.exists():
            if not anc.is_dir():
                raise OutputPathError(p, f"{str(anc)!r} is a file, not a folder")
            break
    if not parent.is_dir():
        if not make_parents:
            raise OutputPathError(p, f"folder {str(parent)!r} does not exist")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise OutputPathError(p, f"cannot create folder {str(parent)!r} ({reason})") from None
    _probe(parent, p)
    return p


def output_dir(path: str | os.PathLike[str], *, create: bool = True) -> Path:
    """Check (and by default create) an output folder; returns it.

    Raises
    ------
    OutputPathError
        ``path`` or one of its parents is a file, it cannot be created, or it
        is not writable.
    """
    p = Path(path)
    if str(path) == "":
        raise OutputPathError(path, "not a folder name")
    for anc in (p, *p.parents):
        if anc.exists():
            if not anc.is_dir():
                what = "is a file" if anc == p else f"{str(anc)!r} is a file"
                raise OutputPathError(p, f"{what}, expected a folder")
            break
    if not p.is_dir():
        if not create:
            raise OutputPathError(p, "folder does not exist")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(p, f"cannot create the folder ({exc.strerror or exc})") from None
    _probe(p, p)
    return p


def _probe(folder: Path, target: Path) -> None:
    """Create and remove a temporary file in ``folder`` (permission bits alone do not tell root)."""
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as exc:
        if _no_space(folder, exc):
            raise OutputPathError(target, _FULL) from None
        where = "folder is" if folder == target else f"folder {str(folder)!r} is"
        raise OutputPathError(target, f"{where} not writable ({exc.strerror or exc})") from None


_FULL = "no space left on the device"


def _no_space(folder: Path, exc: BaseException | None = None) -> bool:
    """Whether a failed write in ``folder`` is a full disk (the error says so, or the disk is full)."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
        return True
    try:
        st = os.statvfs(folder)
    except (OSError, AttributeError):
        return False
    return st.f_blocks > 0 and st.f_bavail * st.f_frsize < _FULL_BYTES  # /sys, /proc: no blocks at all


# ------------------------------------------------------------------ locks
#: Targets whose lock this process holds: resolved path -> (lock path, file descriptor).
_HELD: dict[str, tuple[Path, int]] = {}


def _lock_path(target: Path) -> Path:
    return target.parent / f".{target.name}.lock"


def _parts_of(target: Path) -> Iterator[Path]:
    """Temporary files :func:`atomic_path` makes for ``target`` (``.NAME.XXXXXXXX.part[SUFFIX]``)."""
    pattern = re.compile(rf"\.{re.escape(target.name)}\.[A-Za-z0-9_]{{8}}\.part{re.escape(target.suffix)}")
    try:
        names = os.listdir(target.parent)
    except OSError:
        return
    for name in names:
        if pattern.fullmatch(name):
            yield target.parent / name


def _try_lock(lock: Path) -> int | None:
    """A descriptor holding ``lock`` exclusively, or ``None`` if another process holds it."""
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(lock, follow_symlinks=False))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # won a lock file its holder removed on release: take the new one


def _acquire(target: Path, *, wait: float) -> bool:
    """Take the lock of ``target`` (False: this process holds it already). Removes stale temporaries.

    Raises
    ------
    OutputBusyError
        Another process still holds it after ``wait`` seconds.
    """
    if fcntl is None:
        return False
    key = str(target.resolve())
    if key in _HELD:
        return False
    lock = _lock_path(target)
    deadline = time.monotonic() + wait
    try:
        fd = _try_lock(lock)
        while fd is None and time.monotonic() < deadline:
            time.sleep(0.05)
            fd = _try_lock(lock)
    except OSError as exc:
        if _no_space(target.parent, exc):
            raise OutputPathError(target, _FULL) from None
        raise OutputPathError(target, f"cannot lock it ({exc.strerror or exc})") from None
    if fd is None:
        raise OutputBusyError(target, f"another process is writing it (it holds {lock.name}); "
                              "wait for it or choose another file")
    _HELD[key] = (lock, fd)
    for stale in _parts_of(target):  # we hold the lock: no live writer owns them
        stale.unlink(missing_ok=True)
    return True


def _release(target: Path) -> None:
    lock, fd = _HELD.pop(str(target.resolve()))
    try:
        lock.unlink(missing_ok=True)  # before unlocking: a waiter then sees a removed file and retries
    finally:
        os.close(fd)


@contextmanager
def output_lock(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the write lock of ``path`` for the block, without waiting (see the module notes).

    Entering removes the temporary files that killed writers left beside ``path``.
    Re-entering for a target this process holds already is a no-op.

    Raises
    ------
    OutputBusyError
        Another process holds it (a second writer of the same file).
    OutputPathError
        The path cannot be written (see :func:`output_path`).
    """
    target = output_path(path)
    mine = _acquire(target, wait=0.0)
    try:
        yield target
    finally:
        if mine:
            _release(target)


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    Use it for libraries that write by name::

        with atomic_path("run.nc") as tmp:
            ds.to_netcdf(tmp)

    If the block raises (also ``KeyboardInterrupt``), the temporary file is
    deleted and ``path`` keeps its old content. An existing file's permission
    bits are kept.

    Raises
    ------
    OutputPathError
        The path cannot be written (see :func:`output_path`).
    """
    target = output_path(path)
    mine = _acquire(target, wait=LOCK_WAIT_S)
    try:
        try:
            fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".part{target.suffix}",
                                            dir=target.parent)
        except OSError as exc:
            raise OutputPathError(target, _FULL if _no_space(target.parent, exc)
                                  else exc.strerror or str(exc)) from None
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            tmp.unlink()  # the library creates the file itself (some refuse to overwrite)
            yield tmp
            if not tmp.exists():
                raise OutputPathError(target, "the writer produced no file")
            _fsync(tmp)
            _keep_mode(target, tmp)
            os.replace(tmp, target)
        except OutputPathError:
            tmp.unlink(missing_ok=True)
            raise
        except Exception as exc:
            tmp.unlink(missing_ok=True)
            if _no_space(target.parent, exc):
                said = " ".join(str(exc).split())[:80]
                what = "" if isinstance(exc, OSError) else f" ({type(exc).__name__}: {said})"
                raise OutputPathError(target, _FULL + what) from None
            if isinstance(exc, OSError):  # the device failed the write (EIO, EROFS, ...): name the file
                raise OutputPathError(target, exc.strerror or str(exc)) from None
            raise
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    finally:
        if mine:
            _release(target)


@contextmanager
def atomic_text_stream(path: str | os.PathLike[str], *, encoding: str = "utf-8") -> Iterator[TextIO]:
    """A text stream to a temporary file beside ``path``, renamed onto ``path`` on success.

    For text written piece by piece (the report's sections), never held whole in memory.
    """
    with atomic_path(path) as tmp, open(tmp, "x", encoding=encoding, newline="") as fh:
        yield fh


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module notes); returns the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "xb") as fh:
            fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see the module notes); returns the path."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_savefig(figure: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """``figure.savefig`` (matplotlib) to ``path`` atomically; returns the path.

    The format is the suffix of ``path`` (``.png``, ``.pdf``, ``.svg``, ...), PNG
    when it has none; the file is written at exactly ``path`` (matplotlib
    alone would append ``.png`` to a name without a suffix).

    Raises
    ------
    OutputPathError
        The path cannot be written (see :func:`output_path`).
    ValueError
        matplotlib does not know the format.
    """
    target = Path(path)
    kwargs.setdefault("format", target.suffix[1:].lower() or "png")
    with atomic_path(target) as tmp:
        figure.savefig(tmp, **kwargs)
    return target


def _fsync(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems do not support it: the rename is still atomic
        pass
    finally:
        os.close(fd)


def _keep_mode(target: Path, tmp: Path) -> None:
    """Give the new file the old file's permission bits, else the usual ``0o666 & ~umask``."""
    try:
        mode = target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    try:
        os.chmod(tmp, mode)
    except OSError:
        pass


# ------------------------------------------------------------ private key
def private_key(path: str | os.PathLike[str], *, nbytes: int = 32) -> bytes:
    """The secret key stored at ``path``, created there (``secrets``, mode 0600) on first use.

    The file is trusted only if it is a regular file (not a symbolic link) of
    exactly ``nbytes`` bytes, owned by this user and unreadable by group and
    others; any other file there is replaced by a fresh key (whatever it
    authenticated is then rebuilt). Creation is race-free: the key is written to
    a private temporary file (``mkstemp`` creates it 0600) and hard-linked to
    ``path``, which fails if another process created the key first -- then its
    key is read and used.

    Raises
    ------
    OSError
        The folder cannot be created or written (then nothing can be authenticated).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(4):
        key = _read_key(target, nbytes)
        if key is not None:
            return key
        fresh = secrets.token_bytes(nbytes)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(fresh)
                fh.flush()
                os.fsync(fh.fileno())
            if target.exists() or target.is_symlink():  # untrusted (checked above): replace it
                os.replace(tmp_name, target)
                return fresh
            try:
                os.link(tmp_name, target)
            except FileExistsError:  # another process created it first: read theirs
                continue
            return fresh
        finally:
            Path(tmp_name).unlink(missing_ok=True)
    raise OSError(f"cannot create the key {str(target)!r}")


def _read_key(path: Path, nbytes: int) -> bytes | None:
    """The key at ``path`` if the file is trustworthy (see :func:`private_key`), else ``None``."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return None
    except OSError:  # a symbolic link (ELOOP) or unreadable: not ours
        return None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        data = fh.read(nbytes + 1)
    owner_ok = not hasattr(os, "geteuid") or st.st_uid == os.geteuid()
    private = os.name != "posix" or not st.st_mode & 0o077
    if stat.S_ISREG(st.st_mode) and owner_ok and private and len(data) == nbytes:
        return data
    return None


# ------------------------------------------------------------ Ctrl-C while loading
def loading_interrupted(signum: int, frame: Any) -> None:
    """SIGINT handler of the command line's import phase: one line, exit 130, no traceback.

    Nothing has been written yet while the libraries load, so leaving at once is safe;
    :func:`nanofb.cli.main` puts back Python's handler before a command does any work.
    """
    os.write(2, b"nanofb: interrupted\n")
    os._exit(130)


def _guard_cli_loading() -> None:
    """Install :func:`loading_interrupted` when this process is the ``nanofb`` command line.

    This module is the first of nanofb that ``import nanofb`` loads (``nanofb/__init__.py``
    then loads sympy, pint, scipy: seconds), so a Ctrl-C there used to print a raw
    ``KeyboardInterrupt`` traceback. A library import (``import nanofb`` in a script or a
    notebook) keeps its handler.
    """
    argv = list(getattr(sys, "orig_argv", ()))
    as_module = "-m" in argv[1:-1] and argv[argv.index("-m", 1) + 1] == "nanofb"
    as_script = bool(sys.argv) and Path(sys.argv[0]).name == "nanofb"
    if ((as_module or as_script) and threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        signal.signal(signal.SIGINT, loading_interrupted)


_guard_cli_loading()

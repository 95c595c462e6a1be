"""Writes that never leave a half-written result: folders replaced in one step, lines appended whole.

* :func:`replace_folder` writes a set of files into a fresh hidden folder beside the target and then puts it
  in place of the target in one step (Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two renames with
  ``SIGINT`` deferred between them), so that the target is at every moment either the complete old folder
  or the complete new one. The old folder stays until the new one is complete; an error or an interrupt
  before the exchange removes the temporary folder and leaves the target untouched (disk full included).
* :func:`append` adds complete lines to a file in one locked, fsynced write; any failure (``ENOSPC``, a short
  write, an interrupt) cuts the file back to its length before the call, so no partial line of ours stays.
* :func:`create` makes a new file holding its first lines, or nothing at all.
* :func:`deferred_interrupts` holds ``SIGINT`` back across a critical section and re-delivers it afterwards.

These guard against interrupts and errors of this process (``SIGINT`` is held while a folder is set up, swapped
and cleaned and while a line is appended, then re-delivered as ``KeyboardInterrupt``; an ``OSError`` undoes the
partial work); after a power loss, the fsyncs make the renamed folder and every appended line durable.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import secrets
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Mapping

from .errors import InputError

__all__ = ["append", "create", "deferred_interrupts", "fsync_dir", "replace_folder"]

_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[Callable[[], bool]]:
    """Hold ``SIGINT`` back while the block runs, then re-deliver it (``KeyboardInterrupt`` after the block).

    Yields ``interrupted()``: True once a ``SIGINT`` is being held (a long block polls it to stop early).
    Only the main thread can install signal handlers; elsewhere the block runs as it is (``SIGINT`` raises
    ``KeyboardInterrupt`` in the main thread only).
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield lambda: bool(received)
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            signal.raise_signal(signal.SIGINT)


def fsync_dir(path: str) -> None:
    """Make a folder's entries (a created, renamed or removed file) durable; a no-op where folders cannot be opened."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # Windows: folders cannot be opened
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _lock(fd: int, exclusive: bool) -> None:
    """Advisory whole-file lock (POSIX); nothing where ``fcntl`` is missing."""
    if sys.platform != "win32":
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_UN)


def append(fd: int, data: bytes) -> None:
    """Append ``data`` (complete lines) to the file open at ``fd`` (``O_APPEND``) in one step, then fsync.

    On any failure -- an ``OSError`` such as ``ENOSPC``, a short write, an interrupt -- the file is cut back
    to its length before the call (only bytes of this call are ever cut) and the error propagates.
    """
    with deferred_interrupts():
        _lock(fd, True)
        try:
            start = os.fstat(fd).st_size
            try:
                _write_all(fd, data)
                os.fsync(fd)
            except BaseException:
                os.ftruncate(fd, start)
                raise
        finally:
            _lock(fd, False)


def create(path: str, data: bytes) -> None:
    """Create the file ``path`` holding ``data`` (fsynced, and its folder entry too), or leave no file at all.

    Raises ``FileExistsError`` when ``path`` exists (it is never overwritten).
    """
    with deferred_interrupts():
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            _write_all(fd, data)
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            os.unlink(path)
            raise
        os.close(fd)
        fsync_dir(os.path.dirname(os.path.abspath(path)))


def _exchange(a: str, b: str) -> bool:
    """Swap two paths in one step with Linux ``renameat2(RENAME_EXCHANGE)``; False where that is unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # no glibc >= 2.28
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):  # this kernel or file system cannot exchange
        return False
    raise OSError(code, os.strerror(code), b)


def _swap(new: str, target: str) -> None:
    """Put the folder ``new`` at ``target``; the old ``target`` (if any) ends up at ``new``."""
    if not os.path.lexists(target):
        os.rename(new, target)
    elif not _exchange(new, target):
        aside = new + ".old"
        os.rename(target, aside)
        os.rename(new, target)
        os.rename(aside, new)


def replace_folder(
    path: str | os.PathLike[str], files: Mapping[str, bytes], owned: Callable[[str], bool], argument: str = "path"
) -> str:
    """Put a folder holding exactly ``files`` (name -> bytes) at ``path``, in one step.

    Parameters
    ----------
    path : path
        The folder (created with its parents when missing; a symbolic link is followed).
    files : mapping of str to bytes
        File names (no folders) and their contents.
    owned : callable
        ``owned(name)`` is True for an entry of an existing folder that these writes may replace; any other
        entry makes the call refuse (nothing of the user's is deleted).
    argument : str
        The caller's name for ``path``, in error messages.

    Returns
    -------
    str
        The folder's real path.

    Raises
    ------
    InputError
        ``path`` is a file, or an existing folder holds entries that are not ``owned``, or its parent cannot
        be written.
    OSError
        A write failed (e.g. ``ENOSPC``); the old folder is then untouched and the temporary one removed.
    """
    target = os.path.realpath(os.fspath(path))
    if os.path.exists(target) and not os.path.isdir(target):
        raise InputError(argument, os.fspath(path), "is a file, not a folder", "pass a folder path")
    if os.path.isdir(target):
        foreign = sorted(name for name in os.listdir(target) if not owned(name))
        if foreign:
            raise InputError(
                argument,
                os.fspath(path),
                f"holds entries this write does not own ({', '.join(foreign[:5])}"
                f"{', ...' if len(foreign) > 5 else ''}): replacing the folder would delete them",
                "write into a folder of its own (a new one, or one written earlier by the same call)",
            )
    parent = os.path.dirname(target)
    temp = os.path.join(parent, f".{os.path.basename(target)}.{secrets.token_hex(4)}.partial")
    with deferred_interrupts() as interrupted:  # SIGINT stops the writing at the next file, never the cleanup
        try:
            os.makedirs(parent, exist_ok=True)
            os.mkdir(temp, 0o777)  # mode from the umask, as os.makedirs gives
        except PermissionError:
            raise InputError(
                argument, os.fspath(path), f"cannot be created: {parent} is not writable", "pick a writable folder"
            ) from None
        try:
            if os.path.isdir(target):
                shutil.copymode(target, temp)
            for name, data in files.items():
                if interrupted():
                    return target
                fd = os.open(os.path.join(temp, name), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                try:
                    _write_all(fd, data)
                    os.fsync(fd)
                finally:
                    os.close(fd)
            fsync_dir(temp)
            if not interrupted():
                _swap(temp, target)
                fsync_dir(parent)
        finally:
            shutil.rmtree(temp, ignore_errors=True)  # the old folder after the swap, else the unfinished new one
    return target

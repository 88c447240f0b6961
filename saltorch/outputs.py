"""Writing results so that no reader ever sees half a file: write beside it under a hidden name, then rename.

A rename within a folder is atomic, so a result file is either the old one, the new one, or absent; an
interrupted run leaves at most a hidden ``.name.partial`` that nothing reads. Folders of results are staged
the same way and moved into place by :func:`publish_folder`; :func:`folder_lock` keeps two live runs from
publishing into one folder.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "FolderBusy",
    "file_lock",
    "folder_lock",
    "publish_folder",
    "write_text",
]


class FolderBusy(OSError):
    """Another live process holds the lock of the folder (see :func:`file_lock`); ``holder``: its process id."""

    holder = "unknown"


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    os.replace(temporary, path)


def lock_path(target: str | os.PathLike) -> Path:
    """The hidden lock file beside ``target``: ``.<name>.lock`` in the same folder."""
    target = Path(target)
    return target.with_name(f".{target.name}.lock")


@contextlib.contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[Path]:
    """Hold an exclusive ``flock`` on the file ``path`` (made for it, this process's id written and synced in
    it, removed when the block ends) for the ``with`` block. The kernel drops the lock when the process dies,
    so a killed run never blocks the next one.

    Raises:
        FolderBusy: another process (or another holder in this one) has it; ``holder`` is its process id as
            written in the file ("unknown" when unreadable).
        OSError: the file cannot be made or written (a read-only or full location).
    """
    path = Path(path)
    while True:
        handle = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            holder = os.read(handle, 64).decode(errors="replace").strip() or "unknown"
            os.close(handle)
            if error.errno in (errno.EAGAIN, errno.EACCES):
                busy = FolderBusy(errno.EBUSY, f"another run (pid {holder}) holds it", str(path))
                busy.holder = holder
                raise busy from None
            raise
        try:
            same = os.path.samestat(os.fstat(handle), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(handle)  # the holder before us removed the file after we opened it: lock the new one
    try:
        try:
            os.ftruncate(handle, 0)
            os.write(handle, f"{os.getpid()}\n".encode())
            os.fsync(handle)  # a full location fails here, before any work
        except OSError:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
            raise
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(handle)


def folder_lock(target: str | os.PathLike) -> contextlib.AbstractContextManager[Path]:
    """Hold the lock of the result folder ``target`` (:func:`file_lock` on :func:`lock_path`, beside it; the
    parent folder must exist) for the ``with`` block.

    Raises:
        FolderBusy: another process (or another holder in this one) has it.

    >>> import tempfile
    >>> root = Path(tempfile.mkdtemp())
    >>> with folder_lock(root / "run"):
    ...     try:
    ...         with folder_lock(root / "run"):
    ...             pass
    ...     except FolderBusy as busy:
    ...         print("busy")
    busy
    >>> sorted(p.name for p in root.iterdir())  # the lock file goes with the lock
    []
    """
    return file_lock(lock_path(target))


def publish_folder(staging: str | os.PathLike, target: str | os.PathLike, replace: bool = True) -> None:
    """Move a finished ``staging`` folder to ``target``, replacing an older ``target`` only once the new one is
    whole (the old one is moved aside first, then removed).

    Args:
        replace: False raises :class:`FileExistsError` when ``target`` exists (and leaves both as they are).
    """
    staging, target = Path(staging), Path(target)
    if target.exists() and not replace:
        raise FileExistsError(errno.EEXIST, "exists", str(target))
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}")
        os.replace(target, old)
        os.replace(staging, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, target)

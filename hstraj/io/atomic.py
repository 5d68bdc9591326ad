"""Atomic file output: write to a temporary file beside the target, fsync, then rename.

Every file hstraj writes (CSV, JSON, plots, HTML) goes through this module, so a crash, a
full disk or an exception in the middle of a writer never leaves a half-written file: the
target either keeps its old content or gets the complete new one (``os.replace`` is atomic
on POSIX and Windows when source and target are in the same folder).
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hstraj.errors import HstrajError, OutputError

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "check_replaceable"]


def _reason(exc: BaseException, path: Path) -> str:
    """Turn an exception into a sentence that says what went wrong and how to fix it."""
    folder = path.parent
    if isinstance(exc, OSError):
        code = exc.errno
        if code == errno.ENOENT:
            if folder.is_dir():  # it exists, yet refuses new files: /proc, /sys, ...
                return (
                    f"folder '{folder}' does not accept new files (a virtual file system "
                    "such as /proc?); choose another folder"
                )
            return f"folder '{folder}' does not exist; create it first or choose another path"
        if code == errno.ENAMETOOLONG:
            return (
                "a name in the path is too long for the file system (at most 255 bytes "
                "each); choose a shorter path"
            )
        if code == errno.ENOTDIR:
            return (
                f"a part of the folder '{folder}' is a regular file, not a folder; "
                "choose another path"
            )
        if code in (errno.EACCES, errno.EPERM):
            return (
                f"folder '{folder}' is not writable; change its permissions "
                f"(e.g. chmod u+w '{folder}') or choose another output folder"
            )
        if code == errno.EROFS:
            return f"folder '{folder}' is on a read-only file system; choose another folder"
        if code == errno.EISDIR:
            return "the path is an existing folder; give a file name"
        if code == errno.ENOSPC:
            return "no space left on the device; free some space or write elsewhere"
        return f"{exc.strerror or exc.__class__.__name__} (errno {code})"
    return f"the writer failed: {exc.__class__.__name__}: {exc}"


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (best effort: not every platform allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _create_temp(path: Path) -> Path:
    """Create an empty, hidden temporary file in the target's folder and return its path.

    The temp keeps the target's suffix (writers such as matplotlib pick the format from it)
    and is created with mode 0o666 filtered by the umask, like any normal new file.
    """
    for _ in range(100):
        temp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}")
        try:
            fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return temp
    raise OutputError(f"cannot write '{path}': could not create a unique temporary file")


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def check_replaceable(path: Path) -> None:
    """Refuse a target the atomic rename must not replace: a folder, a device, a FIFO.

    The rename puts a regular file where the path was: over ``/dev/null``, a named pipe or
    a ``/dev/stdout`` link (as root, who may write ``/dev``) it would replace the node
    itself, not write to it. A regular file, or a link to one, is replaced as usual.

    Raises:
        OutputError: the path names such a thing (it is left as it was).
    """
    if path.is_dir():
        raise OutputError(
            f"cannot write '{path}': the path is an existing folder; give a file name"
        )
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return  # nothing there (or a dangling link, which the rename replaces): fine
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in (
            (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
            (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
            if test(mode)), "not a regular file")
        raise OutputError(
            f"cannot write '{path}': it is {kind}, which an atomic write would replace, not "
            "write to; give the path of a regular file"
        )


def _check_target(path: Path) -> None:
    if path.name in ("", ".", ".."):
        raise OutputError(f"cannot write '{path}': the path has no file name")
    check_replaceable(path)


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Give a writer a temporary file name that becomes ``path`` only when it succeeds.

    For writers that need a file name rather than bytes (``Figure.savefig``). The temporary
    file sits in the same folder as ``path`` (same suffix, hidden name); when the ``with``
    block ends normally it is fsynced and renamed onto ``path``. When the block raises, the
    temporary file is removed, ``path`` is left untouched, and an :class:`OutputError`
    naming the path and the reason is raised (from the original exception).

    Args:
        path: the file to write.

    Yields:
        The temporary file path to write to (it exists, empty, when the block starts).

    Raises:
        OutputError: the folder is missing or not writable, the path is a folder, or the
            writer raised (an `HstrajError` it raises, such as bad data, passes as it is).
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise OutputError(f"the path must be a str or os.PathLike, got {type(path).__name__}")
    target = Path(path)
    _check_target(target)
    try:
        temp = _create_temp(target)
    except OSError as exc:
        raise OutputError(f"cannot write '{target}': {_reason(exc, target)}") from exc
    try:
        yield temp
        _fsync_file(temp)
        os.replace(temp, target)
    except BaseException as exc:
        try:
            temp.unlink()
        except FileNotFoundError:
            pass
        except OSError:  # pragma: no cover - the folder vanished or turned read-only meanwhile
            pass
        if isinstance(exc, HstrajError):  # an output failure, or bad data (say so as it is)
            raise
        if not isinstance(exc, Exception):  # KeyboardInterrupt, SystemExit: clean up, pass on
            raise
        raise OutputError(f"cannot write '{target}': {_reason(exc, target)}") from exc
    _fsync_folder(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file, fsync, rename).

    Args:
        path: the file to write.
        data: its complete content.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: the file cannot be written; the message names the path and the fix.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise OutputError(f"cannot write '{path}': data must be bytes, got {type(data).__name__}")
    target = Path(path)
    with atomic_path(target) as temp:
        with open(temp, "wb") as handle:
            handle.write(data)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; newlines are written as given (no translation).

    Args:
        path: the file to write.
        text: its complete content.
        encoding: text encoding.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: the file cannot be written or ``text`` cannot be encoded.
    """
    if not isinstance(text, str):
        raise OutputError(f"cannot write '{path}': text must be str, got {type(text).__name__}")
    try:
        data = text.encode(encoding)
    except (UnicodeEncodeError, LookupError) as exc:
        raise OutputError(
            f"cannot write '{path}': cannot encode the text as {encoding}: {exc}"
        ) from exc
    return atomic_write_bytes(path, data)

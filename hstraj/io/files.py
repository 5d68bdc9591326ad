"""Reading input files safely: regular files only, of a bounded size.

Every file hstraj reads whole (case files, URDFs) goes through `read_bounded`. It opens the
path without blocking (a FIFO would otherwise wait forever for a writer), refuses what is
not a regular file (a FIFO, a socket, a device such as ``/dev/zero``, a folder) and what is
larger than the bound, before reading a byte, and reads at most ``max_bytes + 1`` bytes
in any case (a file that grows while it is read is refused too). Files another library reads
(the meshes Pinocchio and meshcat load for the animation) are checked by `check_regular`:
the same refusals, from the file's status alone, before that library opens it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = [
    "MAX_CASE_BYTES", "MAX_MESHES_BYTES", "MAX_MESH_BYTES", "MAX_URDF_BYTES", "FileProblem",
    "check_regular", "read_bounded",
]

#: Largest case file read [bytes]: 1000 via points take about 100 kB.
MAX_CASE_BYTES = 16 * 2**20
#: Largest URDF read [bytes]: URDFs name their meshes, they do not hold them.
MAX_URDF_BYTES = 64 * 2**20
#: Largest mesh or texture file loaded for the animation [bytes]. The largest mesh of
#: example-robot-data is 27 MB (go1's trunk); Pinocchio (assimp) and meshcat hold a mesh
#: many times over while the page is made (a 100 MB STL: 2.4 GB resident, 2 min) and the
#: page embeds it, so a bigger file is refused rather than let run out of memory.
MAX_MESH_BYTES = 64 * 2**20
#: Largest total of the mesh files of one robot's drawn geometry [bytes]: the heaviest
#: robot of example-robot-data (b1 with a z1 arm) draws 86 MB.
MAX_MESHES_BYTES = 128 * 2**20

_CHUNK = 2**20


class FileProblem(Exception):
    """Why a file cannot be read; callers turn it into their own `HstrajError`.

    Attributes:
        kind: "missing", "folder", "special", "large" or "os".
        reason: a sentence saying what is wrong and how to fix it.
    """

    def __init__(self, kind: str, reason: str) -> None:
        self.kind = kind
        self.reason = reason
        super().__init__(reason)


def _mib(n: int) -> str:
    return f"{n / 2**20:.4g} MB"


def _special(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def _refuse(mode: int, size: int, max_bytes: int) -> None:
    """FileProblem unless ``mode`` is a regular file's and ``size`` within the bound."""
    if stat.S_ISDIR(mode):
        raise FileProblem("folder", "is a folder, not a file")
    if not stat.S_ISREG(mode):
        raise FileProblem(
            "special", f"is {_special(mode)}, not a regular file; give the path of a regular file"
        )
    if size > max_bytes:
        raise FileProblem(
            "large", f"is too large ({_mib(size)}; at most {_mib(max_bytes)} is read)"
        )


def check_regular(path: str | os.PathLike[str], max_bytes: int) -> int:
    """The size of a regular file of at most ``max_bytes``, from its status (nothing read).

    For files another library opens: a FIFO would block it, a device feed it forever.

    Args:
        path: the file (symbolic links followed).
        max_bytes: the size bound [bytes].

    Returns:
        Its size [bytes].

    Raises:
        FileProblem: no such file, a folder, not a regular file, larger than the bound, or
            another OS error (``kind`` says which).
    """
    try:
        status = os.stat(path)
    except FileNotFoundError:
        raise FileProblem("missing", "file not found; check the path") from None
    except OSError as exc:
        raise FileProblem("os", f"cannot be read ({exc.strerror or exc})") from None
    _refuse(status.st_mode, status.st_size, max_bytes)
    return int(status.st_size)


def read_bounded(path: str | os.PathLike[str], max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` bytes.

    Args:
        path: the file.
        max_bytes: the size bound [bytes].

    Returns:
        The file's content.

    Raises:
        FileProblem: no such file, a folder, not a regular file, larger than the bound, or
            another OS error (``kind`` says which).
    """
    file = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(file, flags)
    except FileNotFoundError:
        raise FileProblem("missing", "file not found; check the path") from None
    except IsADirectoryError:
        raise FileProblem("folder", "is a folder, not a file") from None
    except OSError as exc:
        raise FileProblem("os", f"cannot be read ({exc.strerror or exc})") from None
    try:
        status = os.fstat(fd)
        _refuse(status.st_mode, status.st_size, max_bytes)
        os.set_blocking(fd, True)
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise FileProblem(
                    "large", f"is too large (over {_mib(max_bytes)}, and growing while read)"
                )
        return b"".join(chunks)
    except OSError as exc:
        raise FileProblem("os", f"cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)

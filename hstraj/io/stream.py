"""Streaming writers: CSV and JSON files written piece by piece, atomically.

A trajectory of hours at 250 Hz has millions of samples; building the whole CSV or JSON
text in memory (tens of bytes a number) runs out of memory long before the disk fills.
These writers take the rows (or the items of the long arrays) as iterators of blocks and
write them as they come into the temporary file of `hstraj.io.atomic.atomic_path`, so the
memory used does not grow with the file and a failure still leaves no partial file.

`write_json` writes exactly the text ``json.dumps(document)`` would (same key order, same
separators, the same float ``repr``), with the long arrays given as streams.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from hstraj.errors import OutputError
from hstraj.io.atomic import atomic_path

__all__ = ["STREAM", "write_csv", "write_json"]

#: Placeholder of a streamed array in a `write_json` skeleton.
STREAM = "\x00hstraj-stream:{}\x00"


def write_csv(
    path: str | os.PathLike[str], header: Sequence[str], blocks: Iterable[str]
) -> Path:
    """Write a CSV file (newline line ends) from a header and blocks of row text.

    Args:
        path: the file to write (atomically).
        header: the column names (quoted by the csv module where needed).
        blocks: the rows after the header, as text blocks of whole lines (each line ending
            with a newline), written as they come.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputError: the file cannot be written (nothing is left behind).
    """
    with atomic_path(path) as temp, open(temp, "w", encoding="utf-8", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerow(header)
        for text in blocks:
            handle.write(text)
            del text  # before the next block is built: one block in memory at a time
    return Path(path)


def write_json(
    path: str | os.PathLike[str],
    skeleton: Mapping[str, Any],
    streams: Mapping[str, Iterator[list[Any]]],
) -> Path:
    """Write ``json.dumps(document)`` and a newline, some arrays of the document streamed.

    Args:
        path: the file to write (atomically).
        skeleton: the document, with ``STREAM.format(name)`` (a string) where a streamed
            array belongs.
        streams: per name, an iterator of blocks (lists) of the array's items, in order.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputError: a NaN or infinity, a placeholder missing from the skeleton, or the
            file cannot be written (nothing is left behind).
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise OutputError(f"the path must be a str or os.PathLike, got {type(path).__name__}")
    target = Path(path)
    try:
        text = json.dumps(skeleton, allow_nan=False)
    except ValueError as exc:
        raise OutputError(f"cannot write '{target}': {exc}") from exc
    pieces: list[tuple[str, str | None]] = []  # (literal text, then the stream to write)
    rest = text
    order = sorted(streams, key=lambda n: _find(rest, n, target))
    for name in order:
        marker = json.dumps(STREAM.format(name))
        head, _, rest = rest.partition(marker)
        pieces.append((head, name))
    pieces.append((rest, None))
    with atomic_path(target) as temp, open(temp, "w", encoding="utf-8") as handle:
        for literal, stream in pieces:
            handle.write(literal)
            if stream is not None:
                _write_array(handle, streams[stream], target)
        handle.write("\n")
    return target


def _find(text: str, name: str, target: Path) -> int:
    at = text.find(json.dumps(STREAM.format(name)))
    if at < 0:
        raise OutputError(f"cannot write '{target}': the document has no place for '{name}'")
    return at


def _write_array(handle: Any, blocks: Iterator[list[Any]], target: Path) -> None:
    handle.write("[")
    first = True
    for block in blocks:
        if not block:
            continue
        try:
            body = json.dumps(block, allow_nan=False)[1:-1]  # the items, ", "-separated
        except ValueError as exc:
            raise OutputError(f"cannot write '{target}': {exc}") from exc
        del block  # before the next block is built: one block in memory at a time
        handle.write(body if first else ", " + body)
        first = False
    handle.write("]")

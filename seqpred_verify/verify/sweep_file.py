"""The results file of a sweep: JSON lines, a header first, every line with its checksum, appended whole.

Layout (UTF-8, one JSON object per line, keys sorted)::

    {"checksum": "...", "format": "seqpred-verify sweep results", "spec": "<fingerprint>", "version": 2, ...}
    {"checksum": "...", "key": "d=1.0|delta=own|eps=1.0|m=1", ...}
    ...

The first line is the header: the format, its version and the fingerprint of the sweep's settings. Every
later line is one record. ``checksum`` is the first 32 hex digits of the SHA-256 of the line's other
entries (compact JSON, sorted keys): it detects a record edited or damaged after it was written (it is
not a signature: whoever recomputes it can forge a record; re-run into a new file to re-verify).

Reading (:func:`read`) never changes the file and refuses, with an
:class:`~seqpred_verify.errors.InputError` naming the line and the fix, a file that is not a results file
of this sweep (no header, another format version, another fingerprint), a line that is not a record or fails
its checksum, and two different records of one point. Records that agree up to their volatile entries
(wall-clock times), as two runs of one sweep on one file append, are used once and reported in
:attr:`Contents.notes`. A last line without its newline is kept as it is: a complete record is used (the next
append starts with the missing newline), an incomplete one (a write cut off by a crash) is refused with the
``truncate`` command that removes it: nothing is ever cut from a file.

Appending (:func:`appender`) writes each record with :func:`seqpred_verify._atomic.append`: one locked,
fsynced write that is cut back on any failure, so the file only ever gains complete lines.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from .._atomic import append, create
from ..errors import InputError

__all__ = ["FORMAT", "VERSION", "Contents", "appender", "checksum", "encode", "read"]

FORMAT = "seqpred-verify sweep results"
VERSION = 2
"""Version of the layout (1: the headerless files of seqpred-verify 0.x before checksums)."""
_ARGUMENT = "results_path"
_FIX_NEW = "pass a new results file (or remove this one if it is yours and no longer needed)"


def checksum(payload: Mapping[str, Any]) -> str:
    """The checksum of a line's entries (``checksum`` itself excluded)."""
    body = {k: v for k, v in payload.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def encode(payload: Mapping[str, Any]) -> bytes:
    """One complete line: ``payload`` with its checksum, sorted keys, strict JSON, final newline."""
    line = {**payload, "checksum": checksum(payload)}
    return (json.dumps(line, sort_keys=True, allow_nan=False, ensure_ascii=False) + "\n").encode()


@dataclass(frozen=True)
class Contents:
    """What :func:`read` found.

    Attributes
    ----------
    header : dict
        The header's entries (checksum removed; empty for a new file).
    records : dict
        ``{key: entries}`` of every record (checksum removed), in file order.
    lines : dict
        ``{key: line number}`` (1-based) of each record.
    notes : tuple of str
        Findings that change no result (records repeated with equal contents).
    exists, terminated : bool
        The file exists with content; its last byte is a newline.
    """

    header: dict[str, Any]
    records: dict[str, dict[str, Any]]
    lines: dict[str, int]
    notes: tuple[str, ...]
    exists: bool
    terminated: bool


def _refuse(path: str, condition: str, fix: str = _FIX_NEW) -> InputError:
    return InputError(_ARGUMENT, path, condition, fix)


def _parse(path: str, number: int, text: str, last: bool) -> dict[str, Any]:
    """A line's entries after its checksum was checked."""
    try:
        entries = json.loads(text)
    except ValueError as exc:
        if last:
            raise _refuse(
                path,
                f"ends with an incomplete line {number} ({len(text.encode())} bytes without a newline: a write "
                f"cut off by a crash?)",
                f"remove that line (truncate -s {os.path.getsize(path) - len(text.encode())} {path}) and run again",
            ) from None
        raise _refuse(path, f"line {number} is not a JSON record ({exc})", "remove or repair that line") from None
    if not isinstance(entries, dict) or entries.get("checksum") != checksum(entries):
        raise _refuse(
            path,
            f"line {number} fails its checksum (it was edited or damaged after it was written)",
            "remove that line (its point is then computed again) or pass a new results file",
        )
    return {k: v for k, v in entries.items() if k != "checksum"}


def _check_header(path: str, entries: dict[str, Any], spec: str | None) -> None:
    if entries.get("version") != VERSION:
        raise _refuse(path, f"was written in version {entries.get('version')!r} of the layout, not {VERSION}")
    if spec is not None and entries.get("spec") != spec:
        raise _refuse(
            path,
            f"holds records of another sweep (settings fingerprint {entries.get('spec')}, this spec's is {spec})",
            "use a new results file, or the same settings (only the grids may change)",
        )


def read(path: str, spec: str | None, volatile: frozenset[str] = frozenset()) -> Contents:
    """Read and check a results file (module docstring); a missing or empty file has no records.

    Parameters
    ----------
    path : str
    spec : str or None
        The fingerprint the header must carry (``None``: any).
    volatile : frozenset of str
        Record entries that may differ between two runs of one point (wall-clock times).
    """
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return Contents({}, {}, {}, (), False, True)
    if not os.path.isfile(path):
        raise _refuse(path, "is not a regular file", "pass a file path")
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _refuse(path, f"is not a sweep results file (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    lines = text.split("\n")
    terminated = lines[-1] == ""
    if terminated:
        lines.pop()
    try:
        first = json.loads(lines[0])
    except ValueError:
        first = None
    if not isinstance(first, dict) or first.get("format") != FORMAT:
        raise _refuse(
            path,
            "is not a seqpred-verify sweep results file (its first line is not the results header); files "
            "written before layout version 2 have no header",
        )
    header = _parse(path, 1, lines[0], len(lines) == 1 and not terminated)
    _check_header(path, header, spec)
    records: dict[str, dict[str, Any]] = {}
    numbers: dict[str, int] = {}
    notes = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        entries = _parse(path, i, line, i == len(lines) and not terminated)
        key = entries.get("key")
        if not isinstance(key, str):
            raise _refuse(path, f"line {i} is not a sweep record (no key)", "remove or repair that line")
        if key in records:
            same = {k: v for k, v in entries.items() if k not in volatile} == {
                k: v for k, v in records[key].items() if k not in volatile
            }
            if not same:
                raise _refuse(
                    path,
                    f"lines {numbers[key]} and {i} hold different records of the point {key}",
                    "remove the line that is wrong (or both: the point is then computed again)",
                )
            notes.append(f"line {i} repeats the record of line {numbers[key]} ({key}); used once")
            continue
        records[key], numbers[key] = entries, i
    return Contents(header, records, numbers, tuple(notes), True, terminated)


@contextlib.contextmanager
def appender(path: str, header: Mapping[str, Any], contents: Contents) -> Iterator[Callable[[Mapping[str, Any]], None]]:
    """Open ``path`` (as :func:`read` found it) for appending records; yields ``add(entries)``.

    A missing or empty file first gets the header; a last line without its newline gets it before the first
    record.
    """
    if not os.path.exists(path):
        try:
            create(path, encode(header))
        except FileExistsError:  # created since it was read: read it again
            raise _refuse(path, "was created by another process while this sweep started", "run again") from None
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        if os.fstat(fd).st_size == 0:
            append(fd, encode(header))
        pending = [b"" if contents.terminated else b"\n"]

        def add(entries: Mapping[str, Any]) -> None:
            append(fd, pending[0] + encode(entries))
            pending[0] = b""

        yield add
    finally:
        os.close(fd)

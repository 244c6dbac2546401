"""Where the recordings live, the error every reader of them raises, and the strict text and
table readers that name the file, the line and the column of what they refuse.

The recordings stay outside the project (shared/DESIGN.md section 6): one setting, $GAITSIM_DATA,
defaulting to ../shared/data beside the checkout. Walking (Winter's angles for the trajectories and
the figures) and the foot (every stance) both read from here, so the locator belongs to neither.
"""
from __future__ import annotations

import csv
import math
import os
import stat
from pathlib import Path

import numpy as np


class RecordingError(ValueError):
    """A recording is malformed; the message names the file, the column and the problem."""


def data_dir() -> Path:
    """The shared recordings folder: $GAITSIM_DATA, else ../shared/data beside the project."""
    env = os.environ.get("GAITSIM_DATA")
    if env:
        return Path(env)
    # gaitsim/core/datafolder.py -> the checkout's parent folder holds shared/
    return Path(__file__).resolve().parents[3] / "shared" / "data"


# A recording of an hour at 1 kHz is about 30 MB; anything beyond this is not an input of ours.
MAX_TEXT_BYTES = 256 * 2**20


def parse_float(text: str) -> float:
    """float(text), but refusing what Python alone accepts and no lab writes: '1_0' (read as 10)."""
    if "_" in text:
        raise ValueError(f"could not convert string to float: {text!r}")
    return float(text)


def read_text(path: str | Path, error: type[Exception] = RecordingError, what: str = "recording") -> str:
    """The file's text, UTF-8 with or without a BOM (spreadsheets write one); an unreadable file or
    one that is not UTF-8 raises `error` naming the file, the byte and its line."""
    try:
        with open(path, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # /dev/zero, a pipe: never ends
                raise error(f"{path}: not a regular file: cannot read {what}")
            data = f.read(MAX_TEXT_BYTES + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror}") from None
    if len(data) > MAX_TEXT_BYTES:
        raise error(f"{path}: larger than {MAX_TEXT_BYTES // 2**20} MiB: not a {what} this package reads")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}: not UTF-8 text (byte {exc.start}, line {line}): cannot read {what}") from None


def csv_rows(lines: list[str], path, first_line: int = 1) -> list[list[str]]:
    """The CSV rows of `lines` (one row per line), csv's complaints (a field too large, ...) raised
    as RecordingError naming the file and the line."""
    reader = csv.reader(lines)
    try:
        return list(reader)
    except csv.Error as exc:
        raise RecordingError(f"{path}, line {first_line + reader.line_num - 1}: not CSV: {exc}") from None


def read_table(path: str | Path, columns, what: str = "table") -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The named numeric columns of a published CSV table (a header row, then one row per sample),
    and the file's line number of each row. Such tables are complete: a row short of fields, a
    last line without its line end (a copy cut short), a missing or repeated column or a value that
    is not a finite number raises RecordingError naming the file, the line and the column."""
    text = read_text(path, RecordingError, what)
    lines = text.splitlines()
    if not lines:
        raise RecordingError(f"{path}: empty file; expected {what}")
    if not text.endswith(("\n", "\r")):
        raise RecordingError(f"{path}, line {len(lines)}: the last line has no line end: is the file cut short?")
    rows = csv_rows(lines, path)
    names = [n.strip() for n in rows[0]]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise RecordingError(f"{path}, line 1: column(s) {', '.join(map(repr, repeated))} appear more than once")
    missing = [c for c in columns if c not in names]
    if missing:
        raise RecordingError(f"{path}, line 1: missing column(s) {', '.join(map(repr, missing))}")
    at = [names.index(c) for c in columns]
    values, numbers = [], []
    for n, row in enumerate(rows[1:], start=2):
        if not "".join(row).strip():
            continue
        if len(row) != len(names):
            raise RecordingError(f"{path}, line {n}: {len(row)} fields, the header row has {len(names)}: "
                                 "is the file cut short?")
        out = []
        for c, i in zip(columns, at):
            try:
                v = float(row[i])
            except ValueError:
                raise RecordingError(f"{path}, line {n}: column '{c}': {row[i]!r} is not a number") from None
            if not math.isfinite(v):
                raise RecordingError(f"{path}, line {n}: column '{c}': {row[i]!r} is not a finite number")
            out.append(v)
        values.append(out)
        numbers.append(n)
    if not values:
        raise RecordingError(f"{path}: no rows after the header row")
    table = np.array(values)
    return {c: table[:, k] for k, c in enumerate(columns)}, np.array(numbers)


def consecutive_frames(frame: np.ndarray, row_lines: np.ndarray, path, last: int) -> None:
    """Refuse a table whose `frame` column is not 1, 2, 3, ... up to at least `last`: a row lost or
    repeated, or a copy cut before the frames a loader needs."""
    expected = np.arange(1, len(frame) + 1)
    wrong = np.flatnonzero(frame != expected)
    if wrong.size:
        i = int(wrong[0])
        raise RecordingError(f"{path}, line {int(row_lines[i])}: column 'frame' is {frame[i]:g}, expected "
                             f"{expected[i]} (frames run 1, 2, 3, ...)")
    if len(frame) < last:
        raise RecordingError(f"{path}: the frames end at {len(frame)}; this table needs frames up to {last}: "
                             "is the file cut short?")

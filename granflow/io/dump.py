"""Streaming reader of LAMMPS text dumps (``dump custom`` per-atom, ``dump local`` per-entry).

A dump is a sequence of snapshots, each::

    ITEM: TIMESTEP
    <step>
    ITEM: NUMBER OF ATOMS          (``dump local``: ITEM: NUMBER OF ENTRIES)
    <n>
    ITEM: BOX BOUNDS <xflag> <yflag> <zflag>     (triclinic: ITEM: BOX BOUNDS xy xz yz ...)
    <lo> <hi>   (three lines)
    ITEM: ATOMS <column names>     (``dump local``: ITEM: ENTRIES <column names>)
    <n lines of n_columns numbers>

(optional ``ITEM: UNITS`` / ``ITEM: TIME`` sections, written by ``dump_modify units/time yes``,
are skipped). :func:`snapshots` yields one :class:`Snapshot` at a time from one or several files
(plain text, or gzip when the name ends in ``.gz``), so memory stays at one snapshot whatever the
file size. Files are taken in the order of their first timestep, and the timesteps of the whole
stream must increase strictly.

Every malformed input raises :class:`DumpError` naming the file, the line and what was
expected; a snapshot cut short by the end of the last file raises :class:`TruncatedSnapshot`
(a :class:`DumpError`), so that the caller may drop it.
"""

from __future__ import annotations

import glob
import gzip
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class InteropError(ValueError):
    """Bad input of ``granflow import`` / ``granflow export`` (the CLI exits with code 2)."""


class DumpError(InteropError):
    """A LAMMPS dump file that does not follow the dump format."""


class TruncatedSnapshot(DumpError):
    """The last snapshot of a dump stream ends before its announced number of lines."""

    def __init__(self, message, path, timestep):
        super().__init__(message)
        self.path = path
        self.timestep = timestep


@dataclass
class Snapshot:
    """One snapshot of a dump: header facts and the numeric table (rows x columns)."""

    path: Path
    start: int  # 1-based line number of 'ITEM: TIMESTEP'
    line: int  # 1-based line number of the first data row
    timestep: int
    box: np.ndarray  # (3, 2) lo, hi
    flags: tuple  # boundary flags, e.g. ("pp", "ff", "pp")
    columns: list
    data: np.ndarray  # (n, len(columns)) float64

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    def where(self, row: int) -> str:
        return f"{self.path}: line {self.line + row} (timestep {self.timestep})"


def expand_paths(items, what: str) -> list[Path]:
    """Paths as given; an item that is not an existing file is expanded as a glob pattern."""
    out = []
    for item in items:
        p = Path(item)
        if p.is_file():
            out.append(p)
            continue
        hits = sorted(glob.glob(str(item)))
        if not hits:
            raise DumpError(f"{item}: no such file ({what}; expected a LAMMPS dump or a glob)")
        out.extend(Path(h) for h in hits if Path(h).is_file())
    return out


def _open(path: Path):
    try:
        if path.suffix == ".gz":
            return gzip.open(path, "rt")
        return open(path)
    except OSError as exc:
        raise DumpError(f"{path}: cannot open ({exc})") from None


def _first_timestep(path: Path) -> int:
    with _open(path) as fh:
        try:
            first = fh.readline()
            second = fh.readline()
        except (OSError, EOFError, UnicodeDecodeError) as exc:
            raise DumpError(f"{path}: not readable as a text dump ({exc})") from None
    if first.strip() != "ITEM: TIMESTEP":
        raise DumpError(f"{path}: line 1 is {first.strip()[:60]!r}, expected 'ITEM: TIMESTEP'")
    try:
        return int(second.split()[0])
    except (IndexError, ValueError):
        raise DumpError(f"{path}: line 2 is {second.strip()[:60]!r}, expected a timestep") from None


class _Lines:
    """Line reader that counts lines and names its position in errors."""

    def __init__(self, path: Path):
        self.path = path
        self.fh = _open(path)
        self.n = 0

    def next(self) -> str | None:
        try:
            s = self.fh.readline()
        except (OSError, EOFError, UnicodeDecodeError) as exc:
            raise DumpError(f"{self.path}: line {self.n + 1}: not readable ({exc})") from None
        if not s:
            return None
        self.n += 1
        return s

    def truncated(self, timestep, detail: str) -> TruncatedSnapshot:
        msg = f"{self.path}: {detail} (line {self.n}): truncated last snapshot"
        return TruncatedSnapshot(msg, self.path, timestep)

    def expect(self, what: str, timestep) -> str:
        s = self.next()
        if s is None:
            raise self.truncated(
                timestep, f"ends in the snapshot of timestep {timestep}, expected {what}"
            )
        return s

    def close(self):
        self.fh.close()


def _int(s: str, where: str, what: str) -> int:
    try:
        return int(s.split()[0])
    except (IndexError, ValueError):
        raise DumpError(f"{where}: {s.strip()[:60]!r}, expected {what}") from None


def _read_one(rd: _Lines, count_item: str, table_item: str):
    """Next snapshot of ``rd`` (None at a clean end of file)."""
    head = rd.next()
    while head is not None and not head.strip():
        head = rd.next()
    if head is None:
        return None
    if head.strip() != "ITEM: TIMESTEP":
        raise DumpError(
            f"{rd.path}: line {rd.n} is {head.strip()[:60]!r}, expected 'ITEM: TIMESTEP'"
        )
    start = rd.n
    timestep = _int(rd.expect("the timestep", "?"), f"{rd.path}: line {rd.n + 1}", "a timestep")
    n = None
    box = None
    flags = None
    while True:
        s = rd.expect(f"'ITEM: {table_item} ...'", timestep).strip()
        if s.startswith(f"ITEM: {count_item}"):
            n = _int(rd.expect("a count", timestep), f"{rd.path}: line {rd.n}", "a count")
            if n < 0:
                raise DumpError(f"{rd.path}: line {rd.n}: negative count {n}")
        elif s.startswith("ITEM: BOX BOUNDS"):
            words = s.split()[3:]
            if len(words) >= 3 and words[0] == "xy":
                raise DumpError(
                    f"{rd.path}: line {rd.n}: triclinic box ({s}); expected an orthogonal box "
                    "(periodic in x, walls of particles in y)"
                )
            flags = tuple(words[-3:]) if len(words) >= 3 else ("pp", "pp", "pp")
            box = np.empty((3, 2))
            for k in range(3):
                line = rd.expect("box bounds", timestep)
                try:
                    box[k] = [float(v) for v in line.split()[:2]]
                except ValueError:
                    raise DumpError(
                        f"{rd.path}: line {rd.n} is {line.strip()[:60]!r}, expected 'lo hi'"
                    ) from None
        elif s.startswith(f"ITEM: {table_item}"):
            columns = s.split()[2:]
            break
        elif s.startswith("ITEM: UNITS") or s == "ITEM: TIME":
            rd.expect("a value", timestep)
        else:
            raise DumpError(
                f"{rd.path}: line {rd.n} is {s[:60]!r}, expected 'ITEM: {count_item}', "
                f"'ITEM: BOX BOUNDS' or 'ITEM: {table_item} ...'"
            )
    if n is None:
        raise DumpError(f"{rd.path}: line {rd.n}: no 'ITEM: {count_item}' before the table")
    if box is None:
        raise DumpError(f"{rd.path}: line {rd.n}: no 'ITEM: BOX BOUNDS' before the table")
    first = rd.n + 1
    rows = []
    for i in range(n):
        s = rd.next()
        if s is None:
            raise rd.truncated(
                timestep,
                f"the snapshot of timestep {timestep} announces {n} rows, the file ends after {i}",
            )
        rows.append(s)
    ncol = len(columns)
    text = "".join(rows)
    del rows[:]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # trailing garbage: a warning, made an error
            data = np.fromstring(text, dtype=np.float64, sep=" ")
    except (ValueError, DeprecationWarning):
        data = None
    if data is None or data.size != n * ncol:
        for i, s in enumerate(text.splitlines()):
            words = s.split()
            bad = len(words) != ncol
            if not bad:
                try:
                    [float(w) for w in words]
                except ValueError:
                    bad = True
            if bad:
                raise DumpError(
                    f"{rd.path}: line {first + i} (timestep {timestep}) is {s.strip()[:80]!r}, "
                    f"expected {ncol} numbers ({' '.join(columns)})"
                )
    return Snapshot(rd.path, start, first, timestep, box, flags, columns, data.reshape(n, ncol))


def snapshots(paths, count_item: str = "NUMBER OF ATOMS", table_item: str = "ATOMS"):
    """Yield the snapshots of ``paths`` (files in the order of their first timestep)."""
    paths = [Path(p) for p in paths]
    order = sorted(paths, key=_first_timestep) if len(paths) > 1 else paths
    last = None
    for k, path in enumerate(order):
        rd = _Lines(path)
        try:
            while True:
                try:
                    snap = _read_one(rd, count_item, table_item)
                except TruncatedSnapshot as exc:
                    if k != len(order) - 1:
                        raise DumpError(
                            f"{exc} (in a file followed by {order[k + 1]}: only the last "
                            "snapshot of the last file may be cut short)"
                        ) from None
                    raise
                if snap is None:
                    break
                if last is not None and snap.timestep <= last:
                    raise DumpError(
                        f"{path}: line {snap.start + 1}: timestep {snap.timestep} follows "
                        f"timestep {last} (expected strictly increasing timesteps)"
                    )
                last = snap.timestep
                yield snap
        finally:
            rd.close()


def file_size(path) -> int:
    return os.stat(path).st_size

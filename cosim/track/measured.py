"""Measured rail irregularity profiles from CSV files.

Format: a header row naming the columns ``position``, ``left``, ``right`` (any order, extra
columns ignored), then one row per sample, all in m: position along the track in the bridge's
coordinate, and the rail-top irregularity of the left and right rail (positive = raised).
Positions must be strictly increasing and every value finite. Lines that are empty or start
with ``#`` are skipped. Errors name the file and the line number (1-based, header included).
"""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np

from cosim.track.errors import IrregularityError
from cosim.track.irregularity import GriddedProfile

log = logging.getLogger(__name__)

COLUMNS = ("position", "left", "right")


def read_profile_csv(path: str | Path, *, outside: str = "zero") -> GriddedProfile:
    """Read a measured profile; ``outside`` as in :class:`GriddedProfile`.

    Raises:
        IrregularityError: unreadable file, missing column, non-numeric or non-finite value,
            positions not strictly increasing, fewer than two rows.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"{path}: cannot read irregularity profile: {exc}"
        raise IrregularityError(msg) from None

    rows = [
        (lineno, row)
        for lineno, row in enumerate(csv.reader(text.splitlines()), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        msg = f"{path}: empty irregularity profile (expected a header {', '.join(COLUMNS)})"
        raise IrregularityError(msg)
    header_line, header = rows[0]
    names = [c.strip().lower() for c in header]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        msg = f"{path}, line {header_line}: missing column(s) {missing} (header: {header})"
        raise IrregularityError(msg)
    index = [names.index(c) for c in COLUMNS]

    data = np.empty((len(rows) - 1, 3))
    for i, (lineno, row) in enumerate(rows[1:]):
        for j, (col, name) in enumerate(zip(index, COLUMNS, strict=True)):
            cell = row[col].strip() if col < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                msg = f"{path}, line {lineno}: column {name!r} = {cell!r} is not a number"
                raise IrregularityError(msg) from None
            if not math.isfinite(value):
                msg = f"{path}, line {lineno}: column {name!r} = {cell!r} is not finite"
                raise IrregularityError(msg)
            data[i, j] = value
        if i > 0 and not data[i, 0] > data[i - 1, 0]:
            msg = (
                f"{path}, line {lineno}: position {float(data[i, 0])!r} does not increase "
                f"(previous {float(data[i - 1, 0])!r}); positions must be strictly increasing"
            )
            raise IrregularityError(msg)
    if data.shape[0] < 2:
        msg = f"{path}: irregularity profile needs at least 2 data rows, has {data.shape[0]}"
        raise IrregularityError(msg)
    log.info(
        "measured irregularity %s: %d rows, %.4g..%.4g m",
        path,
        data.shape[0],
        data[0, 0],
        data[-1, 0],
    )
    return GriddedProfile(data[:, 0], data[:, 1:].T.copy(), outside, {"file": str(path)})

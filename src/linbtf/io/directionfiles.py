"""Direction files: the text files of light and view directions every photograph layout reads.

One reader for the ``[NAME] x y z`` lines of RTI ``.lp`` files, photometric-stereo
``light_directions.txt``, the psm ``lights.txt`` and multi-view ``view_directions.txt``
(:func:`read_directions`), with the one rule for calibration noise at the horizon
(:func:`clamp_to_horizon`) and the line reader they share (:func:`numbered_lines`).
The layouts themselves are in :mod:`linbtf.io.photographs` and :mod:`linbtf.io.psm`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..errors import FormatError

__all__ = ["numbered_lines", "read_directions", "clamp_to_horizon", "HORIZON_TOLERANCE_DEG"]


def numbered_lines(path: Path, what: str) -> list[tuple[int, str]]:
    """Non-blank, non-comment lines with their 1-based line numbers."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file ({what})") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: a folder, not a {what}") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise FormatError(f"{path}: unreadable {what} ({exc})") from None
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if line:
            out.append((i, line))
    if not out:
        raise FormatError(f"{path}: empty {what}")
    return out


#: How far below the horizon (degrees) a direction may lie and still be read, clamped to the horizon
#: (z = 0) with an :class:`~linbtf.errors.InputRepairWarning` that counts them. Light calibration (a
#: mirror sphere's highlight, a dome's surveyed positions) puts grazing lights a few hundredths of a
#: degree on either side of the horizon; one degree covers that noise with a wide margin, while a
#: direction further below is no calibration error but a wrong frame or sign, and stays an error.
HORIZON_TOLERANCE_DEG = 1.0


def clamp_to_horizon(d: np.ndarray, where, path, *, what: str = "light directions") -> np.ndarray:
    """Unit directions ``d`` with those just below the horizon clamped to it; far below is an error.

    Parameters
    ----------
    d : ndarray, shape (k, 3)
        Unit vectors in the sample frame (z = normal).
    where : sequence of str
        For each row, where it comes from (e.g. ``"line 18"``), for messages.
    path : path-like
        The file, for messages.
    what : str
        What the rows are, for messages.

    Returns
    -------
    ndarray, shape (k, 3)
        ``d`` where z >= 0; rows with ``-sin(HORIZON_TOLERANCE_DEG) <= z < 0`` get z = 0 and their
        (x, y) rescaled to unit length (the same azimuth, on the horizon). An
        :class:`~linbtf.errors.InputRepairWarning` counts them and names the first.

    Raises
    ------
    FormatError
        A row further below the horizon than :data:`HORIZON_TOLERANCE_DEG`; the message names the
        file and the row.
    """
    import warnings

    from ..errors import InputRepairWarning

    below = np.flatnonzero(d[:, 2] < 0)
    if not below.size:
        return d
    limit = -np.sin(np.deg2rad(HORIZON_TOLERANCE_DEG))
    far = below[d[below, 2] < limit]
    if far.size:
        i = int(far[0])
        deg = float(np.rad2deg(np.arcsin(-d[i, 2])))
        raise FormatError(
            f"{path}: {where[i]}: direction ({d[i, 0]:.6g}, {d[i, 1]:.6g}, {d[i, 2]:.6g}) is "
            f"{deg:.3g} degrees below the horizon (z < 0 in the sample frame; up to "
            f"{HORIZON_TOLERANCE_DEG:g} degree is read as calibration noise)"
        )
    d = d.copy()
    xy = d[below, :2]
    d[below, :2] = xy / np.linalg.norm(xy, axis=1, keepdims=True)
    d[below, 2] = 0.0
    warnings.warn(
        f"{path}: {below.size} of {len(d)} {what} within {HORIZON_TOLERANCE_DEG:g} degree below the "
        f"horizon clamped to it (z = 0), first at {where[int(below[0])]}",
        InputRepairWarning,
        stacklevel=3,
    )
    return d


def read_directions(
    path: str | os.PathLike, *, named: bool | None = None, what: str = "light directions", exists=None
) -> tuple[np.ndarray, list[str] | None]:
    """Directions from a text file: optional count line, then ``[NAME] x y z`` per line.

    Parameters
    ----------
    path : path-like
    named : bool, optional
        Whether each line starts with a name (an image or folder); by default
        guessed from the first line.
    what : str
        What the file holds, for messages.
    exists : callable, optional
        For named files, ``exists(name) -> bool``: whether the file a line
        names is there. A line naming a missing file is an error naming the
        line, except where the count line disagrees with the lines: then the
        lines whose files exist are read (the count line is what is wrong,
        and the stray line is the one naming nothing), with a warning.

    Returns
    -------
    directions : ndarray, shape (k, 3), float64
        Unit vectors (normalised), z >= 0 (within :data:`HORIZON_TOLERANCE_DEG`
        below the horizon clamped to it, with a warning).
    names : list of str or None
        The names, where the lines have them.

    Raises
    ------
    FormatError
        A line that is not three numbers (after its name), a zero direction,
        one far below the horizon, a listed file that is missing, or a count
        line that disagrees with the lines when no line can be read; the
        message names the file and line.

    Warns
    -----
    InputRepairWarning
        A count line that disagrees with the lines that follow (the lines are
        read: those whose files exist, where ``exists`` is given), or
        directions clamped to the horizon; the message says how many.
    """
    import warnings

    from ..errors import InputRepairWarning

    path = Path(path)
    rows = numbered_lines(path, what)
    count = None
    first = rows[0][1].split()
    if len(first) == 1 and re.fullmatch(r"\d+", first[0]):
        count = int(first[0])
        rows = rows[1:]
    if not rows:
        raise FormatError(f"{path}: no {what}")
    if named is None:
        named = len(rows[0][1].split()) >= 4
    dirs: list[list[float]] = []
    names: list[str] = []  # one per row where the lines are named; empty otherwise
    for lineno, line in rows:
        parts = line.split()
        if named:
            if len(parts) < 4:
                raise FormatError(f"{path}: line {lineno}: expected 'NAME x y z', got {line!r}")
            # A name may hold spaces: the last three fields are the direction.
            names.append(" ".join(parts[:-3]))
            parts = parts[-3:]
        if len(parts) != 3:
            raise FormatError(f"{path}: line {lineno}: expected three numbers x y z, got {line!r}")
        try:
            v = [float(p) for p in parts]
        except ValueError:
            raise FormatError(f"{path}: line {lineno}: not three numbers: {line!r}") from None
        dirs.append(v)
    checked = named and exists is not None
    missing = [i for i, n in enumerate(names) if not exists(n)] if checked else []
    if count is not None and count != len(rows):
        skip = set(missing)
        keep = [i for i in range(len(rows)) if i not in skip]
        if not keep:
            raise FormatError(
                f"{path}: the first line says {count} {what} but {len(rows)} lines follow, and "
                "none names a file that exists"
            )
        dropped = (
            ""
            if not missing
            else (f"; skipped {len(missing)} naming no file, first line {rows[missing[0]][0]} {names[missing[0]]!r}")
        )
        warnings.warn(
            f"{path}: the first line says {count} {what} but {len(rows)} lines follow: read the "
            f"{len(keep)} lines" + (" whose files exist" if checked else "") + dropped,
            InputRepairWarning,
            stacklevel=2,
        )
        rows, dirs = [rows[i] for i in keep], [dirs[i] for i in keep]
        names = [names[i] for i in keep] if names else names
    elif missing:
        i = missing[0]
        raise FormatError(
            f"{path}: line {rows[i][0]}: {names[i]!r} names no file"
            + (f" ({len(missing)} lines do)" if len(missing) > 1 else "")
        )
    d = np.asarray(dirs, dtype=np.float64)
    norm = np.linalg.norm(d, axis=1)
    bad = ~np.isfinite(norm) | (norm == 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(f"{path}: line {rows[i][0]}: direction {rows[i][1]!r} is zero or not finite")
    d = clamp_to_horizon(d / norm[:, None], [f"line {n}" for n, _ in rows], path, what=what)
    return d, (names if named else None)

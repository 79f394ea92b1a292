"""Reading a Jacquard ``grasps.txt``: one ``x;y;theta;opening;jaw`` line per grasp.

Every rejection names the file and the line. Besides the format (field count, numbers, NaN/inf)
the values are bounded so that each one survives what the build does with it: scaled to the
output size and stored as float32, it stays finite and an opening or jaw stays > 0.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SourceError
from ..fileio import read_regular_file

#: Field names of a grasps.txt line, in file order.
GRASP_FIELDS = ("x", "y", "theta", "opening", "jaw")


def _fail_line(path, number: int, what: str):
    raise SourceError(f"{path}:{number}: {what}")


def _check_line(path, number: int, fields: list[str], image_size: int) -> None:
    """Raise the precise error for one line the fast path rejected."""
    if len(fields) != 5:
        _fail_line(path, number, f"expected 5 fields 'x;y;theta;opening;jaw', found {len(fields)}")
    values = []
    for name, text in zip(GRASP_FIELDS, fields):
        text = text.strip()
        try:
            value = float(text)
        except ValueError:
            _fail_line(path, number, f"{name} is not a number: {text!r}")
        if "_" in text or not text.isascii() or not math.isfinite(value):
            _fail_line(path, number, f"{name} is not a finite number: {text!r}")
        values.append(value)
    _check_values(path, number, np.array([values]), image_size)


#: Largest |theta| accepted, degrees: Jacquard's angles lie in [-90, 90]; beyond a full turn a
#: value is garbage (and 1e300 overflows the stored float32).
MAX_ABS_THETA = 360.0
#: Smallest opening or jaw accepted, pixels: the smallest normal float32, so that the value stays
#: > 0 after the build scales it to the output size (>= 8/1024) and stores it as float32.
MIN_SIDE = float(np.finfo(np.float32).tiny)


def _valid_rows(rows: np.ndarray, image_size: int) -> np.ndarray:
    """``(M,)`` bool: rows that pass :func:`_check_values` (vectorised; NaN rows are invalid)."""
    low, high = -image_size, 2 * image_size
    with np.errstate(invalid="ignore"):
        return (
            (np.abs(rows[:, 2]) <= MAX_ABS_THETA)
            & (rows[:, 3] >= MIN_SIDE)
            & (rows[:, 4] >= MIN_SIDE)
            & (rows[:, 3] <= 2 * image_size)
            & (rows[:, 4] <= 2 * image_size)
            & (rows[:, 0] >= low)
            & (rows[:, 0] <= high)
            & (rows[:, 1] >= low)
            & (rows[:, 1] <= high)
        )


def _check_values(path, number: int, row: np.ndarray, image_size: int) -> None:
    x, y, theta, opening, jaw = row[0]
    if not abs(theta) <= MAX_ABS_THETA:
        _fail_line(
            path, number, f"theta must be within +-{MAX_ABS_THETA:g} degrees, got {float(theta)!r}"
        )
    for name, value in (("opening", opening), ("jaw", jaw)):
        if value <= 0:
            _fail_line(path, number, f"{name} must be > 0 pixels, got {value:g}")
        if value < MIN_SIDE:
            _fail_line(
                path,
                number,
                f"{name} {value:g} pixels is too small to store "
                f"(float32 keeps it only from {MIN_SIDE:.3g})",
            )
        if value > 2 * image_size:
            _fail_line(
                path,
                number,
                f"{name} {value:g} pixels is more than twice the {image_size}-pixel image side",
            )
    low, high = -image_size, 2 * image_size
    if not (low <= x <= high and low <= y <= high):
        _fail_line(
            path,
            number,
            f"centre ({x:g}, {y:g}) is far outside the {image_size}x{image_size} image",
        )


def read_grasps(path, image_size: int = 1024, data: bytes | None = None) -> np.ndarray:
    """Read a Jacquard ``grasps.txt``.

    Each non-blank line is ``x;y;theta;opening;jaw``. Whitespace around
    fields and lines, CRLF endings, blank lines and a missing final newline
    are accepted.

    Parameters
    ----------
    path : str or os.PathLike
        The ``grasps.txt`` file.
    image_size : int
        Side of the image the grasps belong to, in pixels; a centre outside
        ``[-image_size, 2 * image_size]`` is rejected.
    data : bytes, optional
        The file's content when already read (``read_file_bytes``); read from ``path`` else.

    Returns
    -------
    numpy.ndarray
        ``(M, 5) float64`` rows ``x, y, theta_deg, opening, jaw``: centre in
        pixels (x right, y down), theta in degrees (Jacquard sign, positive =
        clockwise as displayed), opening along the grasp axis and jaw across
        it, in pixels. An empty file gives ``(0, 5)``. Every value survives the
        build's scaling and float32 storage: finite, openings and jaws > 0.

    Raises
    ------
    SourceError
        ``"<path>:<line>: <what>"`` for a wrong field count, a non-number,
        NaN/inf, |theta| > :data:`MAX_ABS_THETA`, an opening or jaw <= 0 (or below
        :data:`MIN_SIDE`, which float32 would store as 0) or above twice the image
        side, or a centre far outside the image; ``"<path>: ..."`` when the file
        cannot be read, is not a regular file or is over its size limit.
    """
    raw = read_regular_file(path, "grasps file") if data is None else data
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise SourceError(f"{path}:{line}: not a text line (byte {raw[exc.start]:#04x})") from None

    numbers, lines = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if line:
            numbers.append(number)
            lines.append(line)
    if not lines:
        return np.zeros((0, 5), dtype=np.float64)

    # Fast path: numpy's C parser over the whole file. Whatever it refuses is
    # re-checked line by line, to name the first bad line and the reason.
    try:
        rows = np.loadtxt(lines, delimiter=";", dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        rows = None
    if rows is None or rows.shape[1] != 5:
        for number, line in zip(numbers, lines):
            _check_line(path, number, line.split(";"), image_size)
        rows = np.array([[float(t) for t in line.split(";")] for line in lines])

    finite = np.isfinite(rows).all(axis=1)
    valid = finite & _valid_rows(rows, image_size)
    if not valid.all():
        i = int(np.flatnonzero(~valid)[0])
        if not finite[i]:
            _check_line(path, numbers[i], lines[i].split(";"), image_size)
        _check_values(path, numbers[i], rows[i : i + 1], image_size)
    return rows

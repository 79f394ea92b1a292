"""Grasp rectangles: rows, corners, angles and exact geometric transforms.

A grasp is a row ``(x, y, theta_deg, opening, jaw)`` in **Jacquard's
convention**: continuous pixel coordinates of the image it belongs to (pixel
``(r, c)`` covers ``[c, c+1) x [r, r+1)``, y down), ``theta_deg`` positive =
clockwise as displayed, ``opening`` = side along the grasp axis (between the
jaws), ``jaw`` = side across it. Arrays of rows have shape ``(N, 5)``.

Every transform here moves rectangles exactly as the matching image operation
in :mod:`jacquard_cl_gen.grasp.transforms` moves pixels.
"""

import numpy as np

from ..errors import ArgumentError

FIELDS = ("x", "y", "theta_deg", "opening", "jaw")
X, Y, THETA, OPENING, JAW = range(5)


def as_rows(grasps) -> np.ndarray:
    """``grasps`` as a float64 ``(N, 5)`` array (a single row becomes ``(1, 5)``).

    Examples
    --------
    >>> as_rows([10, 20, 30, 40, 8]).shape
    (1, 5)
    >>> as_rows([]).shape
    (0, 5)
    """
    rows = np.asarray(grasps, dtype=np.float64)
    if rows.ndim == 1 and rows.size == 5:
        rows = rows[None, :]
    if rows.size == 0:
        return np.zeros((0, 5), dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 5:
        raise ArgumentError(f"grasp rows must have shape (N, 5), got {rows.shape}")
    return rows


def wrap_half_turn(angle_rad):
    """Wrap angles (radians) to ``[-pi/2, pi/2)``: a grasp and its 180° turn are one grasp.

    Examples
    --------
    >>> round(float(wrap_half_turn(3 * np.pi / 4)), 6)
    -0.785398
    """
    return (np.asarray(angle_rad, dtype=np.float64) + np.pi / 2) % np.pi - np.pi / 2


def phi(grasps) -> np.ndarray:
    """Counter-clockwise grasp angle in radians, ``-theta`` wrapped to ``[-pi/2, pi/2)``. Shape ``(N,)``.

    Examples
    --------
    >>> phi([10, 10, 30, 20, 5]).round(6).tolist()
    [-0.523599]
    """
    rows = as_rows(grasps)
    return wrap_half_turn(-np.deg2rad(rows[:, THETA]))


def theta_from_phi(phi_rad) -> np.ndarray:
    """Jacquard ``theta_deg`` (clockwise positive) from a counter-clockwise angle in radians.

    Examples
    --------
    >>> float(theta_from_phi(-np.pi / 6).round(6))
    30.0
    """
    return -np.rad2deg(np.asarray(phi_rad, dtype=np.float64))


def axes(grasps):
    """Unit vectors ``u`` (along the grasp axis) and ``v`` (across), each ``(N, 2)`` in (x, y-down).

    Examples
    --------
    >>> u, v = axes([0, 0, 90, 10, 5])
    >>> u.round(6).tolist(), v.round(6).tolist()
    ([[0.0, 1.0]], [[-1.0, 0.0]])
    """
    theta = np.deg2rad(as_rows(grasps)[:, THETA])
    u = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    v = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    return u, v


def corners(grasps) -> np.ndarray:
    """Rectangle corners, ``(N, 4, 2)`` float64 (x, y), in a consistent winding order.

    Examples
    --------
    >>> corners([50, 40, 0, 20, 10]).tolist()
    [[[60.0, 45.0], [40.0, 45.0], [40.0, 35.0], [60.0, 35.0]]]
    """
    rows = as_rows(grasps)
    u, v = axes(rows)
    centre = rows[:, None, [X, Y]]
    half_u = (rows[:, OPENING] / 2)[:, None] * u
    half_v = (rows[:, JAW] / 2)[:, None] * v
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    return (
        centre
        + signs[None, :, 0, None] * half_u[:, None, :]
        + signs[None, :, 1, None] * half_v[:, None, :]
    )


def area(grasps) -> np.ndarray:
    """Rectangle areas in square pixels, ``(N,)``.

    Examples
    --------
    >>> area([[0, 0, 0, 20, 10], [0, 0, 45, 6, 4]]).tolist()
    [200.0, 24.0]
    """
    rows = as_rows(grasps)
    return rows[:, OPENING] * rows[:, JAW]


def compact(grasps) -> np.ndarray:
    """The compact (middle-third) region used for the training maps: ``opening / 3``, full jaw.

    Examples
    --------
    >>> compact([50, 40, 0, 30, 10]).tolist()
    [[50.0, 40.0, 0.0, 10.0, 10.0]]
    """
    rows = as_rows(grasps).copy()
    rows[:, OPENING] /= 3.0
    return rows


def scale(grasps, factor: float) -> np.ndarray:
    """Rows of an image resized by ``factor`` (whole image, no crop): x, y, opening, jaw scaled.

    Examples
    --------
    >>> scale([50, 40, 15, 30, 10], 0.5).tolist()
    [[25.0, 20.0, 15.0, 15.0, 5.0]]
    """
    rows = as_rows(grasps).copy()
    rows[:, [X, Y, OPENING, JAW]] *= factor
    return rows


def rot90(grasps, k: int, size: float) -> np.ndarray:
    """Rows after ``np.rot90(image, k)`` of a ``size`` x ``size`` image (k counter-clockwise quarter turns).

    Examples
    --------
    >>> rot90([10, 20, 0, 30, 10], 1, 100).tolist()
    [[20.0, 90.0, -90.0, 30.0, 10.0]]
    """
    rows = as_rows(grasps).copy()
    for _ in range(int(k) % 4):
        x = rows[:, X].copy()
        rows[:, X] = rows[:, Y]
        np.subtract(size, x, out=rows[:, Y])
        rows[:, THETA] -= 90.0
    rows[:, THETA] = (rows[:, THETA] + 180.0) % 360.0 - 180.0
    return rows


def zoom(grasps, factor: float, size: float) -> np.ndarray:
    """Rows after keeping the central ``factor * size`` square and resizing it back to ``size``.

    Examples
    --------
    >>> zoom([60, 50, 0, 20, 10], 0.5, 100).tolist()
    [[70.0, 50.0, 0.0, 40.0, 20.0]]
    """
    rows = as_rows(grasps).copy()
    half = size / 2.0
    centre, sides = rows[:, X : Y + 1], rows[:, OPENING : JAW + 1]
    centre -= half
    centre /= factor
    centre += half
    sides /= factor
    return rows


def rot90_zoom(grasps, k: int, factor: float, size: float) -> np.ndarray:
    """Rows after the paper's augmentation of a ``size`` x ``size`` image: :func:`rot90` by ``k``
    when ``k % 4``, then :func:`zoom` by ``factor`` when it is not 1 (each step skipped as the
    images skip it). Bit for bit those functions in turn (tested): the same operations in the
    same order, each on a one-dimensional run of a transposed copy (where numpy's calls cost
    least), in a dozen calls instead of one or more per column and turn.

    Examples
    --------
    >>> rows = [[10, 20, 0, 30, 10], [70, 40, 45, 12, 6]]
    >>> rot90_zoom(rows, 1, 0.5, 100).tolist()
    [[-10.0, 130.0, -90.0, 60.0, 20.0], [30.0, 10.0, -45.0, 24.0, 12.0]]
    >>> np.array_equal(rot90_zoom(rows, 3, 0.8, 100), zoom(rot90(rows, 3, 100), 0.8, 100))
    True
    """
    rows = as_rows(grasps)
    count = len(rows)
    columns = np.array(rows.T, order="C")  # (5, N): each field a contiguous run
    turns = int(k) % 4
    if turns:
        x, y, theta = columns[X], columns[Y], columns[THETA]
        for _ in range(turns):  # (x, y) -> (y, size - x), theta - 90, per turn
            x, y = y, np.subtract(size, x)
            theta = theta - 90.0
        columns[X], columns[Y] = x, y
        np.subtract(np.remainder(theta + 180.0, 360.0), 180.0, out=columns[THETA])
    if factor != 1.0:
        half, flat = size / 2.0, columns.reshape(-1)
        centre, sides = flat[X * count : (Y + 1) * count], flat[OPENING * count : (JAW + 1) * count]
        centre -= half
        centre /= factor
        centre += half
        sides /= factor
    return np.ascontiguousarray(columns.T)

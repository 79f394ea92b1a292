"""Exact areas of convex polygon intersections, vectorised over many pairs.

The rectangle metric needs the intersection over union of every (prediction,
ground truth) pair of an image. Both are convex quadrilaterals, so their
intersection is the subject polygon clipped by the four half-planes of the
other one (Sutherland–Hodgman). Every pair is clipped at once: polygons are
fixed-width vertex arrays with a validity mask, so there is no Python loop over
pairs, only over the four clip edges.
"""

import numpy as np


def signed_area(polygons: np.ndarray) -> np.ndarray:
    """Shoelace signed area of closed polygons.

    Parameters
    ----------
    polygons : ndarray, (..., V, 2) float64
        Vertices (x, y) in order; the last vertex connects back to the first.

    Returns
    -------
    ndarray, (...,) float64
        Positive for counter-clockwise order in (x, y) with y up (= clockwise as
        displayed with y down), negative for the other winding.

    Examples
    --------
    >>> square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    >>> float(signed_area(square)), float(signed_area(square[::-1]))
    (4.0, -4.0)
    """
    x, y = polygons[..., 0], polygons[..., 1]
    x_next, y_next = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    return 0.5 * np.sum(x * y_next - x_next * y, axis=-1)


def _compact(x: np.ndarray, y: np.ndarray, valid: np.ndarray):
    """Move the valid vertices of each polygon to the front, keeping their order.

    Parameters are ``(P, V)`` arrays; returns ``(x, y, keep)`` with as many
    slots as the largest polygon. Unused slots repeat the polygon's first
    vertex, so a shoelace sum or a further clip sees only zero-length edges
    there.
    """
    count = valid.sum(axis=1)
    width = max(int(count.max(initial=0)), 1)
    rows, cols = np.nonzero(valid)
    slots = (np.cumsum(valid, axis=1) - 1)[rows, cols]
    out_x, out_y = np.zeros((len(x), width)), np.zeros((len(x), width))
    out_x[rows, slots], out_y[rows, slots] = x[rows, cols], y[rows, cols]
    keep = np.arange(width)[None, :] < count[:, None]
    out_x = np.where(keep, out_x, out_x[:, :1])
    out_y = np.where(keep, out_y, out_y[:, :1])
    return out_x, out_y, keep


def _clip_half_plane(x, y, keep, start, direction, sign):
    """Clip polygons by one half-plane of each pair (Sutherland–Hodgman step).

    Parameters
    ----------
    x, y : ndarray, (P, V)
        Compacted polygon vertices (unused slots repeat vertex 0).
    keep : ndarray, (P, V) bool
        Which slots are real vertices.
    start, direction : ndarray, (P, 2)
        A point of the clip line and its direction.
    sign : ndarray, (P,)
        +1 keeps the left side of ``direction`` (x, y-up terms), -1 the right side.
    """
    dist = (sign * direction[:, 0])[:, None] * (y - start[:, 1:2]) - (sign * direction[:, 1])[
        :, None
    ] * (x - start[:, 0:1])
    previous = np.roll(np.arange(x.shape[1]), 1)
    prev_x, prev_y, prev_dist = x[:, previous], y[:, previous], dist[:, previous]
    inside, prev_inside = dist >= 0.0, prev_dist >= 0.0
    crossing = inside != prev_inside
    t = np.where(crossing, prev_dist / np.where(crossing, prev_dist - dist, 1.0), 0.0)
    # edge (previous -> current) emits: the crossing point, then the current vertex if inside
    pairs, width = x.shape
    out_x, out_y = np.empty((pairs, width, 2)), np.empty((pairs, width, 2))
    out_x[..., 0], out_x[..., 1] = prev_x + t * (x - prev_x), x
    out_y[..., 0], out_y[..., 1] = prev_y + t * (y - prev_y), y
    valid = np.empty((pairs, width, 2), dtype=bool)
    valid[..., 0], valid[..., 1] = crossing, inside & keep
    return _compact(out_x.reshape(pairs, -1), out_y.reshape(pairs, -1), valid.reshape(pairs, -1))


def intersection_area(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Exact area of the intersection of pairs of convex polygons.

    Parameters
    ----------
    subject, clip : ndarray, (P, V, 2) float64
        ``P`` pairs of convex polygons with ``V`` vertices each, any winding
        (each ``clip`` polygon must have non-zero area to define its sides).

    Returns
    -------
    ndarray, (P,) float64
        Intersection areas, in the squared units of the coordinates.

    Examples
    --------
    >>> a = np.array([[[0, 0], [2, 0], [2, 2], [0, 2]]], dtype=float)
    >>> b = a + 1.0
    >>> intersection_area(a, b).tolist()
    [1.0]
    >>> diamond = np.array([[[1, -1], [3, 1], [1, 3], [-1, 1]]], dtype=float)
    >>> intersection_area(a, diamond).tolist()
    [4.0]
    """
    subject = np.asarray(subject, dtype=np.float64)
    clip = np.asarray(clip, dtype=np.float64)
    if subject.shape[0] == 0:
        return np.zeros(0, dtype=np.float64)
    # coordinates relative to one point per pair: keeps tiny polygons far from the origin exact
    origin = clip[:, :1, :]
    subject, clip = subject - origin, clip - origin
    sign = np.sign(signed_area(clip))
    x, y = subject[..., 0], subject[..., 1]
    keep = np.ones(x.shape, dtype=bool)
    vertices = clip.shape[1]
    for edge in range(vertices):
        start = clip[:, edge]
        x, y, keep = _clip_half_plane(
            x, y, keep, start, clip[:, (edge + 1) % vertices] - start, sign
        )
    area = np.abs(signed_area(np.stack([x, y], axis=-1)))
    return np.where(keep.sum(axis=1) >= 3, area, 0.0)

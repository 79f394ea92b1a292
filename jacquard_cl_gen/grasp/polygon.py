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
    """
    x, y = polygons[..., 0], polygons[..., 1]
    x_next, y_next = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    return 0.5 * np.sum(x * y_next - x_next * y, axis=-1)


def _compact(points: np.ndarray, valid: np.ndarray):
    """Move the valid vertices of each polygon to the front, keeping their order.

    Unused slots are filled with the polygon's first vertex, so a shoelace sum
    or a further clip over all slots sees only zero-length edges there.
    """
    order = np.argsort(~valid, axis=1, kind="stable")
    points = np.take_along_axis(points, order[..., None], axis=1)
    count = valid.sum(axis=1)
    width = max(int(count.max(initial=0)), 1)
    points, slot = points[:, :width], np.arange(width)[None, :]
    keep = slot < count[:, None]
    points = np.where(keep[..., None], points, points[:, :1])
    return points, keep


def _clip_half_plane(points, keep, start, normal_sign, direction):
    """Clip polygons by the half-plane left of (or right of) the directed line through ``start``.

    Parameters
    ----------
    points : ndarray, (P, V, 2)
        Compacted polygon vertices (unused slots repeat vertex 0).
    keep : ndarray, (P, V) bool
        Which slots are real vertices.
    start, direction : ndarray, (P, 2)
        A point of the clip line and its direction.
    normal_sign : ndarray, (P,)
        +1 keeps the left side of ``direction`` (in x, y-up terms), -1 the right side.
    """
    rel = points - start[:, None, :]
    dist = normal_sign[:, None] * (direction[:, None, 0] * rel[..., 1] - direction[:, None, 1] * rel[..., 0])
    inside = dist >= 0.0
    prev_points = np.roll(points, 1, axis=1)
    prev_dist = np.roll(dist, 1, axis=1)
    prev_inside = prev_dist >= 0.0
    crossing = inside != prev_inside
    denom = np.where(crossing, prev_dist - dist, 1.0)
    t = np.where(crossing, prev_dist / denom, 0.0)
    cut = prev_points + t[..., None] * (points - prev_points)
    # edge (prev -> current) emits: the crossing point, then the current vertex if inside
    out = np.stack([cut, points], axis=2).reshape(points.shape[0], -1, 2)
    valid = np.stack([crossing, inside & keep], axis=2).reshape(points.shape[0], -1)
    return _compact(out, valid)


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
    """
    subject = np.asarray(subject, dtype=np.float64)
    clip = np.asarray(clip, dtype=np.float64)
    pairs = subject.shape[0]
    if pairs == 0:
        return np.zeros(0, dtype=np.float64)
    # clip coordinates relative to one point per pair: keeps tiny polygons far from the origin exact
    origin = clip[:, :1, :]
    subject, clip = subject - origin, clip - origin
    sign = np.sign(signed_area(clip))
    points, keep = subject, np.ones(subject.shape[:2], dtype=bool)
    vertices = clip.shape[1]
    for edge in range(vertices):
        start = clip[:, edge]
        direction = clip[:, (edge + 1) % vertices] - start
        points, keep = _clip_half_plane(points, keep, start, sign, direction)
    area = np.abs(signed_area(points))
    return np.where(keep.sum(axis=1) >= 3, area, 0.0)

"""Antipodal grasp rectangles consistent with the rendered geometry.

For each shape, ``candidates_<key>(p, rng, n)`` proposes grasps in the object
frame: ``(n, 4)`` float64 rows ``u, v, angle_deg, opening`` where ``angle_deg``
turns the grasp axis from +u towards +v (the frame turns onto the image with
the same handedness, so it adds to the pose angle to give Jacquard's theta) and
``opening`` spans the part across the axis plus a margin on each side.

:func:`scene_grasps` moves them onto the image, keeps those whose centre is on
the object and whose two jaw tips land on lower ground than the centre (the
gripper closes from both sides of the part it grasps: checked on the height map
actually rendered, not on the formulas), and expands each kept grasp into a
run of jaw-size repeats as in Jacquard: same ``x;y;theta;opening``, the first
line with the scene's default jaw. Angles go through
:func:`jacquard_cl_gen.render.exact.sincos_degrees` (exact operations), so the
kept grasps are the same on every machine.
"""

import numpy as np

from ..grasp import rectangles
from ..render.exact import sincos_degrees, standard_normal
from . import shapes

#: Jaw tips must be at least this much lower than the grasp centre (pixels of height).
MIN_TIP_DROP = 3.0
JAW_FACTORS = np.array([0.5, 0.75, 1.25, 1.5, 1.75])
RUN_LENGTHS = np.array([1, 2, 3, 4, 5])
RUN_WEIGHTS = np.array([0.4, 0.2, 0.2, 0.1, 0.1])
#: Shapes grasped as a whole convex body: both jaw tips must also be off the object.
CLEAR_TIPS = frozenset({"soda_can", "pencil", "bottle", "mug"})


def _normal(rng, scale, n):
    """``n`` normal draws of mean 0 and standard deviation ``scale`` (exact, see :func:`standard_normal`)."""
    return scale * standard_normal(rng, n)


def _margin(rng, n, lo=8.0, hi=22.0):
    return rng.uniform(lo, hi, n)


def _rows(u, v, angle, opening):
    return np.stack([u, v, angle, opening], axis=1).astype(np.float64)


def candidates_soda_can(p, rng, n):
    """Across the can: perpendicular to a lying can's axis, or through a standing can's lid."""
    r = p["radius"]
    if p["standing"]:
        u = _normal(rng, 0.08 * r, n)
        v = _normal(rng, 0.08 * r, n)
        angle = 90 + rng.uniform(-12, 12, n)
    else:
        u = rng.uniform(-0.38, 0.38, n) * p["length"]
        v = rng.uniform(-0.15, 0.15, n) * r
        angle = 90 + _normal(rng, 5, n)
    return _rows(u, v, angle, 2 * r + 2 * _margin(rng, n))


def candidates_pencil(p, rng, n):
    """Across the thin side, the jaws along the length, anywhere on the painted body."""
    a, half = p["apothem"], p["length"] / 2
    u = rng.uniform(-half + p["eraser"] + 20, half - p["tip"] - 10, n)
    v = rng.uniform(-0.25, 0.25, n) * a
    angle = 90 + _normal(rng, 4, n)
    return _rows(u, v, angle, 4 * a / shapes.SQRT3 + 2 * _margin(rng, n, 6, 16))


def candidates_bowl(p, rng, n):
    """Pinches across the rim wall, the axis radial, all around the bowl."""
    big, t = p["radius"], p["rim"]
    psi = rng.uniform(0, 360, n)  # degrees around the bowl
    radius = big - t / 2 + _normal(rng, t / 10, n)
    angle = psi + _normal(rng, 4, n)
    sin, cos = sincos_degrees(psi)
    return _rows(radius * cos, radius * sin, angle, t + 2 * _margin(rng, n, 9, 22))


def candidates_airplane(p, rng, n):
    """Across a wing (axis along the chord) or across the fuselage ahead of / behind the wing."""
    length, rf = p["length"], p["fuselage"]
    kind = rng.choice(3, size=n, p=[0.5, 0.35, 0.15])
    out = np.empty((n, 4))
    # wings
    s = rng.uniform(rf + 25, p["span"] / 2 - 15, n)
    lead, chord = shapes.wing_leading_edge(s, p)
    side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    wing = _rows(
        lead - chord / 2 + _normal(rng, 0.08, n) * chord,
        side * s,
        _normal(rng, 4, n),
        chord * 1.04 + 2 * _margin(rng, n),
    )
    # fuselage ahead of the wing root
    uf = rng.uniform(p["wing_at"] + 15, 0.42 * length, n)
    rho = shapes.fuselage_radius(uf, p)
    front = _rows(
        uf, rng.uniform(-0.2, 0.2, n) * rho, 90 + _normal(rng, 4, n), 2 * rho + 2 * _margin(rng, n)
    )
    # fuselage between the wing's trailing edge (where a jaw would reach it) and the tailplane
    lead_r, chord_r = shapes.wing_leading_edge(np.full(n, rf + 40.0), p)
    ur = rng.uniform(-0.28 * length, np.maximum(lead_r - chord_r - 15, -0.28 * length + 1))
    rho_r = shapes.fuselage_radius(ur, p)
    rear = _rows(
        ur,
        rng.uniform(-0.2, 0.2, n) * rho_r,
        90 + _normal(rng, 4, n),
        2 * rho_r + 2 * _margin(rng, n),
    )
    for k, rows in enumerate((wing, front, rear)):
        out[kind == k] = rows[kind == k]
    return out


def candidates_desk_lamp(p, rng, n):
    """Across the free part of the arm, or across the base on the side away from the arm."""
    lo, hi = shapes.arm_grasp_range(p)
    on_arm = rng.random(n) < 0.6
    arm = _rows(
        rng.uniform(lo, hi, n),
        rng.uniform(-0.2, 0.2, n) * p["arm_width"],
        90 + _normal(rng, 4, n),
        p["arm_width"] + 2 * _margin(rng, n),
    )
    rb = p["base"]
    ub = rng.uniform(-0.6, -0.15, n) * rb
    chord = 2 * np.sqrt(rb * rb - ub * ub)
    base = _rows(
        ub - p["centre_shift"],
        rng.uniform(-0.1, 0.1, n) * rb,
        90 + _normal(rng, 4, n),
        chord + 2 * _margin(rng, n),
    )
    return np.where(on_arm[:, None], arm, base)


def candidates_mug(p, rng, n):
    """Across the body, the axis away from the handle."""
    r = p["radius"]
    return _rows(
        _normal(rng, 0.08 * r, n),
        _normal(rng, 0.08 * r, n),
        90 + rng.uniform(-15, 15, n),
        2 * r + 2 * _margin(rng, n),
    )


def candidates_bottle(p, rng, n):
    """Across the body or across the neck."""
    length = p["length"]
    u = (
        np.where(rng.random(n) < 0.7, rng.uniform(-0.45, 0.1, n), rng.uniform(0.3, 0.45, n))
        * length
    )
    rad = shapes.bottle_radius(u, p).astype(np.float64)
    return _rows(
        u, rng.uniform(-0.15, 0.15, n) * rad, 90 + _normal(rng, 4, n), 2 * rad + 2 * _margin(rng, n)
    )


CANDIDATES = {
    "soda_can": candidates_soda_can,
    "pencil": candidates_pencil,
    "bowl": candidates_bowl,
    "airplane": candidates_airplane,
    "desk_lamp": candidates_desk_lamp,
    "mug": candidates_mug,
    "bottle": candidates_bottle,
}


def to_image(local, centre, pose_deg):
    """Object-frame candidates ``(n, 4)`` to Jacquard rows ``(n, 5)`` with a zero jaw.

    ``centre`` is the frame origin in image pixels (x, y), ``pose_deg`` the turn of
    the frame's +u axis from +x towards +y (clockwise as displayed).
    """
    sin, cos = (float(value) for value in sincos_degrees(pose_deg))
    u, v = local[:, 0], local[:, 1]
    rows = np.zeros((len(local), 5))
    rows[:, rectangles.X] = centre[0] + u * cos - v * sin
    rows[:, rectangles.Y] = centre[1] + u * sin + v * cos
    rows[:, rectangles.THETA] = (pose_deg + local[:, 2] + 90.0) % 180.0 - 90.0
    rows[:, rectangles.OPENING] = local[:, 3]
    return rows


def _lookup(image, x, y):
    size = image.shape[0]
    c = np.clip(np.floor(x).astype(np.int64), 0, size - 1)
    r = np.clip(np.floor(y).astype(np.int64), 0, size - 1)
    return image[r, c]


def valid(rows, height, mask, clear_tips=False):
    """Which grasps are on the object with both jaw tips on lower ground.

    Parameters
    ----------
    rows : (N, 5) float64 Jacquard rows (the jaw is not used).
    height : (S, S) float32 height above the table, pixels.
    mask : (S, S) bool, the object.
    clear_tips : bool
        Also require both tips off the object (bodies grasped whole).

    Returns
    -------
    (N,) bool
    """
    size = height.shape[0]
    x, y, opening = rows[:, rectangles.X], rows[:, rectangles.Y], rows[:, rectangles.OPENING]
    sin, cos = sincos_degrees(rows[:, rectangles.THETA])
    u = np.stack([cos, sin], axis=1)  # along the grasp axis
    tips = [
        rows[:, [rectangles.X, rectangles.Y]] + sign * (opening / 2)[:, None] * u
        for sign in (-1, 1)
    ]
    ok = (x >= 0) & (x < size) & (y >= 0) & (y < size) & _lookup(mask, x, y)
    centre_height = _lookup(height, x, y)
    for tip in tips:
        inside = (tip >= 0).all(axis=1) & (tip < size).all(axis=1)
        ok &= inside & (_lookup(height, tip[:, 0], tip[:, 1]) <= centre_height - MIN_TIP_DROP)
        if clear_tips:
            ok &= ~_lookup(mask, tip[:, 0], tip[:, 1])
    return ok


def jaw_runs(base, default_jaw, rng):
    """Expand ``(n, 5)`` grasps into runs of jaw-size repeats; the first of a run has ``default_jaw``."""
    lengths = rng.choice(RUN_LENGTHS, size=len(base), p=RUN_WEIGHTS)
    factors = np.stack(
        [np.concatenate([[1.0], rng.permutation(JAW_FACTORS)[:4]]) for _ in range(len(base))]
    )
    repeat = np.repeat(np.arange(len(base)), lengths)
    within = np.arange(len(repeat)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    rows = base[repeat].copy()
    rows[:, rectangles.JAW] = default_jaw * factors[repeat, within]
    return rows


def scene_grasps(key, p, centre, pose_deg, height, mask, rng):
    """All grasp lines of one scene, ``(M, 5)`` float64 Jacquard rows rounded to 5 decimals."""
    wanted = int(rng.integers(25, 70))
    local = CANDIDATES[key](p, rng, 4 * wanted)
    rows = to_image(local, centre, pose_deg)
    rows = rows[valid(rows, height, mask, key in CLEAR_TIPS)][:wanted]
    if len(rows) == 0:
        raise RuntimeError(f"no valid grasp for a {key} scene (generator bug)")
    default_jaw = rng.uniform(22, 30)
    return np.round(jaw_runs(rows, default_jaw, rng), 5)


def _number(value: float) -> str:
    return repr(float(value) + 0.0)


def format_grasps(rows) -> str:
    """Jacquard ``grasps.txt`` text: one ``x;y;theta;opening;jaw`` line per row, LF endings."""
    return "".join(";".join(_number(v) for v in row) + "\n" for row in rows)

"""Height-map shapes of the synthetic objects, one pair of functions per category.

Each shape lives in its own object frame: ``u`` along the object's main axis,
``v`` across it (both pixels, the frame is turned and moved onto the table by
:mod:`.scene`). ``params_<key>(obj_rng, scene_rng)`` draws the object's
dimensions (from ``obj_rng``, the same in all five scenes) and the scene's
variation (size factor, pose; from ``scene_rng``). ``render_<key>(u, v, p)``
returns, for ``float32`` arrays ``u, v`` of any shape,

- ``height``: ``float32`` pixels above the table (0 on the table), the top
  surface the overhead camera sees;
- ``part``: ``uint8`` part number, 0 = table, 1.. = parts of the object
  (each gets its own colour).

Grasp construction uses the same parameters (:mod:`.grasps`). Only exact
operations are used (squares as products, no ``**`` or ``hypot``), so the
shapes are the same on every machine.
"""

import math

import numpy as np

SQRT3 = math.sqrt(3.0)


def _sq(x):
    return x * x


def _hypot(a, b):
    return math.sqrt(a * a + b * b)


def _cap(q):
    """``sqrt(max(q, 0))`` for float32 arrays: the top of a round profile."""
    return np.sqrt(np.maximum(q, 0.0, dtype=np.float32))


def _layer(height, part, new_height, inside, part_id):
    """Paint ``new_height`` where ``inside`` and it is above what is there (in place)."""
    above = inside & (new_height > height)
    height[above] = new_height[above]
    part[above] = part_id


def _canvas(u):
    return np.zeros(u.shape, np.float32), np.zeros(u.shape, np.uint8)


# --------------------------------------------------------------------------- soda can
def params_soda_can(obj_rng, scene_rng):
    radius = obj_rng.uniform(52, 76)
    p = {"radius": radius, "length": radius * obj_rng.uniform(3.4, 3.9)}
    s = scene_rng.uniform(0.85, 1.15)
    p = {k: v * s for k, v in p.items()}
    p["standing"] = bool(scene_rng.random() < 0.4)
    p["tilt"] = p["radius"] * scene_rng.uniform(0.3, 0.7)  # side wall seen below the lid (standing)
    return p


def render_soda_can(u, v, p):
    """A cylinder lying along ``u``, or standing and seen obliquely (lid + a band of side wall)."""
    height, part = _canvas(u)
    r, length = p["radius"], p["length"]
    if not p["standing"]:
        body = (np.abs(u) < length / 2) & (np.abs(v) < r)
        top = r + _cap(r * r - v * v)
        _layer(height, part, top, body, 1)
        ends = body & (np.abs(u) > length / 2 - 0.08 * length)
        part[ends] = 2  # aluminium ends
        return height, part
    # side wall: a vertical line at lid edge u0 = sqrt(r^2 - v^2) and height z projects to
    # u = u0 + tilt * (1 - z / length)
    u0 = _cap(r * r - v * v)
    z = length * (1.0 - (u - u0) / p["tilt"])
    wall = (np.abs(v) < r) & (u > 0) & (z > 0) & (z < length)
    _layer(height, part, z.astype(np.float32), wall, 1)
    rad2 = u * u + v * v
    lid = rad2 < r * r
    _layer(height, part, np.full(u.shape, length, np.float32), lid, 2)
    recess = rad2 < _sq(0.88 * r)
    height[recess] = length - 3.0
    tab = recess & (np.abs(v) < 0.18 * r) & (u > 0.25 * r) & (u < 0.65 * r)
    height[tab] = length - 1.5
    part[tab] = 3
    return height, part


# --------------------------------------------------------------------------- pencil
def params_pencil(obj_rng, scene_rng):
    p = {
        "length": obj_rng.uniform(480, 680),
        "apothem": obj_rng.uniform(10, 14),
        "tip": obj_rng.uniform(50, 70),
        "eraser": obj_rng.uniform(28, 40),
    }
    s = scene_rng.uniform(0.9, 1.1)
    return {k: v * s for k, v in p.items()}


def render_pencil(u, v, p):
    """A hexagonal prism lying on a face along ``u``: sharpened tip at +u, eraser at -u."""
    height, part = _canvas(u)
    a, half = p["apothem"], p["length"] / 2
    av = np.abs(v)
    # hexagon lying on a face: flat top for |v| <= a/sqrt3, slanted facets down to the side edges
    hexagon = np.where(av <= a / SQRT3, 2 * a, a + (2 * a / SQRT3 - av) * SQRT3).astype(np.float32)
    wood_start = half - p["tip"]
    ferrule_end = -half + p["eraser"]
    body = (av < 2 * a / SQRT3) & (u > ferrule_end + 12) & (u < wood_start)
    _layer(height, part, hexagon, body, 1)
    # sharpened cone: radius shrinks linearly to the point
    rho = a * np.clip((half - u) / p["tip"], 0, 1)
    cone = (u >= wood_start) & (u < half) & (av < rho)
    _layer(height, part, (a + _cap(rho * rho - v * v)).astype(np.float32), cone, 2)
    part[cone & (u > half - 0.3 * p["tip"])] = 3  # graphite
    ferrule = (u >= ferrule_end) & (u <= ferrule_end + 12) & (av < a)
    _layer(height, part, (a + _cap(a * a - v * v)).astype(np.float32), ferrule, 4)
    rubber = (u >= -half) & (u < ferrule_end) & (av < 0.95 * a)
    _layer(height, part, (a + _cap(_sq(0.95 * a) - v * v)).astype(np.float32), rubber, 5)
    return height, part


# --------------------------------------------------------------------------- bowl
def params_bowl(obj_rng, scene_rng):
    radius = obj_rng.uniform(110, 175)
    p = {
        "radius": radius,
        "rim": obj_rng.uniform(9, 15),
        "depth": radius * obj_rng.uniform(0.35, 0.55),
        "base": obj_rng.uniform(5, 8),
    }
    s = scene_rng.uniform(0.88, 1.12)
    return {k: v * s for k, v in p.items()}


def render_bowl(u, v, p):
    """An open round shell: a rounded rim bead and the concave (darker) inside."""
    height, part = _canvas(u)
    big, t, depth = p["radius"], p["rim"], p["depth"]
    top = depth + p["base"]
    r = np.sqrt(u * u + v * v)
    inner = big - t
    inside = r < inner
    bottom = top - depth * _cap(1.0 - _sq(r / inner))
    _layer(height, part, np.maximum(bottom, 1.0).astype(np.float32), inside, 2)
    rim = (r >= inner) & (r < big)
    bead = top - t / 2 + _cap(_sq(t / 2) - _sq(r - (big - t / 2)))
    _layer(height, part, bead.astype(np.float32), rim, 1)
    return height, part


# --------------------------------------------------------------------------- airplane
def params_airplane(obj_rng, scene_rng):
    length = obj_rng.uniform(460, 660)
    p = {
        "length": length,
        "fuselage": length * obj_rng.uniform(0.05, 0.065),
        "span": length * obj_rng.uniform(0.8, 0.98),
        "root_chord": length * obj_rng.uniform(0.18, 0.23),
        "tip_chord": length * obj_rng.uniform(0.07, 0.1),
        "sweep": length * obj_rng.uniform(0.05, 0.16),
        "wing_at": length * obj_rng.uniform(0.05, 0.12),
    }
    s = scene_rng.uniform(0.85, 1.1)
    return {k: v * s for k, v in p.items()}


def fuselage_radius(u, p):
    """Fuselage radius (pixels) at axial position ``u``: rounded nose, tapered tail."""
    x = np.clip(np.abs(u) / (p["length"] / 2), 0, 1)
    return p["fuselage"] * _cap(1.0 - x * x * x)


def wing_leading_edge(s, p):
    """Leading edge ``u`` and chord of the main wing at spanwise distance ``s = |v|``."""
    frac = np.clip(s / (p["span"] / 2), 0, 1)
    return p["wing_at"] - p["sweep"] * frac, p["root_chord"] + (
        p["tip_chord"] - p["root_chord"]
    ) * frac


def render_airplane(u, v, p):
    """Fuselage (ellipsoid-ish body lying along ``u``, nose at +u), swept wings, tailplane and fin."""
    height, part = _canvas(u)
    length, rf = p["length"], p["fuselage"]
    s = np.abs(v)
    # main wing: thin aerofoil at mid-fuselage height
    lead, chord = wing_leading_edge(s, p)
    x = (lead - chord / 2 - u) / (chord / 2)
    wing = (s < p["span"] / 2) & (np.abs(x) < 1)
    _layer(height, part, (rf + 1 + 5 * _cap(1 - x * x)).astype(np.float32), wing, 2)
    # tailplane
    tail_span, tail_chord, tail_lead = 0.3 * length, 0.09 * length, -0.36 * length
    tlead = tail_lead - 0.3 * tail_chord * np.clip(s / (tail_span / 2), 0, 1)
    xt = (tlead - tail_chord / 2 - u) / (tail_chord / 2)
    tail = (s < tail_span / 2) & (np.abs(xt) < 1)
    _layer(height, part, (rf + 1 + 3 * _cap(1 - xt * xt)).astype(np.float32), tail, 3)
    rho = fuselage_radius(u, p)
    body = s < rho
    _layer(height, part, (rf + _cap(rho * rho - v * v)).astype(np.float32), body, 1)
    cockpit = body & (u > 0.3 * length) & (u < 0.4 * length) & (s < 0.55 * rho)
    part[cockpit] = 4
    fin_start, fin_len = -0.5 * length + 8, 0.13 * length
    ramp = np.clip(1 - (u - fin_start) / fin_len, 0, 1)
    fin = (s < 3.5) & (u > fin_start) & (u < fin_start + fin_len)
    _layer(height, part, (2 * rf + 2.5 * rf * ramp).astype(np.float32), fin, 3)
    return height, part


# --------------------------------------------------------------------------- desk lamp
def params_desk_lamp(obj_rng, scene_rng):
    p = {
        "base": obj_rng.uniform(60, 88),
        "base_height": obj_rng.uniform(12, 20),
        "arm": obj_rng.uniform(250, 340),
        "arm_width": obj_rng.uniform(12, 18),
        "arm_height": obj_rng.uniform(150, 220),
        "shade": obj_rng.uniform(70, 100),
    }
    s = scene_rng.uniform(0.88, 1.1)
    p = {k: v * s for k, v in p.items()}
    p["centre_shift"] = p["arm"] / 2  # puts the object's middle at the frame origin
    return p


def render_desk_lamp(u, v, p):
    """A round base at -u, an arm rising along +u and a dome shade hanging at its end."""
    height, part = _canvas(u)
    u = u + p["centre_shift"]
    rb, hb = p["base"], p["base_height"]
    r = np.sqrt(u * u + v * v)
    base = r < rb
    edge = np.clip((rb - r) / 6.0, 0, 1)  # rounded edge
    _layer(height, part, (hb * (0.4 + 0.6 * edge)).astype(np.float32), base, 1)
    arm = (u > 0) & (u < p["arm"]) & (np.abs(v) < p["arm_width"] / 2)
    rise = hb + (p["arm_height"] - hb) * np.clip(u / p["arm"], 0, 1)
    rod = rise + 0.5 * p["arm_width"] * _cap(1 - _sq(2 * v / p["arm_width"]))
    _layer(height, part, rod.astype(np.float32), arm, 2)
    rs = p["shade"]
    us = u - (p["arm"] + 0.6 * rs)
    rsh = np.sqrt(us * us + v * v)
    shade = rsh < rs
    dome = p["arm_height"] - 0.3 * rs + 0.6 * rs * _cap(1 - _sq(rsh / rs))
    _layer(height, part, dome.astype(np.float32), shade, 3)
    knob = np.sqrt(u * u + v * v) < 0.8 * p["arm_width"]
    _layer(height, part, np.full(u.shape, hb + 8, np.float32), knob, 4)
    return height, part


def arm_grasp_range(p):
    """Axial range (object frame ``u``) of the free part of the lamp arm, between base and shade."""
    lo = p["base"] + 15 - p["centre_shift"]
    hi = p["arm"] - 0.4 * p["shade"] - 15 - p["centre_shift"]
    return lo, hi


# --------------------------------------------------------------------------- distractors
def params_mug(obj_rng, scene_rng):
    p = {
        "radius": obj_rng.uniform(55, 75),
        "wall": obj_rng.uniform(6, 9),
        "height": obj_rng.uniform(150, 200),
        "handle": obj_rng.uniform(35, 50),
    }
    s = scene_rng.uniform(0.9, 1.1)
    return {k: v * s for k, v in p.items()}


def render_mug(u, v, p):
    """A standing mug from above: wall ring, dark inside, C-shaped handle at +u."""
    height, part = _canvas(u)
    r = np.sqrt(u * u + v * v)
    big, wall, tall = p["radius"], p["wall"], p["height"]
    _layer(height, part, np.full(u.shape, tall - 0.6 * tall, np.float32), r < big - wall, 2)
    _layer(height, part, np.full(u.shape, tall, np.float32), (r >= big - wall) & (r < big), 1)
    hu = u - big
    hr = np.sqrt(hu * hu + v * v)
    loop = (hu > 0) & (np.abs(hr - p["handle"] / 2) < 5)
    _layer(height, part, np.full(u.shape, 0.6 * tall, np.float32), loop, 1)
    return height, part


def params_bottle(obj_rng, scene_rng):
    p = {"radius": obj_rng.uniform(35, 50), "length": obj_rng.uniform(380, 520)}
    s = scene_rng.uniform(0.9, 1.1)
    return {k: v * s for k, v in p.items()}


def bottle_radius(u, p):
    """Bottle radius (pixels) at axial ``u``: body, shoulder, neck towards +u."""
    half, r = p["length"] / 2, p["radius"]
    t = np.clip((u - 0.15 * p["length"]) / (0.12 * p["length"]), 0, 1)
    rad = r - (r - 0.35 * r) * (3 * t * t - 2 * t * t * t)
    return np.where(np.abs(u) < half, rad, 0.0).astype(np.float32)


def render_bottle(u, v, p):
    """A bottle lying along ``u`` with its neck and cap at +u."""
    height, part = _canvas(u)
    r, rad = p["radius"], bottle_radius(u, p)
    inside = np.abs(v) < rad
    _layer(height, part, (r + _cap(rad * rad - v * v)).astype(np.float32), inside, 1)
    part[inside & (u > p["length"] / 2 - 25)] = 2
    return height, part


SHAPES = {
    "soda_can": (params_soda_can, render_soda_can),
    "pencil": (params_pencil, render_pencil),
    "bowl": (params_bowl, render_bowl),
    "airplane": (params_airplane, render_airplane),
    "desk_lamp": (params_desk_lamp, render_desk_lamp),
    "mug": (params_mug, render_mug),
    "bottle": (params_bottle, render_bottle),
}


def extent(key, p) -> float:
    """Radius (pixels) of a disc around the frame origin that holds the whole object."""
    if key == "soda_can":
        return (
            _hypot(p["length"] / 2, p["radius"])
            if not p["standing"]
            else p["radius"] + p["tilt"] + 2
        )
    if key == "pencil":
        return p["length"] / 2 + 2
    if key == "bowl":
        return p["radius"] + 2
    if key == "airplane":
        return _hypot(p["length"] / 2, p["span"] / 2) + 2
    if key == "desk_lamp":
        return max(p["arm"] / 2 + 1.6 * p["shade"], p["arm"] / 2 + p["base"]) + 2
    if key == "mug":
        return p["radius"] + p["handle"] + 8
    if key == "bottle":
        return _hypot(p["length"] / 2, p["radius"]) + 2
    raise KeyError(key)

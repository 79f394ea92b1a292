"""One synthetic scene: an object on a plain table seen from above, and its five files.

The object's height map (:mod:`.shapes`) is evaluated on its bounding box only,
turned and moved by the scene's pose; the RGB image is the part colours under
Lambertian shading from the height map's normals, on a plainly lit table with
a soft cast shadow. Depth is the camera distance minus the height; the mask is
exactly the pixels where an object part was drawn.

Every pixel comes from exact operations (:mod:`jacquard_cl_gen.render.exact`,
:mod:`jacquard_cl_gen.render.resample`) and the files from :mod:`.encode`, so a
seed gives the same files on every machine.
"""

from dataclasses import dataclass

import numpy as np

from ..render import exact, resample
from . import catalog, encode, grasps, shapes

TABLE_COLOURS = np.array(
    [[176, 150, 118], [150, 152, 156], [196, 188, 170], [120, 128, 118], [168, 132, 96]], np.float32
)
PNG_LEVEL = 3
DEFLATE_LEVEL = 3
TIFF_NONE, TIFF_DEFLATE = encode.TIFF_NONE, encode.TIFF_DEFLATE
STEREO_STEP = 0.001  # metres: stereo depth is quantised like a disparity map
STEREO_BLOCK = 8  # pixels: stereo noise is correlated over blocks


@dataclass(frozen=True)
class SceneImages:
    """The arrays of one scene.

    Attributes
    ----------
    rgb : (S, S, 3) uint8, RGB order.
    perfect_depth, stereo_depth : (S, S) float32, metres; stereo has zeros (invalid).
    mask : (S, S) uint8, 0 or 255.
    grasps : (M, 5) float64 Jacquard rows.
    """

    rgb: np.ndarray
    perfect_depth: np.ndarray
    stereo_depth: np.ndarray
    mask: np.ndarray
    grasps: np.ndarray


def _object_colours(rng, table):
    """Albedo (RGB, 0..1) per part id 0..7, far enough from the table colour."""
    colours = np.zeros((8, 3), np.float32)
    for part in range(1, 8):
        while True:
            colour = rng.uniform(20, 235, 3).astype(np.float32)
            distance = np.abs(colour - table)
            if distance[0] + distance[1] + distance[2] > 150:
                break
        colours[part] = colour
    return colours


def _fixed_colours(key, colours):
    """Parts whose colour is fixed by what they are (metal, graphite, wood, rubber, inside)."""
    metal = np.float32([200, 200, 206])
    if key == "soda_can":
        colours[2] = metal
        colours[3] = metal * 0.8
    elif key == "pencil":
        colours[2] = np.float32([222, 184, 135])
        colours[3] = np.float32([40, 40, 42])
        colours[4] = metal
        colours[5] = np.float32([232, 140, 150])
    elif key in ("bowl", "mug"):
        colours[2] = colours[1] * 0.62
    elif key == "airplane":
        colours[4] = np.float32([30, 40, 60])
    elif key == "desk_lamp":
        colours[4] = metal * 0.7
    return colours


def _difference(height, axis):
    """Central differences along ``axis`` (one-sided at the two ends), as ``numpy.gradient``."""
    out = np.empty_like(height)
    if height.shape[axis] < 2:
        out[...] = 0
        return out

    def at(sl):
        index = [slice(None)] * 2
        index[axis] = sl
        return tuple(index)

    out[at(slice(1, -1))] = (height[at(slice(2, None))] - height[at(slice(None, -2))]) / np.float32(
        2
    )
    out[at(slice(0, 1))] = height[at(slice(1, 2))] - height[at(slice(0, 1))]
    out[at(slice(-1, None))] = height[at(slice(-1, None))] - height[at(slice(-2, -1))]
    return out


def _shading(height, light):
    """Lambertian + a little specular shading ``(h, w)`` float32 of a height map in pixels."""
    gx = np.clip(_difference(height, 1), -4, 4)
    gy = np.clip(_difference(height, 0), -4, 4)
    norm = np.sqrt(gx * gx + gy * gy + 1.0)
    lambert = np.maximum((-gx * light[0] - gy * light[1] + light[2]) / norm, 0.0)
    half = light + np.float32([0, 0, 1])
    half = half / np.sqrt(half[0] * half[0] + half[1] * half[1] + half[2] * half[2])
    spec = np.maximum((-gx * half[0] - gy * half[1] + half[2]) / norm, 0.0)
    spec2 = spec * spec
    spec4 = spec2 * spec2
    spec8 = spec4 * spec4
    spec30 = spec8 * spec8 * spec8 * spec4 * spec2  # spec ** 30, by multiplication
    return (0.32 + 0.68 * lambert + 0.25 * spec30).astype(np.float32)


def render(spec, scene: int) -> SceneImages:
    """Render scene ``scene`` (0..4) of object ``spec`` (:class:`.catalog.ObjectSpec`)."""
    size = catalog.IMAGE_SIZE
    key = spec.category.key
    obj_rng = catalog.rng_for(spec.seed, spec.category.key, spec.number, "shape")
    rng = catalog.rng_for(spec.seed, spec.category.key, spec.number, "scene", scene)
    params_fn, render_fn = shapes.SHAPES[key]
    p = params_fn(obj_rng, rng)
    radius = shapes.extent(key, p)
    pose = float(rng.uniform(-180, 180))
    slack = max(size / 2 - radius - 12, 0.0)
    centre = size / 2 + rng.uniform(-1, 1, 2) * min(slack, 110)

    # evaluate the shape on its bounding box, at pixel centres
    lo = np.clip(np.floor(centre - radius).astype(int), 0, size)
    hi = np.clip(np.ceil(centre + radius).astype(int) + 1, 0, size)
    xs = np.arange(lo[0], hi[0], dtype=np.float32) + 0.5 - centre[0]
    ys = np.arange(lo[1], hi[1], dtype=np.float32) + 0.5 - centre[1]
    dx, dy = np.meshgrid(xs, ys)
    sin_pose, cos_pose = exact.sincos_degrees(pose)
    ca, sa = np.float32(cos_pose), np.float32(sin_pose)
    box_height, box_part = render_fn(dx * ca + dy * sa, -dx * sa + dy * ca, p)
    height = np.zeros((size, size), np.float32)
    part = np.zeros((size, size), np.uint8)
    window = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
    height[window] = box_height
    part[window] = box_part
    mask = part > 0

    # light: azimuth and elevation per scene
    sin_azimuth, cos_azimuth = exact.sincos_turns(rng.uniform(0, 1))
    sin_elevation, cos_elevation = exact.sincos_degrees(rng.uniform(45, 70))
    light = np.float32([cos_azimuth * cos_elevation, sin_azimuth * cos_elevation, sin_elevation])
    table = TABLE_COLOURS[rng.integers(len(TABLE_COLOURS))] * np.float32(rng.uniform(0.9, 1.1))
    table = np.clip(table, 0, 255)
    colours = _fixed_colours(key, _object_colours(rng, table))

    rgb = _table_image(mask, light, table)
    box_rgb = np.clip(np.rint(colours[box_part] * _shading(box_height, light)[..., None]), 0, 255)
    rgb[window] = np.where((box_part > 0)[..., None], box_rgb.astype(np.uint8), rgb[window])

    camera = np.float32(rng.uniform(0.70, 0.76))
    perfect = (camera - height * np.float32(catalog.METRES_PER_PIXEL)).astype(np.float32)
    stereo = _stereo(perfect, mask, rng)
    rows = grasps.scene_grasps(key, p, centre, pose, height, mask, rng)
    return SceneImages(
        rgb=rgb,
        perfect_depth=perfect,
        stereo_depth=stereo,
        mask=mask.astype(np.uint8) * np.uint8(255),
        grasps=rows,
    )


def _table_image(mask, light, table, small=256):
    """The empty table, ``(S, S, 3)`` uint8: a colour under a smooth falloff and a soft cast shadow.

    Both are smooth, so they are computed at ``small`` pixels and resized up (linear).
    """
    size = mask.shape[0]
    yy, xx = (np.mgrid[0:small, 0:small].astype(np.float32) + 0.5) / small
    across, down = xx - 0.5 + 0.3 * light[0], yy - 0.5 + 0.3 * light[1]
    falloff = 1.0 - 0.18 * (across * across + down * down)
    # the silhouette pushed away from the light, blurred
    factor = small / size
    silhouette = resample.area_float(mask.astype(np.uint8), small, small)
    shift = 18.0 * factor * np.float32([-light[0], -light[1]]) / light[2]
    moved = resample.shift(silhouette, shift[0], shift[1])
    shadow = resample.gaussian_blur(moved, 9 * factor, border="reflect")
    ground = resample.resize(falloff * (1.0 - 0.35 * shadow), size, size, resample.linear_taps)
    return channels_uint8([np.rint(ground * table[k]) for k in range(3)])


def channels_uint8(planes):
    """``(S, S, 3)`` uint8 from three float planes of whole levels, clipped to 0..255."""
    return np.stack([np.clip(plane, 0, 255).astype(np.uint8) for plane in planes], axis=-1)


def _stereo(perfect, mask, rng):
    """Simulated stereo depth: block-correlated noise, quantised, with invalid (zero) regions."""
    size = perfect.shape[0]
    blocks = size // STEREO_BLOCK
    noise = (0.0015 * exact.standard_normal(rng, (blocks, blocks))).astype(np.float32)
    noise = np.repeat(np.repeat(noise, STEREO_BLOCK, 0), STEREO_BLOCK, 1)
    stereo = (np.rint((perfect + noise) / STEREO_STEP) * STEREO_STEP).astype(np.float32)
    # occlusion band beside the object (seen by one camera only)
    offset = int(rng.integers(6, 14))
    band = np.zeros_like(mask)
    band[:, :-offset] = mask[:, offset:]
    stereo[band & ~mask] = 0.0
    # a few specular drop-outs on the table
    for _ in range(int(rng.integers(2, 6))):
        cx, cy = rng.integers(0, size, 2)
        axes_len = tuple(int(a) for a in rng.integers(4, 25, 2))
        stereo[_ellipse(size, int(cx), int(cy), axes_len, float(rng.uniform(0, 180)))] = 0.0
    return stereo


def _ellipse(size, cx, cy, axes_len, angle_deg):
    """Pixels (index tuple) of a filled ellipse centred on pixel ``(cx, cy)``, semi-axes
    ``axes_len`` pixels, the first turned ``angle_deg`` from +x towards +y."""
    reach = max(axes_len)
    ys = np.arange(max(cy - reach, 0), min(cy + reach + 1, size))
    xs = np.arange(max(cx - reach, 0), min(cx + reach + 1, size))
    dy, dx = (ys - cy).astype(np.float64)[:, None], (xs - cx).astype(np.float64)[None, :]
    sin, cos = exact.sincos_degrees(angle_deg)
    along, across = (dx * cos + dy * sin) / axes_len[0], (dy * cos - dx * sin) / axes_len[1]
    rows, cols = np.nonzero(along * along + across * across <= 1.0)
    return ys[rows], xs[cols]


def stereo_compression(index: int, scene: int) -> int:
    """TIFF compression of a stereo map: readers must accept plain TIFFs as well as deflate.

    Scene 0 of every other object is stored uncompressed, everything else
    deflate-compressed (no predictor: third-party readers need no extra codec).
    """
    if scene == 0 and index % 2 == 0:
        return TIFF_NONE
    return TIFF_DEFLATE


def write_object(spec, root):
    """Write the five scenes of one object under ``root``; returns grasp lines per scene.

    Parameters
    ----------
    spec : catalog.ObjectSpec
    root : pathlib.Path
        The release folder; files go to ``root/Jacquard_Dataset_<k>/<object_id>/``.

    Returns
    -------
    list of int
        Number of grasp lines of each scene.
    """
    folder = root / f"Jacquard_Dataset_{spec.part}" / spec.object_id
    folder.mkdir(parents=True, exist_ok=True)
    counts = []
    for scene in range(catalog.SCENES_PER_OBJECT):
        images = render(spec, scene)
        stem = folder / f"{scene}_{spec.object_id}_"
        encode.write_bytes(f"{stem}RGB.png", encode.png_bytes(images.rgb, PNG_LEVEL))
        encode.write_bytes(f"{stem}mask.png", encode.png_bytes(images.mask, 1, rle=True))
        encode.write_bytes(
            f"{stem}perfect_depth.tiff",
            encode.tiff_bytes(images.perfect_depth, TIFF_DEFLATE, DEFLATE_LEVEL),
        )
        encode.write_bytes(
            f"{stem}stereo_depth.tiff",
            encode.tiff_bytes(
                images.stereo_depth, stereo_compression(spec.index, scene), DEFLATE_LEVEL
            ),
        )
        with open(f"{stem}grasps.txt", "w", encoding="ascii", newline="\n") as handle:
            handle.write(grasps.format_grasps(images.grasps))
        counts.append(len(images.grasps))
    return counts

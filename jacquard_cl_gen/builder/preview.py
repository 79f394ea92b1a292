"""Contact sheets of a build: one row per task (recipe order), the same scenes in every row.

Grasp rectangles are drawn from the stored rows with
:func:`jacquard_cl_gen.grasp.rectangles.corners`: jaw sides in red, the other
two sides in green, so a reader sees at once that the rectangles follow the
pixels of every task.
"""

from pathlib import Path

import cv2
import numpy as np

from . import reader
from .. import buildfile
from ..errors import VerifyError
from ..errors import JclError
from ..fileio import atomic_write
from ..grasp.rectangles import corners

#: tiles are enlarged by a whole factor until at least this many pixels wide
MIN_TILE = 160
LABEL_WIDTH = 96
GAP = 4
_JAW_BGR, _SIDE_BGR, _TEXT_BGR = (40, 40, 230), (60, 200, 60), (235, 235, 235)
_SUBPIXEL_BITS = 4
#: largest sheet drawn, pixels (``--tile 100000`` would ask for 30 GB): 64 M pixels = 192 MiB of RGB
MAX_SHEET_PIXELS = 64_000_000
#: file suffix -> cv2.imencode parameters; the sheet is written in the format its name says
SHEET_FORMATS = {
    ".png": [],
    ".jpg": [cv2.IMWRITE_JPEG_QUALITY, 92],
    ".jpeg": [cv2.IMWRITE_JPEG_QUALITY, 92],
    ".webp": [cv2.IMWRITE_WEBP_QUALITY, 92],
    ".bmp": [],
    ".tif": [],
    ".tiff": [],
}


def spread_indices(n_available: int, n_wanted: int) -> np.ndarray:
    """``min(n_wanted, n_available)`` indices spread evenly over ``range(n_available)``, ``(K,)`` int64."""
    k = min(int(n_wanted), int(n_available))
    if k <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.floor(np.arange(k) * (n_available / k)).astype(np.int64))


def draw_grasps(image_bgr: np.ndarray, grasps: np.ndarray, factor: float) -> np.ndarray:
    """Draw grasp rectangles on a BGR tile, in place.

    Parameters
    ----------
    image_bgr : ndarray, (T, T, 3) uint8
        The tile, already enlarged by ``factor``.
    grasps : ndarray, (k, 5)
        Rows at the stored image size, Jacquard convention.
    factor : float
        Tile pixels per stored pixel.
    """
    if len(grasps) == 0:
        return image_bgr
    pts = np.rint(corners(grasps) * factor * (1 << _SUBPIXEL_BITS)).astype(np.int32)  # (k, 4, 2)
    # corners go +u+v, -u+v, -u-v, +u-v: sides 1-2 and 3-0 lie across the axis, i.e. the jaws
    jaws = np.ascontiguousarray(np.concatenate([pts[:, [1, 2]], pts[:, [3, 0]]]))  # (2k, 2, 2)
    sides = np.ascontiguousarray(np.concatenate([pts[:, [0, 1]], pts[:, [2, 3]]]))
    cv2.polylines(image_bgr, list(sides), False, _SIDE_BGR, 1, cv2.LINE_AA, _SUBPIXEL_BITS)
    cv2.polylines(
        image_bgr, list(jaws), False, _JAW_BGR, 2 if factor >= 2 else 1, cv2.LINE_AA, _SUBPIXEL_BITS
    )
    return image_bgr


def _wrap(text: str, width: int, scale: float) -> list:
    """Split ``text`` into lines that fit ``width`` pixels in the sheet's small font."""
    lines, line = [], ""
    for word in text.split():
        candidate = f"{line} {word}".strip()
        if line and cv2.getTextSize(candidate, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] > width:
            lines.append(line)
            candidate = word
        line = candidate
    return lines + ([line] if line else [])


def _label(width: int, height: int, text: str, sub: str = "") -> np.ndarray:
    strip = np.full((height, width, 3), 32, dtype=np.uint8)
    top = max(24, height // 2 - 10)
    cv2.putText(strip, text, (8, top), cv2.FONT_HERSHEY_SIMPLEX, 0.7, _TEXT_BGR, 2, cv2.LINE_AA)
    # as many wrapped lines of the description as fit under the task id
    for n, line in enumerate(_wrap(sub, width - 12, 0.38)[: max(0, (height - top - 6) // 14)]):
        cv2.putText(
            strip,
            line,
            (8, top + 20 + 14 * n),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.38,
            _TEXT_BGR,
            1,
            cv2.LINE_AA,
        )
    return strip


def render_sheet(
    target, *, scenes: int = 6, split: str = "test", grasps_per_scene: int = 10, tile: int = None
) -> np.ndarray:
    """The contact sheet as an RGB image.

    Parameters
    ----------
    target : path
        A build folder or ``.h5``.
    scenes : int
        Scenes per row, spread evenly over the split (the same scenes in every row).
    split : {"train", "val", "test"}
    grasps_per_scene : int
        Rectangles drawn per scene, spread evenly over its grasp rows.
    tile : int, optional
        Tile side in pixels; default the image size enlarged by a whole factor to at
        least :data:`MIN_TILE` (nearest neighbour, so pixels stay visible).

    Returns
    -------
    ndarray, (H, W, 3) uint8, RGB
    """
    if split not in buildfile.SPLITS:
        raise JclError(f"--split {split!r}: expected one of {', '.join(buildfile.SPLITS)}")
    handle, build = reader.open_build(target)
    with handle:
        task_ids = build.task_ids
        first = handle[buildfile.split_group(task_ids[0], split)]
        n = first[buildfile.LABEL].shape[0]
        if n == 0:
            raise JclError(f"{target}: split {split!r} holds no scenes")
        picks = spread_indices(n, scenes)
        size = build.image_size
        if tile is None:
            tile = size * max(1, -(-MIN_TILE // size))
        width = LABEL_WIDTH + len(picks) * (tile + GAP)
        height = len(task_ids) * (tile + GAP) - GAP
        if width * height > MAX_SHEET_PIXELS:
            raise JclError(
                f"--tile {tile} with {len(picks)} scenes x {len(task_ids)} tasks makes a "
                f"{width}x{height} sheet, over the {MAX_SHEET_PIXELS // 10**6} M-pixel "
                "limit: use a smaller --tile or fewer --scenes"
            )
        factor = tile / size
        interpolation = cv2.INTER_NEAREST if tile % size == 0 else cv2.INTER_AREA
        with buildfile.errors_as(VerifyError):
            offsets = buildfile.read_split(handle, build, task_ids[0], split).grasp_offsets
        grasps = [
            reader.read_array(first[buildfile.GRASPS], np.s_[offsets[i] : offsets[i + 1]])
            for i in picks
        ]
        grasps = [g[spread_indices(len(g), grasps_per_scene)] for g in grasps]
        rows = []
        for task_id in task_ids:
            group = handle[buildfile.split_group(task_id, split)]
            row = [
                _label(LABEL_WIDTH, tile, task_id, build.tasks[task_ids.index(task_id)].description)
            ]
            for index, rects in zip(picks, grasps):
                bgr = cv2.cvtColor(
                    reader.read_array(group[buildfile.RGB], int(index)), cv2.COLOR_RGB2BGR
                )
                bgr = cv2.resize(bgr, (tile, tile), interpolation=interpolation)
                row += [np.full((tile, GAP, 3), 32, np.uint8), draw_grasps(bgr, rects, factor)]
            rows.append(np.concatenate(row, axis=1))
            rows.append(np.full((GAP, width, 3), 32, np.uint8))
    return cv2.cvtColor(np.concatenate(rows[:-1], axis=0), cv2.COLOR_BGR2RGB)


def contact_sheet(
    target,
    output,
    *,
    scenes: int = 6,
    split: str = "test",
    grasps_per_scene: int = 10,
    tile: int = None,
) -> Path:
    """Write :func:`render_sheet` at ``output`` in the format its suffix names; returns the path.

    ``.png`` (lossless, the default to use), ``.jpg``/``.jpeg``, ``.webp``, ``.bmp``, ``.tif``/
    ``.tiff``; any other suffix is refused. Written under a temporary name and renamed, so a
    full disk or a failed write leaves nothing at ``output``.
    """
    output = Path(output)
    suffix = output.suffix.lower()
    if suffix not in SHEET_FORMATS or not cv2.haveImageWriter(f"x{suffix}"):
        raise JclError(
            f"{output}: unknown image suffix {output.suffix or '(none)'!r}; "
            f"use one of {', '.join(SHEET_FORMATS)}"
        )
    if not output.parent.is_dir():
        raise JclError(f"{output}: folder {output.parent} does not exist")
    if output.is_dir():
        raise JclError(f"{output}: is a folder")
    sheet = render_sheet(
        target, scenes=scenes, split=split, grasps_per_scene=grasps_per_scene, tile=tile
    )
    ok, encoded = cv2.imencode(
        suffix, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), SHEET_FORMATS[suffix]
    )
    if not ok:
        raise JclError(f"{output}: {suffix} encoding failed")
    return atomic_write(output, lambda tmp: tmp.write_bytes(encoded.tobytes()), "sheet", JclError)

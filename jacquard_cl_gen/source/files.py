"""Reading the files of one Jacquard scene.

Every check names the file (grasps.txt is read by :mod:`.grasps`). Images are
decoded with OpenCV (``cv2.imdecode`` with ``IMREAD_UNCHANGED``, the decoder
of ``cv2.imread``, fed the file's bytes so that an unreadable file and a
corrupt one give different messages), the fastest decoder at hand: a 1024²
PNG takes 10-20 ms, and the source decode dominates a build.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from ..errors import ArgumentError, SourceError
from .grasps import GRASP_FIELDS, MAX_ABS_THETA, MIN_SIDE, read_grasps  # noqa: F401  (public here too)
from ..fileio import read_regular_file
from .images import check_image_header
from .scan import Scene


class SceneData(NamedTuple):
    """The decoded content of one scene.

    Attributes
    ----------
    rgb : numpy.ndarray
        ``(S, S, 3) uint8``, RGB channel order.
    depth : numpy.ndarray
        ``(S, S) float32``, metres (perfect or stereo depth, as asked).
    mask : numpy.ndarray
        ``(S, S) uint8``, 0 = background, 255 = object.
    grasps : numpy.ndarray
        ``(M, 5) float64`` rows ``x, y, theta_deg, opening, jaw`` in pixels of
        the ``S × S`` image, Jacquard convention.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    grasps: np.ndarray


def read_file_bytes(path, what: str) -> bytes:
    """The whole content of one source file (a regular file within its size limit).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What it holds, for the message and the size limit (``"RGB image"``, ``"depth image"``,
        ``"mask"``, ``"grasps file"``: keys of :data:`~jacquard_cl_gen.fileio.SIZE_LIMITS`).

    Returns
    -------
    bytes

    Raises
    ------
    SourceError
        ``"<path>: cannot read <what>: <reason>"``, ``"<path>: <what> is a FIFO (named pipe),
        not a regular file"``, ``"<path>: <what> is 80.0 MiB, over the 64.0 MiB limit ..."``.
    """
    return read_regular_file(path, what)


#: the format each scene file must have (by its first bytes), and the largest image read when the
#: size is not checked (``expected_size=None``): 8192² pixels, 16x a Jacquard image
SCENE_FORMATS = {"RGB image": ("PNG",), "mask": ("PNG",), "depth image": ("TIFF", "BigTIFF")}
MAX_UNCHECKED_PIXELS = 8192 * 8192


@contextlib.contextmanager
def quiet_decoder():
    """Silence the decoders' own messages while decoding: OpenCV's log lines (``[ERROR:0@...]``)
    and libpng's (``libpng error: IDAT: CRC error``, written by libpng straight to file
    descriptor 2). A bad file is reported once, in our one line; both are restored after."""
    try:
        old_level = cv2.setLogLevel(0)  # LOG_LEVEL_SILENT
    except (AttributeError, cv2.error):  # a build of OpenCV without the logging API
        old_level = None
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to silence
        saved = None
    if saved is not None:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
    try:
        yield
    finally:
        if saved is not None:
            os.dup2(saved, 2)
            os.close(saved)
        if old_level is not None:
            cv2.setLogLevel(old_level)


def _decode(path, what: str, data: bytes | None = None, expected_size=None) -> np.ndarray:
    """Decode an image file (or its ``data``, already read) with OpenCV, keeping depth and channels.

    The header is checked before decoding (:func:`~.images.check_image_header`): the format
    by the first bytes (PNG for RGB and mask, TIFF or BigTIFF for depth, whatever the name),
    and the declared size (``expected_size`` square, else at most :data:`MAX_UNCHECKED_PIXELS`):
    a few kB may declare 30000x30000 pixels, refused before they are allocated. A decoder
    failure (OpenCV's pixel limit, memory) is a :class:`SourceError` too.
    """
    raw = read_file_bytes(path, what) if data is None else data
    buffer = np.frombuffer(raw, dtype=np.uint8)
    if buffer.size == 0:
        raise SourceError(f"{path}: {what} file is empty")
    check_image_header(
        raw,
        path,
        what,
        SourceError,
        formats=SCENE_FORMATS.get(what, ("PNG", "TIFF")),
        size=expected_size,
        max_pixels=MAX_UNCHECKED_PIXELS,
    )
    try:
        with quiet_decoder():
            image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    except (cv2.error, MemoryError) as exc:  # e.g. over OpenCV's pixel limit, or out of memory
        text = " ".join(str(exc).split())
        found = re.search(r"error: \([^)]*\) (.*?)(?: in function|$)", text)
        reason = (found.group(1) if found else text)[:160] or type(exc).__name__
        raise SourceError(f"{path}: cannot decode {what} ({reason})") from None
    if image is None:
        raise SourceError(f"{path}: cannot decode {what} (corrupt, truncated or not an image)")
    return image


def _check_size(path, image: np.ndarray, expected_size) -> None:
    if expected_size is None:
        return
    height, width = image.shape[:2]
    if (height, width) != (expected_size, expected_size):
        raise SourceError(
            f"{path}: image is {width}x{height}, expected {expected_size}x{expected_size}"
        )


def _channels(image: np.ndarray) -> int:
    return 1 if image.ndim == 2 else image.shape[2]


def read_rgb(path, expected_size=1024, data: bytes | None = None) -> np.ndarray:
    """Read a scene's ``RGB.png``.

    Parameters
    ----------
    path : str or os.PathLike
        An 8-bit, 3-channel PNG.
    expected_size : int or None
        Required side in pixels; ``None`` skips the check.
    data : bytes, optional
        The file's content when already read (:func:`read_file_bytes`); read from ``path`` else.

    Returns
    -------
    numpy.ndarray
        ``(S, S, 3) uint8`` in RGB order (OpenCV decodes BGR; converted here).
    """
    image = _decode(path, "RGB image", data, expected_size)
    _check_size(path, image, expected_size)
    if image.dtype != np.uint8:
        raise SourceError(f"{path}: RGB image is {image.dtype}, expected 8-bit (uint8)")
    if _channels(image) != 3:
        raise SourceError(f"{path}: RGB image has {_channels(image)} channel(s), expected 3")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_depth(
    path, expected_size=1024, data: bytes | None = None, invalid: str = "error"
) -> np.ndarray:
    """Read a scene's ``perfect_depth.tiff`` or ``stereo_depth.tiff``.

    Compressed and uncompressed float TIFFs are accepted. Finite values are passed through
    (stereo depth holds zeros where the simulated stereo found no match). NaN and ±inf
    (also a float64 value beyond float32's range) are not depths: perfect depth has no
    holes, so they are an error there; in stereo depth they are invalid pixels like its
    zeros, and ``invalid="zero"`` stores them as 0.

    Parameters
    ----------
    path : str or os.PathLike
        A one-channel floating-point TIFF, metres.
    expected_size : int or None
        Required side in pixels; ``None`` skips the check.
    data : bytes, optional
        The file's content when already read (:func:`read_file_bytes`); read from ``path`` else.
    invalid : {"error", "zero"}
        What to do with non-finite pixels (after conversion to float32).

    Returns
    -------
    numpy.ndarray
        ``(S, S) float32``, metres (float64 files are converted), every value finite.

    Raises
    ------
    SourceError
        Unreadable, corrupt, wrong size, channels or type; non-finite pixels with
        ``invalid="error"`` (the message gives their count and the first one's position).
    """
    if invalid not in ("error", "zero"):
        raise ArgumentError(f"invalid must be 'error' or 'zero', not {invalid!r}")
    image = _decode(path, "depth image", data, expected_size)
    _check_size(path, image, expected_size)
    if _channels(image) != 1:
        raise SourceError(f"{path}: depth image has {_channels(image)} channels, expected 1")
    if image.dtype not in (np.float32, np.float64):
        raise SourceError(
            f"{path}: depth image is {image.dtype} integers, "
            "expected floating-point metres (float32)"
        )
    with np.errstate(over="ignore"):  # float64 beyond float32's range becomes inf: caught below
        depth = np.ascontiguousarray(image, dtype=np.float32)
    bad = ~np.isfinite(depth)
    if bad.any():
        if invalid == "zero":
            depth[bad] = 0.0
        else:
            row, col = (int(v[0]) for v in np.nonzero(bad))
            raise SourceError(
                f"{path}: depth image has {int(bad.sum())} NaN/inf pixel(s), first at "
                f"x={col}, y={row} (value {depth[row, col]}); perfect depth has no holes"
            )
    return depth


def read_mask(path, expected_size=1024, data: bytes | None = None) -> np.ndarray:
    """Read a scene's ``mask.png``.

    A 3-channel mask whose channels are equal is accepted (one is kept).

    Parameters
    ----------
    path : str or os.PathLike
        An 8-bit PNG, object where the value is above 127.
    expected_size : int or None
        Required side in pixels; ``None`` skips the check.
    data : bytes, optional
        The file's content when already read (:func:`read_file_bytes`); read from ``path`` else.

    Returns
    -------
    numpy.ndarray
        ``(S, S) uint8``, 0 = background, 255 = object.
    """
    image = _decode(path, "mask", data, expected_size)
    _check_size(path, image, expected_size)
    if image.dtype != np.uint8:
        raise SourceError(f"{path}: mask is {image.dtype}, expected 8-bit (uint8)")
    channels = _channels(image)
    if channels == 3:
        if not ((image[..., 0] == image[..., 1]).all() and (image[..., 0] == image[..., 2]).all()):
            raise SourceError(f"{path}: mask has 3 channels that differ, expected one channel")
        image = image[..., 0]
    elif channels != 1:
        raise SourceError(f"{path}: mask has {channels} channels, expected 1")
    # cv2.threshold is ~10x faster than np.where on a 1024² mask.
    mask = cv2.threshold(np.ascontiguousarray(image), 127, 255, cv2.THRESH_BINARY)[1]
    if cv2.countNonZero(mask) == 0:
        raise SourceError(f"{path}: mask is empty (no pixel > 127)")
    return mask


def load_scene(scene: Scene, depth: str = "perfect", expected_size=1024) -> SceneData:
    """Decode one scene: RGB, the chosen depth, mask and grasps.

    :func:`load_scene_with_bytes` without the files' bytes; see it for the parameters and errors.
    """
    return load_scene_with_bytes(scene, depth, expected_size)[0]


def load_scene_with_bytes(
    scene: Scene, depth: str = "perfect", expected_size=1024
) -> tuple[SceneData, dict[Path, bytes]]:
    """Decode one scene and keep the bytes of the four files it read (each file is read once).

    The build hashes those bytes for the manifest instead of reading the files a second time.
    Files are read and checked one after the other (RGB, depth, mask, grasps), so the first
    bad file is the one named.

    Parameters
    ----------
    scene : Scene
        A scene from :func:`~jacquard_cl_gen.source.scan.scan`.
    depth : {"perfect", "stereo"}
        Which depth map to read.
    expected_size : int or None
        Required image side in pixels (1024 in the release); ``None`` skips
        the size checks.

    Returns
    -------
    data : SceneData
        ``rgb (S,S,3) uint8``, ``depth (S,S) float32`` metres,
        ``mask (S,S) uint8`` 0/255, ``grasps (M,5) float64``.
    files : dict
        ``{path: bytes}`` of the RGB, depth, mask and grasps files, in that order
        (paths as in ``scene``).

    Raises
    ------
    SourceError
        A file is missing, unreadable, corrupt, of the wrong size, channel
        count or type; the mask is empty; a grasp line is invalid.
    """
    if depth not in ("perfect", "stereo"):
        raise ArgumentError(f"depth must be 'perfect' or 'stereo', not {depth!r}")
    files = {}

    def read(path, what):
        files[path] = read_file_bytes(path, what)
        return files[path]

    rgb = read_rgb(scene.rgb, expected_size, read(scene.rgb, "RGB image"))
    if expected_size is None:
        # Unchecked size: the other images must still match the RGB image.
        if rgb.shape[0] != rgb.shape[1]:
            raise SourceError(
                f"{scene.rgb}: image is {rgb.shape[1]}x{rgb.shape[0]}, expected a square image"
            )
        expected_size = rgb.shape[0]
    depth_path = scene.perfect_depth if depth == "perfect" else scene.stereo_depth
    depth_map = read_depth(
        depth_path,
        expected_size,
        read(depth_path, "depth image"),
        invalid="zero" if depth == "stereo" else "error",
    )
    mask = read_mask(scene.mask, expected_size, read(scene.mask, "mask"))
    grasps = read_grasps(scene.grasps, rgb.shape[0], read(scene.grasps, "grasps file"))
    return SceneData(rgb=rgb, depth=depth_map, mask=mask, grasps=grasps), files

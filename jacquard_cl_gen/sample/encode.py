"""PNG and TIFF files of the synthetic release, written by the project itself.

Encoding here rather than with ``cv2.imwrite`` keeps the files independent of the
OpenCV build (its bundled libpng/libtiff/zlib, and the encoder options a given
version has) and keeps the TIFFs baseline: 32-bit float samples, one strip,
either uncompressed or deflate without a predictor, which ``tifffile`` (with no
``imagecodecs``), libtiff, OpenCV and Pillow all read. The deflate streams
come from Python's :mod:`zlib` at a fixed level and strategy: equal pixels
give equal bytes for a given zlib (``zlib.ZLIB_RUNTIME_VERSION``).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import ArgumentError

TIFF_NONE, TIFF_DEFLATE = 1, 8  # TIFF Compression tag values (8: Adobe deflate, zlib stream)

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _deflate(data: bytes, level: int, strategy: int) -> bytes:
    compressor = zlib.compressobj(level, zlib.DEFLATED, 15, 8, strategy)
    return compressor.compress(data) + compressor.flush()


def png_bytes(image: np.ndarray, level: int = 3, rle: bool = False) -> bytes:
    """An 8-bit PNG of ``image``: ``(H, W)`` grey or ``(H, W, 3)`` RGB uint8.

    Every row gets PNG filter type 0 (none): the flat table compresses as well and
    several times faster than with adaptive filters.
    """
    image = np.ascontiguousarray(image, dtype=np.uint8)
    height, width = image.shape[:2]
    colour_type = 2 if image.ndim == 3 else 0
    rows = np.zeros((height, 1 + image[0].size), np.uint8)  # leading 0: filter "none"
    rows[:, 1:] = image.reshape(height, -1)
    header = struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)
    strategy = zlib.Z_RLE if rle else zlib.Z_DEFAULT_STRATEGY
    return (
        _PNG_SIGNATURE
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", _deflate(rows.tobytes(), level, strategy))
        + _chunk(b"IEND", b"")
    )


def tiff_bytes(image: np.ndarray, compression: int = TIFF_DEFLATE, level: int = 3) -> bytes:
    """A little-endian baseline TIFF of a ``(H, W)`` float32 image in one strip.

    ``compression`` is :data:`TIFF_NONE` or :data:`TIFF_DEFLATE` (no predictor).
    """
    if compression not in (TIFF_NONE, TIFF_DEFLATE):
        raise ArgumentError(
            f"TIFF compression {compression}: expected {TIFF_NONE} or {TIFF_DEFLATE}"
        )
    image = np.ascontiguousarray(image, dtype="<f4")
    height, width = image.shape
    raw = image.tobytes()
    data = raw if compression == TIFF_NONE else _deflate(raw, level, zlib.Z_DEFAULT_STRATEGY)
    short, long_ = 3, 4
    entries = [
        (256, long_, width),
        (257, long_, height),
        (258, short, 32),
        (259, short, compression),
        (262, short, 1),
        (273, long_, 0),
        (277, short, 1),
        (278, long_, height),
        (279, long_, len(data)),
        (284, short, 1),
        (339, short, 3),
    ]
    data_offset = 8 + 2 + 12 * len(entries) + 4
    ifd = struct.pack("<H", len(entries))
    for tag, kind, value in entries:
        value = data_offset if tag == 273 else value
        packed = struct.pack("<HH", value, 0) if kind == short else struct.pack("<I", value)
        ifd += struct.pack("<HHI", tag, kind, 1) + packed
    ifd += struct.pack("<I", 0)  # no further image
    return b"II*\x00" + struct.pack("<I", 8) + ifd + data


def write_bytes(path, content: bytes) -> None:
    """Write ``content`` to ``path`` (inside the generator's temporary folder)."""
    Path(path).write_bytes(content)

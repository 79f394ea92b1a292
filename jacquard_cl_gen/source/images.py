"""What an image file is and what size it declares, read from its header before any decoding.

A few kB of PNG, TIFF or JPEG can declare 30000 x 30000 pixels, and the decoder allocates them
(2.7 GB, half a minute) before it finds the data missing. So the real format is taken from the
file's first bytes (magic numbers, never the name), the size from every header variant we
accept (PNG IHDR; classic TIFF and BigTIFF, SHORT, LONG or LONG8 values, the largest of
repeated tags; JPEG's frame headers; WebP's three chunk kinds; BMP), and an image is refused
in one line when it is not the format its role needs or declares more pixels than allowed.
"""

from __future__ import annotations

import struct

#: formats by their first bytes, in the words of the messages
_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    (b"II*\x00", "TIFF"),
    (b"MM\x00*", "TIFF"),
    (b"II+\x00", "BigTIFF"),
    (b"MM\x00+", "BigTIFF"),
    (b"\xff\xd8\xff", "JPEG"),
    (b"BM", "BMP"),
    (b"GIF87a", "GIF"),
    (b"GIF89a", "GIF"),
)
_TIFF_WIDTH, _TIFF_LENGTH = 256, 257
#: TIFF field types holding an unsigned integer: SHORT, LONG, LONG8 (BigTIFF) -> struct code
_TIFF_INTS = {3: "H", 4: "I", 16: "Q"}
#: JPEG frame markers (SOF0-SOF15 but DHT, JPG and DAC), which carry the image size
_JPEG_FRAMES = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def image_format(raw: bytes) -> str | None:
    """The format a file's first bytes say: ``"PNG"``, ``"TIFF"``, ``"BigTIFF"``, ``"JPEG"``,
    ``"WebP"``, ``"BMP"``, ``"GIF"``, or ``None`` (none of these)."""
    if raw[:4] == b"RIFF" and raw[8:12] == b"WEBP":
        return "WebP"
    for magic, name in _MAGIC:
        if raw.startswith(magic):
            return name
    return None


def declared_size(raw: bytes) -> tuple[int, int] | None:
    """``(width, height)`` in pixels that the header of a PNG, TIFF, BigTIFF, JPEG, WebP or BMP
    declares; ``None`` when the format is another or the header cannot be parsed."""
    kind = image_format(raw)
    try:
        if kind == "PNG":
            return struct.unpack(">II", raw[16:24]) if raw[12:16] == b"IHDR" else None
        if kind in ("TIFF", "BigTIFF"):
            return _tiff_size(raw, big=kind == "BigTIFF")
        if kind == "JPEG":
            return _jpeg_size(raw)
        if kind == "WebP":
            return _webp_size(raw)
        if kind == "BMP":
            width, height = struct.unpack("<ii", raw[18:26])
            return abs(width), abs(height)
    except struct.error:  # truncated header
        return None
    return None


def _tiff_size(raw: bytes, big: bool):
    order = "<" if raw[:2] == b"II" else ">"
    if big:  # BigTIFF: bytesize 8, 0, then an 8-byte offset; 8-byte counts, 20-byte entries
        first = struct.unpack(order + "Q", raw[8:16])[0]
        count_code, count_size, entry_size, count_of = "Q", 8, 20, "Q"
    else:
        first = struct.unpack(order + "I", raw[4:8])[0]
        count_code, count_size, entry_size, count_of = "H", 2, 12, "I"
    count = struct.unpack(order + count_code, raw[first : first + count_size])[0]
    found = {}
    start = first + count_size
    for entry in range(
        start, min(start + entry_size * count, len(raw) - entry_size + 1), entry_size
    ):
        tag, kind = struct.unpack(order + "HH", raw[entry : entry + 4])
        if tag not in (_TIFF_WIDTH, _TIFF_LENGTH) or kind not in _TIFF_INTS:
            continue
        n = struct.unpack(order + count_of, raw[entry + 4 : entry + 4 + struct.calcsize(count_of)])[
            0
        ]
        value_at = entry + 4 + struct.calcsize(count_of)
        code = _TIFF_INTS[kind]
        if n != 1 or struct.calcsize(code) > entry_size - (value_at - entry):
            return None  # not one value held in the entry: not a size we can trust
        value = struct.unpack(order + code, raw[value_at : value_at + struct.calcsize(code)])[0]
        # a tag given twice: decoders differ on which one wins, so the bound takes the larger
        found[tag] = max(found.get(tag, 0), value)
    if len(found) != 2:
        return None
    return found[_TIFF_WIDTH], found[_TIFF_LENGTH]


def _jpeg_size(raw: bytes):
    at, size = 2, None
    while at + 4 <= len(raw):
        if raw[at] != 0xFF:
            return size
        marker = raw[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length
            at += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image, start of scan: headers are over
            return size
        length = struct.unpack(">H", raw[at + 2 : at + 4])[0]
        if marker in _JPEG_FRAMES:
            height, width = struct.unpack(">HH", raw[at + 5 : at + 9])
            size = (max(width, size[0]), max(height, size[1])) if size else (width, height)
        at += 2 + length
    return size


def _webp_size(raw: bytes):
    chunk = raw[12:16]
    if chunk == b"VP8X":
        width = int.from_bytes(raw[24:27], "little") + 1
        height = int.from_bytes(raw[27:30], "little") + 1
        return width, height
    if chunk == b"VP8L" and raw[20:21] == b"\x2f":
        bits = int.from_bytes(raw[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 " and raw[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", raw[26:30])
        return width & 0x3FFF, height & 0x3FFF
    return None


def check_image_header(
    raw: bytes,
    path,
    what: str,
    error,
    *,
    formats,
    size=None,
    max_pixels: int | None = None,
    max_aspect: float | None = None,
) -> tuple:
    """Check an image file's header before decoding; returns ``(format, (width, height))``.

    Parameters
    ----------
    raw : bytes
        The file's content (or at least its header).
    path : str or Path
        For the message.
    what : str
        What the file holds (``"RGB image"``, ``"background image"``).
    error : type
        The caller's :class:`~jacquard_cl_gen.errors.JclError` subclass.
    formats : tuple of str
        Formats accepted (names of :func:`image_format`).
    size : int, optional
        The side the image must have (a square ``size x size`` image).
    max_pixels : int, optional
        Largest ``width * height`` accepted.
    max_aspect : float, optional
        Largest ratio of the longer side to the shorter one (bounds what a resize to cover a
        square allocates).

    Raises
    ------
    error
        One line: the format is not accepted (``"is a JPEG file, expected PNG"``), the header
        declares no size we can read, another size, too many pixels or too long a strip.
    """
    kind = image_format(raw)
    if kind not in formats:
        found = f"a {kind} file" if kind else "not a file of a known image format"
        raise error(
            f"{path}: {what} is {found} (by its first bytes), expected {' or '.join(formats)}"
        )
    declared = declared_size(raw)
    if declared is None:
        raise error(
            f"{path}: {what} is a {kind} file whose header gives no image size we can "
            f"read (truncated or corrupt)"
        )
    width, height = declared
    if size is not None and (width, height) != (size, size):
        raise error(f"{path}: image is {width}x{height}, expected {size}x{size}")
    if width < 1 or height < 1:
        raise error(f"{path}: {what} is {width}x{height} pixels, an empty image")
    if max_pixels is not None and width * height > max_pixels:
        raise error(
            f"{path}: {what} declares {width}x{height} pixels, over the limit of "
            f"{max_pixels / 1e6:.1f} million pixels"
        )
    if max_aspect is not None and max(width, height) > max_aspect * min(width, height):
        raise error(
            f"{path}: {what} is {width}x{height} pixels, longer than {max_aspect:g}:1; "
            f"scaled to cover the image it would be too large"
        )
    return kind, declared


#: formats a background image may have, its largest pixel count (8192 x 4096: a 33.5-megapixel
#: photo decodes to 100 MB) and its longest strip (16:1: scaled to cover a 1024² image, at most
#: 16.8 million float32 RGB pixels, 200 MB, where a 1 x 20000 strip would need 3.7 GiB)
BACKGROUND_FORMATS = ("PNG", "JPEG", "TIFF", "BigTIFF", "BMP", "WebP")
MAX_BACKGROUND_PIXELS = 8192 * 4096
MAX_BACKGROUND_ASPECT = 16


def read_background_image(path) -> bytes:
    """The bytes of a background image file, checked before anyone decodes them.

    A regular file within its size limit (:func:`~jacquard_cl_gen.fileio.read_regular_file`)
    whose header (:func:`check_image_header`) says one of :data:`BACKGROUND_FORMATS`, at most
    :data:`MAX_BACKGROUND_PIXELS` and at most :data:`MAX_BACKGROUND_ASPECT`:1. Used by the recipe
    (to hash it) and by :mod:`jacquard_cl_gen.render.backgrounds` (to decode the same bytes).

    Raises
    ------
    RecipeError
        One line: ``"background image not found: <path>"``, ``"<path>: background image is a
        folder, not a regular file"``, ``"... is 300.0 MiB, over ..."``, ``"... declares
        30000x30000 pixels, over the limit ..."``, ``"... is a GIF file ..."``.
    """
    import os
    from ..errors import RecipeError
    from ..fileio import read_regular_file

    if not os.path.lexists(path):
        raise RecipeError(f"background image not found: {path}")
    content = read_regular_file(path, "background image", RecipeError)
    check_image_header(
        content,
        path,
        "background image",
        RecipeError,
        formats=BACKGROUND_FORMATS,
        max_pixels=MAX_BACKGROUND_PIXELS,
        max_aspect=MAX_BACKGROUND_ASPECT,
    )
    return content


__all__ = [
    "image_format",
    "declared_size",
    "check_image_header",
    "read_background_image",
    "BACKGROUND_FORMATS",
    "MAX_BACKGROUND_PIXELS",
    "MAX_BACKGROUND_ASPECT",
]

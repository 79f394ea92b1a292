"""From predicted maps to grasp rectangles (decoding).

The canonical procedure (``docs/metrics.md``): smooth quality (σ = 2), cos 2φ
and sin 2φ (σ = 2) and width (σ = 1) with a Gaussian truncated at 4σ; take
φ = atan2(sin, cos) / 2 **after** smoothing (so the ±90° wrap is not blurred);
peaks are local maxima of the smoothed quality in a (2d + 1)² window (d = 20 at
224 px) strictly above the threshold, strongest first, none on a map where every
pixel is its window's maximum (a constant map); each peak becomes a rectangle
centred on the peak pixel's centre, its opening = max(width, 0) × W. Every
parameter is a field of :class:`DecodeConfig`; :data:`PRESETS` names the
canonical one and ``grconvnet``, which reproduces the public GR-ConvNet decoding
(angle smoothed after atan2, border exclusion, skimage's plateau rule).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Optional

import cv2
import numpy as np

from ..errors import ArgumentError


@dataclass(frozen=True)
class DecodeConfig:
    """Every parameter of the decoding, in pixels at ``reference_size``.

    Attributes
    ----------
    quality_sigma, angle_sigma, width_sigma : float
        Gaussian σ (pixels at ``reference_size``) for the quality map, the
        cos 2φ / sin 2φ maps and the width map. 0 disables smoothing.
    truncate : float
        Kernel radius in σ: radius = ``int(truncate * σ + 0.5)`` pixels.
    min_distance : int
        ``d``: peaks are maxima of a (2d + 1)² window and no two peaks are
        closer than ``d`` pixels (Chebyshev; exactly ``d`` apart is allowed)
        — at ``reference_size``. 20, as GR-ConvNet's and GG-CNN's
        ``peak_local_max(min_distance=20)``.
    threshold : float
        Smoothed quality a peak must exceed (strictly ``>``, as skimage's
        ``threshold_abs``).
    jaw_ratio : float
        Jaw = opening × ``jaw_ratio``.
    width_scale : float or None
        ``W``: width map value 1 = opening of ``W`` pixels at the map size;
        None means ``S / 2`` for ``S × S`` maps.
    reference_size : int
        Map size the pixel parameters are given for. For maps of size ``S``
        σ scales by ``S / reference_size`` and ``d`` becomes
        ``max(1, round(min_distance * S / reference_size))``.
    angle_smoothing : {"vectors", "angle"}
        ``"vectors"`` (canonical): smooth cos 2φ and sin 2φ, then take the
        angle. ``"angle"`` (GR-ConvNet): take φ = atan2(sin, cos) / 2 per
        pixel, then smooth φ, which blurs across the ±90° wrap.
    exclude_border : bool
        No peak within ``d`` pixels of the map border (skimage's
        ``peak_local_max`` default, so GR-ConvNet's).
    plateau : {"centre", "skimage"}
        ``"centre"`` (canonical): each 8-connected plateau of window maxima
        gives one candidate, its pixel nearest the plateau's centroid.
        ``"skimage"``: every plateau pixel is a candidate and the spacing rule
        alone thins them (row-major first, so a plateau's first pixel and any
        of its pixels ``d`` or more away from every kept one).
    """

    quality_sigma: float = 2.0
    angle_sigma: float = 2.0
    width_sigma: float = 1.0
    truncate: float = 4.0
    min_distance: int = 20
    threshold: float = 0.2
    jaw_ratio: float = 0.5
    width_scale: Optional[float] = None
    reference_size: int = 224
    angle_smoothing: str = "vectors"
    exclude_border: bool = False
    plateau: str = "centre"

    def __post_init__(self):
        for name in ("quality_sigma", "angle_sigma", "width_sigma", "truncate"):
            if not getattr(self, name) >= 0:
                raise ArgumentError(f"DecodeConfig.{name} must be >= 0, got {getattr(self, name)}")
        if int(self.min_distance) != self.min_distance or self.min_distance < 0:
            raise ArgumentError(
                f"DecodeConfig.min_distance must be an integer >= 0, got {self.min_distance}"
            )
        if self.width_scale is not None and not self.width_scale > 0:
            raise ArgumentError(
                f"DecodeConfig.width_scale must be positive, got {self.width_scale}"
            )
        if not self.reference_size > 0 or not self.jaw_ratio > 0:
            raise ArgumentError("DecodeConfig.reference_size and jaw_ratio must be positive")
        if self.angle_smoothing not in ("vectors", "angle"):
            raise ArgumentError(
                f"DecodeConfig.angle_smoothing must be 'vectors' or 'angle', got {self.angle_smoothing!r}"
            )
        if self.plateau not in ("centre", "skimage"):
            raise ArgumentError(
                f"DecodeConfig.plateau must be 'centre' or 'skimage', got {self.plateau!r}"
            )
        if not isinstance(self.exclude_border, bool):
            raise ArgumentError(
                f"DecodeConfig.exclude_border must be True or False, got {self.exclude_border!r}"
            )

    @property
    def preset(self) -> str:
        """Name of the preset this config is, ``width_scale`` aside; ``"custom"`` if none."""
        for name, config in PRESETS.items():
            if replace(config, width_scale=self.width_scale) == self:
                return name
        return "custom"

    def to_dict(self) -> dict:
        """The preset name and every field as a JSON-ready dict (recorded in every score output)."""
        return {"preset": self.preset, **asdict(self)}

    @classmethod
    def from_dict(cls, values: dict) -> "DecodeConfig":
        """Inverse of :meth:`to_dict` (the ``preset`` key is ignored: the fields say it all)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names - {"preset"})
        if unknown:
            raise ArgumentError(f"unknown DecodeConfig field {unknown[0]!r}")
        return cls(**{k: v for k, v in values.items() if k in names})

    def with_width_scale(self, width_scale: float) -> "DecodeConfig":
        """A copy with ``width_scale`` set (e.g. to a build's)."""
        return replace(self, width_scale=float(width_scale))

    def sigma_at(self, sigma: float, size: int) -> float:
        """σ in pixels for ``size`` × ``size`` maps."""
        return float(sigma) * size / self.reference_size

    def min_distance_at(self, size: int) -> int:
        """Peak distance ``d`` in pixels for ``size`` × ``size`` maps (at least 1)."""
        return max(1, int(round(self.min_distance * size / self.reference_size)))

    def width_scale_at(self, size: int) -> float:
        """``W`` in pixels for ``size`` × ``size`` maps."""
        return float(self.width_scale) if self.width_scale is not None else size / 2.0


DEFAULT_DECODE = DecodeConfig()

#: Named decodings: ``canonical`` (the benchmark's, :data:`DEFAULT_DECODE`) and ``grconvnet``
#: (the public GR-ConvNet code's ``post_process_output`` + ``detect_grasps``). Neither fixes
#: ``width_scale``: it belongs to the maps (how they were trained), not to the decoding.
PRESETS = {
    "canonical": DEFAULT_DECODE,
    "grconvnet": DecodeConfig(angle_smoothing="angle", exclude_border=True, plateau="skimage"),
}


def decode_preset(name: str) -> DecodeConfig:
    """The :data:`PRESETS` entry called ``name`` (an ``ArgumentError`` naming the choices otherwise).

    Examples
    --------
    >>> decode_preset('grconvnet').angle_smoothing
    'angle'
    >>> decode_preset('canonical') is DEFAULT_DECODE
    True
    """
    if name not in PRESETS:
        raise ArgumentError(f"unknown decode preset {name!r} (choose from {', '.join(PRESETS)})")
    return PRESETS[name]


def _kernel(sigma: float, truncate: float) -> np.ndarray:
    """Normalised 1-D Gaussian kernel ``(2r + 1,)`` float64, ``r = int(truncate * sigma + 0.5)``."""
    radius = int(truncate * sigma + 0.5)
    return cv2.getGaussianKernel(2 * radius + 1, sigma, cv2.CV_64F).reshape(-1)


def gaussian(image: np.ndarray, sigma: float, truncate: float) -> np.ndarray:
    """Gaussian smoothing with edge replication, ``(H, W)`` float64 in and out.

    The kernel radius is ``int(truncate * sigma + 0.5)`` (as scipy / skimage);
    ``sigma == 0`` returns a copy.

    Examples
    --------
    >>> image = np.zeros((5, 5)); image[2, 2] = 1.0
    >>> smooth = gaussian(image, 1.0, 4.0)
    >>> round(float(smooth.sum()), 6), round(float(smooth[2, 2]), 4)
    (0.981821, 0.1592)
    >>> np.array_equal(gaussian(image, 0, 4.0), image)
    True
    """
    image = np.asarray(image, dtype=np.float64)
    if sigma <= 0:
        return image.copy()
    kernel = _kernel(sigma, truncate)
    return cv2.sepFilter2D(image, cv2.CV_64F, kernel, kernel, borderType=cv2.BORDER_REPLICATE)


def gaussian_at(
    image: np.ndarray, sigma: float, truncate: float, rows: np.ndarray, columns: np.ndarray
) -> np.ndarray:
    """:func:`gaussian` evaluated only at the pixels ``(rows, columns)``: ``(P,)`` float64.

    The maps other than quality are needed at the peaks only, so only those
    few windows are weighted instead of filtering the whole map.

    Examples
    --------
    >>> image = np.arange(49.0).reshape(7, 7)
    >>> at = gaussian_at(image, 1.0, 4.0, np.array([3, 0]), np.array([3, 6]))
    >>> np.allclose(at, gaussian(image, 1.0, 4.0)[[3, 0], [3, 6]])
    True
    """
    image = np.asarray(image)
    if sigma <= 0:
        return image[rows, columns].astype(np.float64)
    kernel = _kernel(sigma, truncate)
    offsets = np.arange(len(kernel)) - len(kernel) // 2
    size_r, size_c = image.shape
    # clipping the window indices to the image is edge replication
    window_rows = np.clip(rows[:, None] + offsets[None, :], 0, size_r - 1)
    window_cols = np.clip(columns[:, None] + offsets[None, :], 0, size_c - 1)
    windows = image[window_rows[:, :, None], window_cols[:, None, :]].astype(np.float64)
    return np.einsum("pij,i,j->p", windows, kernel, kernel)


def find_peaks(
    quality: np.ndarray,
    min_distance: int,
    threshold: float,
    k: int,
    *,
    exclude_border: bool = False,
    plateau: str = "centre",
) -> np.ndarray:
    """Peaks of a (smoothed) quality map, strongest first.

    A pixel is a candidate when it equals the maximum of its ``(2d + 1)²``
    window and is strictly above ``threshold``; when every pixel equals its
    window's maximum (e.g. a constant map) there is no peak at all. With
    ``exclude_border`` pixels within ``d`` of the border are no candidates.
    Adjacent candidates are exactly equal (each is in the other's window), so
    each 8-connected group of them is a plateau. ``plateau="centre"`` keeps one
    candidate per plateau, its pixel nearest the plateau's centroid (a drawn
    map's plateau is centred on the rectangle, its first pixel is not);
    ``"skimage"`` keeps them all. Candidates are then taken strongest first
    (ties: lower row, then lower column); a candidate closer than ``d``
    (Chebyshev) to an accepted peak is dropped. With ``exclude_border=True,
    plateau="skimage"`` this is ``skimage.feature.peak_local_max(quality,
    min_distance=d, threshold_abs=threshold, num_peaks=k)`` (tested against it).

    Parameters
    ----------
    quality : ndarray, (S, S) float64
    min_distance : int
        ``d`` in pixels.
    threshold : float
    k : int
    exclude_border : bool
    plateau : {"centre", "skimage"}

    Returns
    -------
    ndarray, (P, 2) int64
        ``(row, column)`` of at most ``k`` peaks.

    Examples
    --------
    >>> quality = np.zeros((9, 9)); quality[2, 2] = 0.9; quality[6, 5] = 0.5; quality[6, 6] = 0.5
    >>> find_peaks(quality, 2, 0.1, 5).tolist()
    [[2, 2], [6, 5]]
    >>> find_peaks(quality, 2, 0.6, 5).tolist()
    [[2, 2]]
    """
    none = np.zeros((0, 2), dtype=np.int64)
    if k <= 0:
        return none
    # the maximum over a square window is separable: a row pass, then a column pass
    line = np.ones((1, 2 * min_distance + 1), dtype=np.uint8)
    local_max = cv2.dilate(quality, line, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    local_max = cv2.dilate(local_max, line.T, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    window_max = quality >= local_max
    if window_max.all():
        return none
    candidate = window_max & (quality > threshold)
    if exclude_border and min_distance > 0:
        candidate[:min_distance] = candidate[-min_distance:] = False
        candidate[:, :min_distance] = candidate[:, -min_distance:] = False
    if not candidate.any():
        return none
    rows, columns = np.nonzero(candidate)  # row-major
    if plateau == "centre":
        _, labels, _, centroids = cv2.connectedComponentsWithStats(
            candidate.astype(np.uint8), connectivity=8
        )
        group: np.ndarray = labels[rows, columns]
        off_centre = (columns - centroids[group, 0]) ** 2 + (rows - centroids[group, 1]) ** 2
        # one candidate per plateau: nearest its centroid, then row-major
        order = np.lexsort((columns, rows, off_centre, group))
        first = order[np.r_[True, group[order][1:] != group[order][:-1]]]
        rows, columns = rows[first], columns[first]
    elif plateau != "skimage":
        raise ArgumentError(f"plateau must be 'centre' or 'skimage', got {plateau!r}")
    order = np.lexsort((columns, rows, -quality[rows, columns]))
    rows, columns = rows[order], columns[order]
    peaks: list[tuple[np.intp, np.intp]] = []
    alive = np.ones(len(rows), dtype=bool)
    while len(peaks) < k and alive.any():
        best = int(np.argmax(alive))
        peaks.append((rows[best], columns[best]))
        alive[best] = False
        alive &= (
            np.maximum(np.abs(rows - rows[best]), np.abs(columns - columns[best])) >= min_distance
        )
    return np.asarray(peaks, dtype=np.int64).reshape(-1, 2)


def decode_grasps(
    quality, cos, sin, width, k: int = 1, config: DecodeConfig = DEFAULT_DECODE
) -> np.ndarray:
    """Decode up to ``k`` grasp rectangles from one image's predicted maps.

    Parameters
    ----------
    quality, cos, sin, width : array_like, (S, S) float
        Predicted grasp quality, cos 2φ, sin 2φ (φ counter-clockwise) and
        width (opening / W) maps.
    k : int
        At most this many grasps.
    config : DecodeConfig
        E.g. :data:`DEFAULT_DECODE` or ``decode_preset("grconvnet")``, with the
        ``width_scale`` the width map was trained with.

    Returns
    -------
    ndarray, (P, 5) float64, P <= k
        Rows ``x, y, theta_deg, opening, jaw`` in pixels at size ``S``,
        Jacquard convention (theta clockwise, in [-90, 90]); strongest first.

    Examples
    --------
    >>> from jacquard_cl_gen.grasp.maps import draw_maps
    >>> maps = draw_maps([[16.5, 16.5, 30, 12, 6]], 32)
    >>> decode_grasps(*maps, k=1).round(2).tolist()
    [[16.5, 16.5, 30.0, 12.0, 6.0]]
    """
    maps = [np.asarray(m) for m in (quality, cos, sin, width)]
    shape = maps[0].shape
    if len(shape) != 2 or shape[0] != shape[1] or any(m.shape != shape for m in maps):
        raise ArgumentError(f"maps must be four (S, S) arrays, got {[m.shape for m in maps]}")
    size = shape[0]
    quality_s = gaussian(maps[0], config.sigma_at(config.quality_sigma, size), config.truncate)
    peaks = find_peaks(
        quality_s,
        config.min_distance_at(size),
        config.threshold,
        int(k),
        exclude_border=config.exclude_border,
        plateau=config.plateau,
    )
    if len(peaks) == 0:
        return np.zeros((0, 5), dtype=np.float64)
    rows, columns = peaks[:, 0], peaks[:, 1]
    angle_sigma = config.sigma_at(config.angle_sigma, size)
    if config.angle_smoothing == "vectors":
        cos_s = gaussian_at(maps[1], angle_sigma, config.truncate, rows, columns)
        sin_s = gaussian_at(maps[2], angle_sigma, config.truncate, rows, columns)
        phi = np.arctan2(sin_s, cos_s) / 2.0
    else:
        # GR-ConvNet: the angle of every pixel first, then smoothed (blurs across ±90°)
        phi_map = np.arctan2(maps[2].astype(np.float64), maps[1].astype(np.float64)) / 2.0
        phi = gaussian_at(phi_map, angle_sigma, config.truncate, rows, columns)
    width_s = gaussian_at(
        maps[3], config.sigma_at(config.width_sigma, size), config.truncate, rows, columns
    )
    # a linear width head can go negative; a negative opening is no grasp, not its mirror image
    opening = np.maximum(width_s, 0.0) * config.width_scale_at(size)
    return np.column_stack(
        [columns + 0.5, rows + 0.5, -np.rad2deg(phi), opening, opening * config.jaw_ratio]
    ).astype(np.float64)


def decode_batch(
    quality, cos, sin, width, k: int = 1, config: DecodeConfig = DEFAULT_DECODE
) -> list:
    """:func:`decode_grasps` for every image of ``(N, S, S)`` map batches: list of ``(P_n, 5)`` arrays.

    Examples
    --------
    >>> from jacquard_cl_gen.grasp.maps import draw_map_batch
    >>> batch = draw_map_batch([[[16.5, 16.5, 30, 12, 6]], np.zeros((0, 5))], 32)
    >>> [rows.shape for rows in decode_batch(*batch.transpose(1, 0, 2, 3), k=1)]
    [(1, 5), (0, 5)]
    """
    quality, cos, sin, width = (np.asarray(m) for m in (quality, cos, sin, width))
    if quality.ndim != 3:
        raise ArgumentError(f"map batches must be (N, S, S), got {quality.shape}")
    return [
        decode_grasps(quality[n], cos[n], sin[n], width[n], k=k, config=config)
        for n in range(len(quality))
    ]

"""Which predicted grasps of an image are *different* grasps, as the decoder separates its peaks.

10-GA counts ten different successful grasps per image (``docs/metrics.md``). The
decoder never yields two peaks closer than its peak distance ``d``; a predicted
row within :func:`grasp_separation` of an earlier kept row of its image is a
repeat of it, and :mod:`~jacquard_cl_gen.grasp.metric` scores it as an attempted,
failed grasp, whether the rows were decoded from maps or read from a file.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .rectangles import X, Y, as_rows

#: Two grasps of one image are different when their centres are at least this fraction of the
#: canonical decoder's peak distance ``d`` apart (Chebyshev). The decoder never yields two peaks
#: closer than ``d`` at the size it decodes at; its ``d`` is rounded to whole pixels, so grasps
#: decoded at another network size and scaled to the build's pixels (as ``jcl-gen predict`` writes
#: them) can land closer than the build's ``d`` (at 128 px, d = 11: 19.25 px apart at 224, whose d
#: is 20), never closer than half of it for any image size 8..1024 and network size 4..1024.
SEPARATION_FRACTION = 0.5


def grasp_separation(image_size: int) -> float:
    """Distance (pixels, Chebyshev) two grasp centres of one image need to be different grasps.

    :data:`SEPARATION_FRACTION` of the canonical decoder's peak distance at ``image_size``
    (:meth:`~jacquard_cl_gen.grasp.decode.DecodeConfig.min_distance_at` of
    :data:`~jacquard_cl_gen.grasp.decode.DEFAULT_DECODE`): 10 px at 224, 3 px at 64.

    Examples
    --------
    >>> grasp_separation(224), grasp_separation(64), grasp_separation(1024)
    (10.0, 3.0, 45.5)
    """
    from .decode import DEFAULT_DECODE

    return SEPARATION_FRACTION * DEFAULT_DECODE.min_distance_at(int(image_size))


def different_grasps(predictions: Sequence, image_size: int = 224, k: Optional[int] = None) -> list:
    """Which predicted rows are different grasps, as the decoder separates its peaks.

    Rows are taken in order (strongest first); a row is different when its centre is
    at least :func:`grasp_separation` (Chebyshev: ``max(|dx|, |dy|)``) from the centre
    of every earlier *different* row of its image, the rule by which the decoder drops
    a peak near an accepted one. The first row of an image always is. A repeated or
    near-identical row is not: 10-GA counts it as an attempted, failed grasp. Rows with
    a non-finite centre are near nothing (they fail as :func:`valid_rectangles` anyway).
    Every row the canonical (or ``grconvnet``) decoder yields is different.

    Parameters
    ----------
    predictions : sequence of array_like, each (K_i, 5)
        Rows ``x, y, theta_deg, opening, jaw`` per image (pixels at ``image_size``).
    image_size : int
        ``S`` of the ``S x S`` images the rows are in (the build's ``image_size``).
    k : int, optional
        Only the first ``k`` rows of each image.

    Returns
    -------
    list of ndarray, each (min(K_i, k),) bool

    Examples
    --------
    At 224 px (separation 10 px): a repeat, a row 4 px away, and one 12 px away:

    >>> rows = [[50, 50, 0, 40, 20], [50, 50, 0, 40, 20], [54, 50, 0, 40, 20], [50, 62, 0, 40, 20]]
    >>> different_grasps([rows], image_size=224)
    [array([ True, False, False,  True])]
    """
    preds = [as_rows(p)[:k] for p in predictions]
    lengths = np.array([len(p) for p in preds], dtype=np.int64)
    width = int(lengths.max()) if len(preds) else 0
    # images padded to one (N, width, 2) array of centres; padding is NaN, near nothing
    centres = np.full((len(preds), width, 2), np.nan)
    centres[np.arange(width)[None, :] < lengths[:, None]] = (
        np.concatenate([p[:, [X, Y]] for p in preds]) if width else np.zeros((0, 2))
    )
    separation = grasp_separation(image_size)
    different = np.zeros((len(preds), width), dtype=bool)
    with np.errstate(invalid="ignore", over="ignore"):
        for j in range(width):  # the rows of an image one after the other, all images at once
            gap = np.abs(centres[:, :j] - centres[:, j : j + 1]).max(axis=2)
            repeat = (different[:, :j] & (gap < separation)).any(axis=1)
            different[:, j] = (j < lengths) & ~repeat
    return [different[n, :length] for n, length in enumerate(lengths)]

"""Rectification check of a stereo pair, and the conversion and size check of a pair's two images.

:func:`check_rectified` matches regions by descriptor alone (no row constraint) and looks at the vertical
offsets ``|v_left - v_right|`` of the matches: on a rectified pair they lie on the same rows. The runner uses it
to refuse raw images declared rectified; :func:`check_pair` turns a pair into grey uint8 images of equal size.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import InputError

from .config import StereoConfig
from .descriptors import RegionDescriptor
from .ellipses import ellipse_axes
from .matching import descriptor_distances, ratio_and_mutual
from .regions import as_grey_u8, detect_regions

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RectificationCheck:
    """Outcome of :func:`check_rectified`.

    Attributes:
        n_matches: descriptor matches found without the row constraint.
        median_abs_dy_px: median |v_left - v_right| of those matches, pixels (nan without matches).
        fraction_on_rows: fraction of the matches with |Δv| <= the tolerance.
        rectified: False when there are enough matches and they are clearly off the rows.
        message: one sentence saying what was found.
    """

    n_matches: int
    median_abs_dy_px: float
    fraction_on_rows: float
    rectified: bool
    message: str


def check_rectified(
    left: NDArray[np.generic],
    right: NDArray[np.generic],
    cfg: StereoConfig | None = None,
    max_median_dy_px: float = 1.5,
    min_matches: int = 15,
    warn: bool = True,
) -> RectificationCheck:
    """Test whether a stereo pair looks rectified: match regions by descriptor alone and look at |Δv|.

    Args:
        left: (H, W) left image.
        right: (H, W) right image of the same size.
        cfg: front-end parameters (detection, description, row tolerance).
        max_median_dy_px: the pair is reported unrectified if the median |Δv| exceeds this, pixels.
        min_matches: with fewer matches the check is inconclusive and reports ``rectified=True``.
        warn: log a warning when the pair is not rectified (callers that raise instead pass False).

    Returns:
        The check; a warning is logged when the pair is not rectified (and ``warn``).
    """
    cfg = cfg or StereoConfig()
    gl, gr = check_pair(left, right)
    rl, rr = detect_regions(gl, cfg.regions), detect_regions(gr, cfg.regions)
    describer = RegionDescriptor(cfg.descriptors)
    dl = describer.describe(gl, rl.center_px, rl.shape_px2)
    dr = describer.describe(gr, rr.center_px, rr.shape_px2)
    valid = rl.polarity[:, None] == rr.polarity[None, :]
    dist = descriptor_distances(dl, dr)
    minor_r = ellipse_axes(rr.shape_px2)[0][:, 1] if len(rr) else np.zeros((0,))
    il, ir, _, _ = ratio_and_mutual(dist, valid, rr.center_px, minor_r, 0.6, 0.8, True)
    n = int(il.size)
    if n == 0:
        return RectificationCheck(
            0, float("nan"), float("nan"), True, "no descriptor matches: check inconclusive"
        )
    ady = np.abs(rl.center_px[il, 1] - rr.center_px[ir, 1])
    med = float(np.median(ady))
    frac = float(np.mean(ady <= cfg.row_tol_px))
    if n < min_matches:
        msg = f"only {n} descriptor matches (median |dy| {med:.2f} px): check inconclusive"
        return RectificationCheck(n, med, frac, True, msg)
    ok = med <= max_median_dy_px
    msg = (
        f"{n} descriptor matches, median |dy| = {med:.2f} px, {100 * frac:.0f}% within {cfg.row_tol_px:g} px of "
        f"their row: "
        + ("the pair looks rectified" if ok else "the pair is NOT rectified (rectify it with the rig)")
    )
    if not ok and warn:
        logger.warning(msg)
    return RectificationCheck(n, med, frac, ok, msg)


def check_pair(
    left: NDArray[np.generic], right: NDArray[np.generic]
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """The two images of a stereo pair as grey uint8 (:func:`~vision_submaps.frontend.regions.as_grey_u8`).

    Raises:
        InputError: an array is not an image, or the two differ in size.
    """
    gl, gr = as_grey_u8(left, "left image"), as_grey_u8(right, "right image")
    if gl.shape != gr.shape:
        raise InputError(
            "stereo pair",
            f"left image is {gl.shape[1]}x{gl.shape[0]} but right image is {gr.shape[1]}x{gr.shape[0]} "
            "(a rectified pair has equal sizes)",
        )
    return gl, gr

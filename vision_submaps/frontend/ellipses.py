"""Ellipse geometry of region landmarks: semi-axes and angle, matrices from axes, overlap (IoU) by sampling.

Ellipse convention (shared with :class:`vision_submaps.core.types.StereoLandmarks`): the shape matrix is
``Σ = 4 C`` with ``C`` the pixel covariance of the region, so that for a filled ellipse with semi-axes
``a >= b`` the eigenvalues of ``Σ`` are ``a²`` and ``b²``; the ellipse is ``{x : (x-c)^T Σ^-1 (x-c) <= 1}``.
All arithmetic is float64 and vectorised over (N, 2, 2) stacks of matrices.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def ellipse_axes(shape_px2: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Semi-axes and major-axis angle of ellipse matrices.

    Args:
        shape_px2: (N, 2, 2) symmetric positive definite ellipse matrices Σ, pixels².

    Returns:
        ``(axes_px, angle_deg)``: (N, 2) semi-axes (major, minor) = sqrt of the eigenvalues of Σ, pixels, and
        (N,) angle of the major axis from the x axis, degrees in (-90, 90].
    """
    s = np.asarray(shape_px2, dtype=np.float64)
    a, b, c = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
    mean = 0.5 * (a + c)
    rad = np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b**2, 0.0))
    lam1 = mean + rad
    lam2 = np.maximum(mean - rad, 0.0)
    axes = np.stack([np.sqrt(lam1), np.sqrt(lam2)], axis=1)
    angle = np.degrees(0.5 * np.arctan2(2.0 * b, a - c))
    angle = np.where(angle <= -90.0, angle + 180.0, angle)
    return axes, angle


def ellipse_from_axes(
    major_px: NDArray[np.float64], minor_px: NDArray[np.float64], angle_deg: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Ellipse matrices Σ = R diag(major², minor²) R^T from semi-axes and angle; (N,) each → (N, 2, 2)."""
    th = np.radians(np.asarray(angle_deg, dtype=np.float64))
    c, s = np.cos(th), np.sin(th)
    a2, b2 = np.asarray(major_px, dtype=np.float64) ** 2, np.asarray(minor_px, dtype=np.float64) ** 2
    out = np.empty((th.shape[0], 2, 2))
    out[:, 0, 0] = c * c * a2 + s * s * b2
    out[:, 1, 1] = s * s * a2 + c * c * b2
    out[:, 0, 1] = out[:, 1, 0] = c * s * (a2 - b2)
    return out


def unit_disk_samples(n: int) -> NDArray[np.float64]:
    """(n, 2) deterministic, nearly uniform points in the unit disk (Vogel's sunflower spiral)."""
    k = np.arange(n, dtype=np.float64) + 0.5
    r = np.sqrt(k / n)
    th = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def chol2(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factors of (N, 2, 2) SPD matrices, closed form."""
    l11 = np.sqrt(np.maximum(s[:, 0, 0], 1e-300))
    l21 = s[:, 1, 0] / l11
    l22 = np.sqrt(np.maximum(s[:, 1, 1] - l21**2, 1e-300))
    out = np.zeros_like(s)
    out[:, 0, 0], out[:, 1, 0], out[:, 1, 1] = l11, l21, l22
    return out


def inv2(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverses of (N, 2, 2) matrices, closed form."""
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
    out = np.empty_like(s)
    out[:, 0, 0], out[:, 1, 1] = s[:, 1, 1] / det, s[:, 0, 0] / det
    out[:, 0, 1], out[:, 1, 0] = -s[:, 0, 1] / det, -s[:, 1, 0] / det
    return out


def ellipse_iou(
    center_a: NDArray[np.float64],
    shape_a: NDArray[np.float64],
    center_b: NDArray[np.float64],
    shape_b: NDArray[np.float64],
    n_samples: int = 256,
) -> NDArray[np.float64]:
    """Intersection over union of pairs of ellipses, by deterministic sampling of both ellipses.

    The intersection area is estimated twice (fraction of A's samples inside B times |A|, and vice versa) and
    the two estimates averaged; with 256 samples the absolute error of the IoU is about 0.01.

    Args:
        center_a: (M, 2) centres of the first ellipses, pixels.
        shape_a: (M, 2, 2) their matrices Σ, pixels².
        center_b: (M, 2) centres of the second ellipses (paired with the first), pixels.
        shape_b: (M, 2, 2) their matrices Σ, pixels².
        n_samples: samples per ellipse.

    Returns:
        (M,) float64 IoU in [0, 1]; the overlap error of Mikolajczyk et al. is ``1 - IoU``.
    """
    ca, cb = np.asarray(center_a, np.float64), np.asarray(center_b, np.float64)
    sa, sb = np.asarray(shape_a, np.float64), np.asarray(shape_b, np.float64)
    if ca.shape[0] == 0:
        return np.zeros((0,))
    u = unit_disk_samples(n_samples)
    # A sample of ellipse 1 is p = c1 + L1 u (L1: Cholesky factor of Σ1); with e = c1 - c2 and S = Σ2⁻¹ its
    # quadratic form in ellipse 2 is q(u) = uᵀ(L1ᵀ S L1)u + 2 (L1ᵀ S e)ᵀu + eᵀ S e: six coefficients per pair
    # against six fixed functions of the samples, one matrix product for all pairs and samples.
    basis = np.stack([u[:, 0] ** 2, 2.0 * u[:, 0] * u[:, 1], u[:, 1] ** 2, 2.0 * u[:, 0], 2.0 * u[:, 1]])
    basis = np.vstack([basis, np.ones((1, u.shape[0]))])

    def frac_inside(
        c1: NDArray[np.float64], s1: NDArray[np.float64], c2: NDArray[np.float64], s2: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        l1 = chol2(s1)
        a, b, d = l1[:, 0, 0], l1[:, 1, 0], l1[:, 1, 1]  # L1 = [[a, 0], [b, d]]
        inv = inv2(s2)
        s00, s01, s11 = inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 1]
        e0, e1 = c1[:, 0] - c2[:, 0], c1[:, 1] - c2[:, 1]
        se0, se1 = s00 * e0 + s01 * e1, s01 * e0 + s11 * e1  # S e
        coef = np.empty((c1.shape[0], 6))
        # L1ᵀ S L1 (symmetric: three entries) and L1ᵀ S e.
        coef[:, 0] = a * a * s00 + 2.0 * a * b * s01 + b * b * s11
        coef[:, 1] = a * d * s01 + b * d * s11
        coef[:, 2] = d * d * s11
        coef[:, 3] = a * se0 + b * se1
        coef[:, 4] = d * se1
        coef[:, 5] = e0 * se0 + e1 * se1
        return np.asarray(np.count_nonzero(coef @ basis <= 1.0, axis=1) / u.shape[0], dtype=np.float64)

    area_a = np.pi * np.sqrt(np.maximum(sa[:, 0, 0] * sa[:, 1, 1] - sa[:, 0, 1] * sa[:, 1, 0], 0.0))
    area_b = np.pi * np.sqrt(np.maximum(sb[:, 0, 0] * sb[:, 1, 1] - sb[:, 0, 1] * sb[:, 1, 0], 0.0))
    inter = 0.5 * (frac_inside(ca, sa, cb, sb) * area_a + frac_inside(cb, sb, ca, sa) * area_b)
    inter = np.minimum(inter, np.minimum(area_a, area_b))
    union = area_a + area_b - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-300), 0.0)

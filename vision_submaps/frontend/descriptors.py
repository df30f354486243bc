"""RootSIFT descriptors of affine-normalised elliptical regions (the only module that uses torch/kornia, imported
when a descriptor is first built, so that commands which describe nothing start without them).

Each ellipse ``Σ`` becomes a local affine frame (LAF) ``[A | c]`` with ``A A^T = s² Σ``: ``A`` maps the unit
square of a patch onto the measurement region, ``s`` times the detected ellipse (the region alone is too
uniform to describe: an extremal region is by construction flat inside, its boundary and surround carry the
information). Patches are resampled from a Gaussian pyramid (``cv2.pyrDown``), all of them in one ``cv2.remap``
call over an atlas of the pyramid levels, with the level choice of ``kornia.feature.extract_patches_from_pyramid``
(:func:`affine_patches`), optionally rotated to their dominant gradient orientation (``kornia.feature.LAFOrienter``), and described by
the SIFT histograms of ``kornia.feature.SIFTDescriptor`` with RootSIFT normalisation (L1-normalise, element-wise
square root, so that the descriptors have unit L2 norm and Euclidean distance approximates the Hellinger
kernel). :class:`SiftHistograms` computes kornia's descriptor with its spatial pooling as one matrix product
(equal to kornia's output to float32 rounding, 2.5x faster on 32x32 patches).

Numpy in, numpy out: the torch tensors never leave this module. Work runs under ``torch.inference_mode()``
on the configured device, and ``num_threads`` (when > 0) is applied with ``torch.set_num_threads``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError, InputError, VisionSubmapsError

if TYPE_CHECKING:
    import torch

logger = logging.getLogger(__name__)

DESCRIPTOR_DIM = 128
_KEEP_HIST_FLOATS = 1 << 22  # largest SIFT histogram buffer kept between calls (16 MB, 512 32x32 patches)


@dataclass(frozen=True)
class DescriptorConfig:
    """Parameters of the region descriptor."""

    measurement_scale: float = 3.0  # measurement region radius in units of the detected ellipse
    patch_size: int = 32  # side of the affine-normalised patch, pixels
    upright: bool = (
        True  # True: keep the image's vertical (rectified stereo, ground robots); False: rotate to
    )
    # the dominant gradient orientation (rotation invariance, at some loss of distinctiveness)
    device: str = "cpu"  # torch device the patches are sampled and described on
    num_threads: int = 1  # torch intra-op threads (process-wide); 0 leaves torch's setting alone. One thread:
    # the front end detects the right image on the other core, and torch threads spin badly under contention
    batch_size: int = 2048  # regions described per batch (bounds memory)

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset({"num_threads", "batch_size"})

    def __post_init__(self) -> None:
        if self.measurement_scale <= 0.0:
            raise ConfigError(f"DescriptorConfig.measurement_scale must be > 0, got {self.measurement_scale}")
        if self.patch_size < 8:
            raise ConfigError(f"DescriptorConfig.patch_size must be >= 8, got {self.patch_size}")
        if self.num_threads < 0 or self.batch_size < 1:
            raise ConfigError("DescriptorConfig: num_threads must be >= 0 and batch_size >= 1")


def pyramid_atlas(image: NDArray[np.uint8], min_side_px: int) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """Gaussian pyramid of ``image`` (``cv2.pyrDown``) stacked into one image, for single-call resampling.

    Level ``L`` holds the image blurred and subsampled ``L`` times; a level-0 pixel position ``x`` is at
    ``x / 2^L`` in level ``L`` (``cv2.pyrDown`` keeps the even pixels). Levels are built while their shorter
    side stays at least ``min_side_px``. Level ``L`` occupies rows ``offset[L] .. offset[L] + h_L - 1`` and
    columns ``0 .. w_L - 1`` of the atlas.

    Args:
        image: (H, W) uint8 grey image.
        min_side_px: smallest shorter side of a level, pixels.

    Returns:
        ``(atlas, levels)``: (H_atlas, W) uint8 atlas, and (L, 3) int64 rows ``(row offset, w_L, h_L)``.
    """
    levels = [image]
    while min(levels[-1].shape) // 2 >= max(min_side_px, 3):
        levels.append(cv2.pyrDown(levels[-1]))
    h, w = image.shape
    atlas = np.zeros((sum(lv.shape[0] for lv in levels), w), dtype=np.uint8)
    info = np.zeros((len(levels), 3), dtype=np.int64)
    row = 0
    for k, lv in enumerate(levels):
        atlas[row : row + lv.shape[0], : lv.shape[1]] = lv
        info[k] = (row, lv.shape[1], lv.shape[0])
        row += lv.shape[0]
    return atlas, info


def affine_patches(image: NDArray[np.uint8], laf: NDArray[np.float64], patch_size: int) -> NDArray[np.uint8]:
    """Affine-normalised square patches of local affine frames, resampled by one ``cv2.remap`` call.

    Cell ``(i, j)`` of a ``P x P`` patch samples the image at ``c + A (u_j, u_i)`` with
    ``u_k = (2 k + 1) / P - 1`` (the convention of ``kornia.feature.extract_patches_from_pyramid``), so the cells
    tile the square ``c + A [-1, 1]²``. To limit aliasing, a frame of scale ``s = sqrt|det A|`` is read from
    pyramid level ``floor(log2(2 s / P))`` (cell spacing 1–2 level pixels), clamped to the levels that exist;
    cells outside the image read the nearest border pixel of their level (bilinear interpolation).

    Args:
        image: (H, W) uint8 grey image.
        laf: (N, 2, 3) local affine frames ``[A | c]``, pixels.
        patch_size: side ``P`` of the patches, pixels.

    Returns:
        (N, P, P) uint8 patches.
    """
    n, ps = laf.shape[0], patch_size
    if n == 0:
        return np.zeros((0, ps, ps), dtype=np.uint8)
    atlas, levels = pyramid_atlas(image, ps)
    scale = np.sqrt(np.abs(laf[:, 0, 0] * laf[:, 1, 1] - laf[:, 0, 1] * laf[:, 1, 0]))
    with np.errstate(divide="ignore"):
        lev = np.floor(np.log2(np.maximum(2.0 * scale / ps, 1e-12)))
    lev = np.clip(lev, 0, levels.shape[0] - 1).astype(np.int64)
    u = (2.0 * np.arange(ps, dtype=np.float64) + 1.0) / ps - 1.0
    # Level-0 positions of every cell: (N, P, P) for x and y (rows along the frame's second axis).
    x = (
        laf[:, 0, 2, None, None]
        + laf[:, 0, 0, None, None] * u[None, None, :]
        + laf[:, 0, 1, None, None] * u[None, :, None]
    )
    y = (
        laf[:, 1, 2, None, None]
        + laf[:, 1, 0, None, None] * u[None, None, :]
        + laf[:, 1, 1, None, None] * u[None, :, None]
    )
    inv = (0.5 ** lev.astype(np.float64))[:, None, None]
    w_l = (levels[lev, 1] - 1).astype(np.float64)[:, None, None]
    h_l = (levels[lev, 2] - 1).astype(np.float64)[:, None, None]
    # Clamped to the level (in place: np.clip is several times slower on these shapes).
    map_x = np.multiply(x, inv, out=x)
    np.minimum(np.maximum(map_x, 0.0, out=map_x), w_l, out=map_x)
    map_y = np.multiply(y, inv, out=y)
    np.minimum(np.maximum(map_y, 0.0, out=map_y), h_l, out=map_y)
    map_y += levels[lev, 0].astype(np.float64)[:, None, None]
    map_x = map_x.reshape(n * ps, ps).astype(np.float32)
    map_y = map_y.reshape(n * ps, ps).astype(np.float32)
    # cv2.remap maps have fewer than 2^15 rows: one call per chunk of patches.
    rows = (32767 // ps) * ps
    patches = np.empty((n * ps, ps), dtype=np.uint8)
    for r0 in range(0, n * ps, rows):
        r1 = min(n * ps, r0 + rows)
        patches[r0:r1] = cv2.remap(
            atlas, map_x[r0:r1], map_y[r0:r1], interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    return patches.reshape(n, ps, ps)


class SiftHistograms:
    """RootSIFT of square patches: ``kornia.feature.SIFTDescriptor(patch_size, rootsift=True)`` computed faster.

    The same steps as kornia's module, on the same parameters (Gaussian window, pooling kernel, stride and
    padding are read from a ``SIFTDescriptor`` instance): central-difference gradients with replicated
    borders, magnitude ``sqrt(gx² + gy² + 1e-10)`` (0 where the gradient is 0) times the Gaussian window,
    orientation ``atan2(gy, gx + 1e-10) + 2π`` split linearly between its two nearest of 8 angle bins, spatial
    pooling into 4x4 cells, L2-normalisation, clipping at 0.2, L2-normalisation, RootSIFT. kornia pools each
    angle bin by its own strided convolution over 8 masked copies of the magnitudes; here the two weights of
    every pixel are written into an (B, 8, P²) histogram and the pooling (linear) is one product with its
    (P², 16) matrix. Output layout: kornia's, angle-major (index ``16·angle + 4·row + col``).

    Args:
        patch_size: side ``P`` of the patches, pixels.
        device: torch device of the computation.
    """

    def __init__(self, patch_size: int, device: torch.device) -> None:
        import torch
        import torch.nn.functional as F
        from kornia.feature import SIFTDescriptor

        ref = SIFTDescriptor(patch_size=patch_size, rootsift=True)
        self.patch_size = patch_size
        self.n_angles = int(ref.num_ang_bins)
        if self.n_angles & (self.n_angles - 1):  # the orientation binning below uses a bit mask
            raise VisionSubmapsError(
                f"SIFTDescriptor has {self.n_angles} orientation bins; a power of two is needed"
            )
        self.n_cells = int(ref.num_spatial_bins) ** 2
        self.eps = float(ref.eps)
        self.clip = float(ref.clipval)
        self.window = ref.gk.detach().reshape(patch_size, patch_size).to(device, torch.float32)
        # The pooling convolution applied to every unit impulse gives its (P², cells) matrix exactly.
        with torch.inference_mode():
            eye = torch.eye(patch_size * patch_size, dtype=torch.float32).reshape(
                -1, 1, patch_size, patch_size
            )
            pooled = F.conv2d(eye, ref.pk.weight.detach(), None, ref.pk.stride, ref.pk.padding)
        if pooled.shape[1:] != (1, int(ref.num_spatial_bins), int(ref.num_spatial_bins)):
            raise ConfigError(f"patch size {patch_size} does not give a 4x4 SIFT grid")
        self.pooling = pooled.reshape(patch_size * patch_size, self.n_cells).contiguous().to(device)
        self.device = device
        # Histogram buffers, one per calling thread (the front end describes both images at once): reusing
        # the memory avoids page faults on every call.
        self._local = threading.local()

    def __call__(self, patches: NDArray[np.uint8]) -> torch.Tensor:
        """(B, P, P) uint8 patches → (B, 128) float32 RootSIFT descriptors (call under ``torch.inference_mode``)."""
        import torch
        import torch.nn.functional as F

        b, ps, na = patches.shape[0], self.patch_size, self.n_angles
        x = torch.from_numpy(patches).to(self.device, torch.float32).div_(255.0)
        p = F.pad(x[:, None], (1, 1, 1, 1), "replicate")[:, 0]
        gx = (p[:, 1:-1, 2:] - p[:, 1:-1, :-2]) / 2.0
        gy = (p[:, 2:, 1:-1] - p[:, :-2, 1:-1]) / 2.0
        sq = gx * gx + gy * gy
        nonzero = sq > 0
        mag = torch.where(nonzero, torch.sqrt(sq + self.eps), 0.0) * self.window
        ori = torch.where(nonzero, torch.atan2(gy, gx + self.eps) + 2.0 * math.pi, 2.0 * math.pi)
        o_big = float(na) * ori / (2.0 * math.pi)
        bin0_f = torch.floor(o_big)
        frac = o_big - bin0_f
        # Bins modulo na of the non-negative integers bin0_f: a bit mask (na is kornia's 8, a power of two;
        # cheaper than torch.remainder).
        bin0 = bin0_f.to(torch.int64).bitwise_and_(na - 1)
        bin1 = (bin0 + 1).bitwise_and_(na - 1)
        size = b * na * ps * ps
        buf = getattr(self._local, "hist", None)
        if buf is None or buf.numel() < size:
            buf = torch.empty(size, dtype=torch.float32, device=self.device)
            if size <= _KEEP_HIST_FLOATS:
                self._local.hist = buf
        hist = buf[:size].view(b, na, ps * ps).zero_()
        # A pixel's two weights go to two different bins: plain writes, as kornia's masked sums.
        hist.scatter_(1, bin0.reshape(b, 1, -1), ((1.0 - frac) * mag).reshape(b, 1, -1))
        hist.scatter_(1, bin1.reshape(b, 1, -1), (frac * mag).reshape(b, 1, -1))
        desc = (hist.reshape(b * na, ps * ps) @ self.pooling).reshape(b, na * self.n_cells)
        desc = F.normalize(desc, dim=1).clamp_(0.0, self.clip)
        desc = F.normalize(desc, dim=1)
        return torch.sqrt(F.normalize(desc, p=1, eps=1e-12) + self.eps)


class RegionDescriptor:
    """Reusable RootSIFT describer: builds the kornia modules once, then :meth:`describe` per image.

    Args:
        cfg: descriptor parameters.
    """

    def __init__(self, cfg: DescriptorConfig | None = None) -> None:
        import torch
        from kornia.feature import LAFOrienter

        self.cfg = cfg or DescriptorConfig()
        try:
            self.device = torch.device(self.cfg.device)
        except (RuntimeError, TypeError) as exc:
            raise ConfigError(
                f"DescriptorConfig.device {self.cfg.device!r} is not a torch device: {exc}"
            ) from exc
        if self.cfg.num_threads > 0:
            torch.set_num_threads(self.cfg.num_threads)
        ps = self.cfg.patch_size
        self._sift = SiftHistograms(ps, self.device)
        self._orienter = None if self.cfg.upright else LAFOrienter(patch_size=ps).to(self.device).eval()

    def lafs(self, center_px: NDArray[np.float64], shape_px2: NDArray[np.float64]) -> NDArray[np.float64]:
        """Upright LAFs ``[A | c]`` of the measurement regions, (N, 2, 3) float64, pixels.

        ``A`` is the lower Cholesky factor of ``s² Σ`` (``s`` = ``measurement_scale``), the upright frame of
        ``kornia.feature.ellipse_to_laf``: its second column is vertical, so the patch's "up" is the image's.
        """
        s2 = (self.cfg.measurement_scale**2) * np.asarray(shape_px2, dtype=np.float64)
        l11 = np.sqrt(np.maximum(s2[:, 0, 0], 1e-12))
        l21 = s2[:, 1, 0] / l11
        l22 = np.sqrt(np.maximum(s2[:, 1, 1] - l21**2, 1e-12))
        laf = np.zeros((s2.shape[0], 2, 3))
        laf[:, 0, 0], laf[:, 1, 0], laf[:, 1, 1] = l11, l21, l22
        laf[:, :, 2] = center_px
        return laf

    def describe(
        self,
        image: NDArray[np.uint8],
        center_px: NDArray[np.float64],
        shape_px2: NDArray[np.float64],
        *,
        timings_ms: dict[str, float] | None = None,
    ) -> NDArray[np.float32]:
        """RootSIFT descriptors of the affine-normalised regions of one image.

        Args:
            image: (H, W) uint8 grey image.
            center_px: (N, 2) ellipse centres (x, y), pixels.
            shape_px2: (N, 2, 2) ellipse matrices Σ, pixels² (convention of :mod:`vision_submaps.frontend.regions`).
            timings_ms: when given, the CPU time of the calling thread is added to it, ms: ``patches``
                (frames, orientation, resampling) and ``sift`` (histograms).

        Returns:
            (N, 128) float32 descriptors with unit L2 norm (a zero row where the patch is constant).

        Raises:
            InputError: the image is not a 2-D uint8 array or the region arrays have mismatched shapes.
        """
        import torch

        img = np.asarray(image)
        if img.ndim != 2 or img.dtype != np.uint8:
            raise InputError(
                "image", f"descriptors need a (H, W) uint8 grey image, got {img.shape} {img.dtype}"
            )
        center = np.asarray(center_px, dtype=np.float64).reshape(-1, 2)
        shape = np.asarray(shape_px2, dtype=np.float64).reshape(-1, 2, 2)
        n = center.shape[0]
        if shape.shape[0] != n:
            raise InputError("regions", f"{n} centres but {shape.shape[0]} shape matrices")
        if n == 0:
            return np.zeros((0, DESCRIPTOR_DIM), dtype=np.float32)
        t_patches = t_sift = 0.0
        t0 = time.thread_time()
        laf_np = self.lafs(center, shape)
        out = np.empty((n, DESCRIPTOR_DIM), dtype=np.float32)
        with torch.inference_mode():
            if self._orienter is not None:
                # uint8 -> float32 in [0, 1] for kornia's orientation estimate (SIFT is invariant to the scale).
                timg = torch.from_numpy(img).to(self.device, torch.float32).div_(255.0)[None, None]
                laf_t = torch.from_numpy(laf_np).to(self.device, torch.float32)[None]
                laf_np = self._orienter(laf_t, timg)[0].to("cpu", torch.float64).numpy()
            for start in range(0, n, self.cfg.batch_size):
                stop = min(n, start + self.cfg.batch_size)
                patches = affine_patches(img, laf_np[start:stop], self.cfg.patch_size)
                t1 = time.thread_time()
                desc = self._sift(patches)  # (n, PS, PS) -> (n, 128)
                out[start:stop] = desc.to("cpu", torch.float32).numpy()
                t2 = time.thread_time()
                t_patches, t_sift, t0 = t_patches + (t1 - t0), t_sift + (t2 - t1), t2
        bad = ~np.isfinite(out).all(axis=1)
        out[bad] = 0.0
        if timings_ms is not None:
            timings_ms["patches"] = timings_ms.get("patches", 0.0) + 1e3 * t_patches
            timings_ms["sift"] = timings_ms.get("sift", 0.0) + 1e3 * t_sift
        return out


def describe_regions(
    image: NDArray[np.uint8],
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    cfg: DescriptorConfig | None = None,
) -> NDArray[np.float32]:
    """One-shot form of :meth:`RegionDescriptor.describe` (builds the modules each call)."""
    return RegionDescriptor(cfg).describe(image, center_px, shape_px2)

"""RootSIFT descriptors of affine-normalised elliptical regions (the only module that imports torch/kornia).

Each ellipse ``Σ`` becomes a local affine frame (LAF) ``[A | c]`` with ``A A^T = s² Σ``: ``A`` maps the unit
square of a patch onto the measurement region, ``s`` times the detected ellipse (the region alone is too
uniform to describe: an extremal region is by construction flat inside, its boundary and surround carry the
information). Patches are resampled from a Gaussian pyramid (``kornia.feature.extract_patches_from_pyramid``),
optionally rotated to their dominant gradient orientation (``kornia.feature.LAFOrienter``), and described by
``kornia.feature.SIFTDescriptor`` with RootSIFT normalisation (L1-normalise, element-wise square root, so that
the descriptors have unit L2 norm and Euclidean distance approximates the Hellinger kernel).

Numpy in, numpy out: the torch tensors never leave this module. Work runs under ``torch.inference_mode()``
on the configured device, and ``num_threads`` (when > 0) is applied with ``torch.set_num_threads``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from kornia.feature import LAFOrienter, SIFTDescriptor, extract_patches_from_pyramid
from numpy.typing import NDArray

from .errors import ConfigError, InputError

logger = logging.getLogger(__name__)

DESCRIPTOR_DIM = 128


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

    def __post_init__(self) -> None:
        if self.measurement_scale <= 0.0:
            raise ConfigError(f"DescriptorConfig.measurement_scale must be > 0, got {self.measurement_scale}")
        if self.patch_size < 8:
            raise ConfigError(f"DescriptorConfig.patch_size must be >= 8, got {self.patch_size}")
        if self.num_threads < 0 or self.batch_size < 1:
            raise ConfigError("DescriptorConfig: num_threads must be >= 0 and batch_size >= 1")


class RegionDescriptor:
    """Reusable RootSIFT describer: builds the kornia modules once, then :meth:`describe` per image.

    Args:
        cfg: descriptor parameters.
    """

    def __init__(self, cfg: DescriptorConfig | None = None) -> None:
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
        self._sift = SIFTDescriptor(patch_size=ps, rootsift=True).to(self.device).eval()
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
        self, image: NDArray[np.uint8], center_px: NDArray[np.float64], shape_px2: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        """RootSIFT descriptors of the affine-normalised regions of one image.

        Args:
            image: (H, W) uint8 grey image.
            center_px: (N, 2) ellipse centres (x, y), pixels.
            shape_px2: (N, 2, 2) ellipse matrices Σ, pixels² (convention of :mod:`vision_submaps.regions`).

        Returns:
            (N, 128) float32 descriptors with unit L2 norm (a zero row where the patch is constant).

        Raises:
            InputError: the image is not a 2-D uint8 array or the region arrays have mismatched shapes.
        """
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
        laf_np = self.lafs(center, shape)
        out = np.empty((n, DESCRIPTOR_DIM), dtype=np.float32)
        with torch.inference_mode():
            # uint8 -> float32 in [0, 1]: SIFT is invariant to the scale, the pyramid needs floats.
            timg = torch.from_numpy(img).to(self.device, torch.float32).div_(255.0)[None, None]
            for start in range(0, n, self.cfg.batch_size):
                stop = min(n, start + self.cfg.batch_size)
                laf = torch.from_numpy(laf_np[start:stop]).to(self.device, torch.float32)[None]
                if self._orienter is not None:
                    laf = self._orienter(laf, timg)
                patches = extract_patches_from_pyramid(timg, laf, PS=self.cfg.patch_size)
                desc = self._sift(patches[0])  # (n, 1, PS, PS) -> (n, 128)
                out[start:stop] = desc.to("cpu", torch.float32).numpy()
        bad = ~np.isfinite(out).all(axis=1)
        out[bad] = 0.0
        return out


def describe_regions(
    image: NDArray[np.uint8],
    center_px: NDArray[np.float64],
    shape_px2: NDArray[np.float64],
    cfg: DescriptorConfig | None = None,
) -> NDArray[np.float32]:
    """One-shot form of :meth:`RegionDescriptor.describe` (builds the modules each call)."""
    return RegionDescriptor(cfg).describe(image, center_px, shape_px2)

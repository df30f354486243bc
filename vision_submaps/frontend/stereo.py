"""The stereo front end: region landmarks of rectified pairs, matched and triangulated with covariance.

Front end of the map (paper Sec. IV): regions detected in both rectified images (:mod:`vision_submaps.frontend.regions`)
and described by RootSIFT (:mod:`vision_submaps.frontend.descriptors`) are matched under the epipolar constraint of a
rectified rig and refined to sub-pixel disparity (:mod:`vision_submaps.frontend.matching`), then triangulated into
the rectified left camera frame with a first-order covariance (:mod:`vision_submaps.frontend.triangulation`).
:class:`StereoFrontend` runs these steps per pair of a sequence, the right image's steps on the other core (a
second thread, or the worker process of :mod:`vision_submaps.frontend.worker`); :func:`match_and_triangulate`
does one pair. The parameters are :class:`~vision_submaps.frontend.config.StereoConfig`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from functools import partial
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from vision_submaps.camera.rig import StereoRig
from vision_submaps.camera.stereo_camera import StereoCamera
from vision_submaps.core.errors import InputError, VisionSubmapsError
from vision_submaps.core.types import StereoKeypoints, StereoLandmarks, Thumbnail

from .config import StereoConfig
from .descriptors import DESCRIPTOR_DIM, RegionDescriptor
from .ellipses import ellipse_axes
from .matching import (
    StereoMatches,
    candidate_pairs,
    match_regions,
    ncc_refine,
    pair_keypoints,
    refine_split,
    search_along_rows,
)
from .photometric import make_thumbnail, normalise_contrast
from .rectification import check_pair
from .regions import EllipseRegions, RegionConfig, detect_regions
from .triangulation import triangulate, triangulation_covariance
from .worker import ImageWorker

__all__ = ["FrontendResult", "StereoConfig", "StereoFrontend", "match_and_triangulate", "next_pair_state"]

logger = logging.getLogger(__name__)

_R = TypeVar("_R")

#: The fewest pairs a front end must expect to process for its worker process to be started. The child takes
#: about 1.5 s of CPU to start (importing torch), during which the second thread serves the pairs (10-15 of
#: them at the thread's pace); a shorter run would spend more on the start than the process gives back.
WORKER_MIN_PAIRS = 30


@dataclass(frozen=True)
class FrontendResult:
    """Everything the front end computed for one pair (for overlays, debugging and benchmarks).

    Attributes:
        landmarks: the matched, triangulated landmarks.
        regions_left: all left regions.
        regions_right: all right regions.
        matches: the accepted matches (indices into the region sets; same order as ``landmarks``).
        keypoints: the pair's stereo corner keypoints (:mod:`~vision_submaps.frontend.keypoints`), or None when
            the previous pair gave enough landmarks.
        thumbnail: a small copy of the contrast-normalised left image (the odometry's whole-image evidence of
            a turn, :mod:`vision_submaps.mapping.compass`).
        timings_ms: per step, milliseconds. CPU time of the thread that ran the step: detect_left,
            detect_right, describe (sum over both images). Wall time: detect_wall, describe_wall (the two
            images run in parallel with ``parallel_detect``), detect_describe_wall, match, triangulate, keypoints, total.
            cpu_total: CPU time of the whole process during the call (all threads, including unrelated ones),
            plus that of the right image's steps in the worker process (``right_in_process``).
            described_left, described_right: numbers of regions described (those with a stereo candidate).
            sparse_scene: 1 when the pair used the sparse-scene settings. right_prefetched: 1 when the right
            image was detected ahead of the call (:meth:`StereoFrontend.prefetch`; detect_wall then covers only
            the rest of its detection). contrast: wall time of the contrast normalisation of both images;
            gain_left, gain_right: the stretch each got (1 = as read, :mod:`~vision_submaps.frontend.photometric`).
            Steps, CPU time of the thread that ran them: left_mser, left_moments, left_filters, left_suppress
            (detection, :func:`~vision_submaps.frontend.regions.detect_regions`), left_patches, left_sift
            (description), and the same for right_*; wall time: match_descriptors, match_ncc.
    """

    landmarks: StereoLandmarks
    regions_left: EllipseRegions
    regions_right: EllipseRegions
    matches: StereoMatches
    timings_ms: dict[str, float]
    keypoints: StereoKeypoints | None = None
    thumbnail: Thumbnail | None = None


@dataclass(frozen=True)
class _Prefetch:
    """A pair sent to the worker process ahead of its turn: its grey images as given (copies, to recognise the
    pair), the contrast-normalised images with their gains (the right one detected by the worker, the left one
    given to it only when it also finds the pair's corner keypoints), and the detection settings."""

    raw_left: NDArray[np.uint8]
    raw_right: NDArray[np.uint8]
    left: tuple[NDArray[np.uint8], float]
    right: tuple[NDArray[np.uint8], float]
    rcfg: RegionConfig
    keypoints: bool


def next_pair_state(
    cfg: StereoConfig, sparse_scene: bool, n_left: int, n_landmarks: int
) -> tuple[bool, bool]:
    """How the next pair of a sequence is processed, from this pair's counts: ``(sparse_scene,
    keypoints_next)``.

    The detection settings switch to ``cfg.sparse_regions`` below ``cfg.sparse_below`` left regions and back
    at ``cfg.sparse_exit`` times that (:class:`StereoFrontend`); the next pair gets corner keypoints when
    this one gave fewer than ``cfg.keypoints.below_landmarks`` stereo landmarks. A caller that takes a pair's
    output from elsewhere (a front-end cache) advances the state with that output's counts, so that the pairs
    after it are processed as if the front end had processed it.
    """
    sparse = sparse_scene
    if cfg.sparse_below:
        sparse = n_left < cfg.sparse_exit * cfg.sparse_below if sparse_scene else n_left < cfg.sparse_below
    kb = cfg.keypoints.below_landmarks
    return sparse, kb > 0 and n_landmarks < kb


class StereoFrontend:
    """The region-landmark front end for a sequence: holds the descriptor modules between frames.

    Sparse scenes. The map and the covisibility graph need landmarks in every view: a room with plain walls seen
    from its middle gives a few dozen regions at the default stability settings, too few for the new area's
    landmarks to form their own cluster (an area entered that way is never split off) and for the pose to stay
    well constrained. When a pair's left image keeps fewer than ``cfg.sparse_below`` regions, the following
    pairs are detected with ``cfg.sparse_regions`` (MSER delta 3, max variation 0.5: about 1.4-2x the regions,
    at equal stereo accuracy, docs/frontend.md); once the left image keeps ``cfg.sparse_exit`` times that many
    again, the default returns. Both images of a pair always use the same settings; the decision uses the
    previous pair, so no image is detected twice, and the hysteresis keeps the settings from flipping on every
    frame. :attr:`sparse_scene` holds the current mode (a caller that rebuilds the front end restores it).

    Args:
        camera: rectified rig (``StereoRig``/``StereoCamera``), or None for disparities only (points are nan).
        cfg: front-end parameters.
        expected_pairs: how many pairs this front end will process, when the caller knows: below
            :data:`WORKER_MIN_PAIRS` the right image is processed in the second thread, without starting the
            worker process (the same results).
    """

    def __init__(
        self,
        camera: StereoRig | StereoCamera | None,
        cfg: StereoConfig | None = None,
        expected_pairs: int | None = None,
    ) -> None:
        self.cfg = cfg or StereoConfig()
        self.camera = StereoCamera.from_rig(camera) if camera is not None else None
        self.describer = RegionDescriptor(self.cfg.descriptors)
        # With right_regions "search" there is no right image to detect: no worker process.
        in_process = (
            self.cfg.parallel_detect
            and self.cfg.right_in_process
            and self.cfg.right_regions == "detect"
            and (expected_pairs is None or expected_pairs >= WORKER_MIN_PAIRS)
        )
        self._worker: ImageWorker | None = None
        if in_process:
            try:
                self._worker = ImageWorker(self.cfg)
            except VisionSubmapsError as exc:
                logger.warning("%s; the right image is processed in a thread instead", exc)
        # The thread also serves the pairs that arrive while the worker process is still starting.
        self._pool = ThreadPoolExecutor(max_workers=1) if self.cfg.parallel_detect else None
        self.sparse_scene = False  # the next pair is detected with cfg.sparse_regions
        self.keypoints_next = False  # the next pair also gets corner keypoints (cfg.keypoints)
        # A pair sent to the worker ahead of its turn (prefetch), with its settings.
        self._prefetched: _Prefetch | None = None

    def follow(self, n_left: int, n_landmarks: int) -> None:
        """Set :attr:`sparse_scene` and :attr:`keypoints_next` for the next pair from this pair's counts
        (:func:`next_pair_state`); :meth:`process` calls it for every pair."""
        sparse, self.keypoints_next = next_pair_state(self.cfg, self.sparse_scene, n_left, n_landmarks)
        if sparse != self.sparse_scene:
            logger.info(
                "front end: %d regions in the left image; %s", n_left,
                "sparse scene, finer detection from the next pair" if sparse else "default detection again",
            )  # fmt: skip
        self.sparse_scene = sparse

    def wait_for_worker(self, timeout_s: float = 60.0) -> bool:
        """Block until the worker process (``right_in_process``) has started; False without one or on timeout.

        Pairs processed before that use the second thread instead (same results); benchmarks wait so that every
        timed pair uses the worker.
        """
        return self._worker is not None and self._worker.wait_ready(timeout_s)

    def prefetch(self, left: NDArray[np.generic], right: NDArray[np.generic]) -> bool:
        """Start the next pair's right-image detection (and its corner keypoints) in the worker process now.

        The right image's detection is the longest step of a pair (it sets the pair's wall time, the left image
        being detected meanwhile). A caller that has the next pair before it has finished with the current one
        (the runner reads it ahead while the later stages run on one core) sends the pair here, and the worker
        detects the right image on the otherwise idle core; when the pair gets corner keypoints
        (:attr:`keypoints_next`), the worker finds them too, which would otherwise be the main thread's work
        after the matching. :meth:`process` of that pair then takes these results, and the contrast-normalised
        images made here, instead of computing them again. The settings are the ones that pair gets
        (:attr:`sparse_scene` and :attr:`keypoints_next` as the last pair left them), so the landmarks and
        keypoints are identical with and without a prefetch; a prefetch of other images, or with other settings,
        is discarded. Not to be called while :meth:`process` runs.

        Args:
            left: the next pair's rectified left image (only read when the pair gets keypoints).
            right: its rectified right image.

        Returns:
            True if the pair was sent; False without a ready worker process, with one prefetch pending, or for
            images that are not a pair (:meth:`process` reports those).
        """
        worker = self._worker if self._worker is not None and self._worker.ready else None
        if worker is None or self._prefetched is not None or self.cfg.right_regions != "detect":
            return False
        try:
            raw_l, raw_r = check_pair(left, right)
        except InputError:
            return False
        # Copies: the caller may reuse its buffers for the next pair before process compares them.
        raw_l, raw_r = raw_l.copy(), raw_r.copy()
        norm_l, norm_r = (normalise_contrast(g, self.cfg.contrast) for g in (raw_l, raw_r))
        rcfg = self.cfg.sparse_regions if self.sparse_scene else self.cfg.regions
        worker.detect_ahead(norm_r[0], rcfg, norm_l[0] if self.keypoints_next else None)
        self._prefetched = _Prefetch(raw_l, raw_r, norm_l, norm_r, rcfg, self.keypoints_next)
        return True

    def _take_prefetched(
        self, raw_l: NDArray[np.uint8], raw_r: NDArray[np.uint8], rcfg: RegionConfig
    ) -> _Prefetch | None:
        """The pending prefetch if it was made of this pair (``raw_l``, ``raw_r``: its grey images as given) with
        the settings it gets now, so that the worker's next result is this pair's right regions (and keypoints);
        else None. A prefetch of another pair is forgotten: the worker drops its reply at the next request."""
        pre, self._prefetched = self._prefetched, None
        if pre is None or pre.rcfg != rcfg or pre.keypoints != self.keypoints_next:
            return None
        same = np.array_equal(pre.raw_right, raw_r) and np.array_equal(pre.raw_left, raw_l)
        return pre if same else None

    def close(self) -> None:
        """Stop the detection thread and worker process (the front end can no longer be used)."""
        self._prefetched = None  # its reply, if not read yet, is dropped by the worker's close
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> StereoFrontend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def process(self, left: NDArray[np.generic], right: NDArray[np.generic]) -> FrontendResult:
        """Detect, describe, match and triangulate one rectified pair.

        Args:
            left: (H, W) grey or (H, W, 3) BGR rectified left image.
            right: the rectified right image, same size.

        Returns:
            The landmarks with the intermediate results and per-step timings.

        Raises:
            InputError: the images are not images or differ in size.
        """
        cfg = self.cfg
        t0 = time.perf_counter()
        c0 = time.process_time()
        raw_l, raw_r = check_pair(left, right)
        sparse = self.sparse_scene
        rcfg = cfg.sparse_regions if sparse else cfg.regions
        # A prefetched pair (only ever sent to a ready worker) was normalised when it was sent.
        pre = self._take_prefetched(raw_l, raw_r, rcfg) if cfg.right_regions == "detect" else None
        # 0. Low-contrast images stretched to the contrast the detector's thresholds are set for.
        (gl, gain_l), (gr, gain_r) = (
            (pre.left, pre.right) if pre else (normalise_contrast(g, cfg.contrast) for g in (raw_l, raw_r))
        )
        t_contrast = 1e3 * (time.perf_counter() - t0)
        steps: dict[str, float] = {}
        pre_keypoints: StereoKeypoints | None = None
        t_keypoints = 0.0  # CPU ms of the keypoints found in the worker process (a prefetched pair)
        prefetched = pre is not None
        if cfg.right_regions == "search":
            rl, rr, matches, desc_l, tdl, tsl = self._search(gl, gr, rcfg, steps)
            use_l, use_r = matches.left_index, matches.right_index  # only the matched regions are described
            worker, tdr, tsr = None, 0.0, 0.0  # no right regions to detect or describe
            t1 = t2 = t3 = time.perf_counter()
        else:
            # 1. Regions of both images; the right image on the other core (OpenCV releases the GIL).
            worker = self._worker if self._worker is not None and self._worker.ready else None
            if prefetched:
                assert worker is not None  # a prefetch goes to a ready worker, and a worker stays ready
                rl, tdl, sl = self._detect(gl, rcfg)
                (rr, tdr, sr), (pre_keypoints, t_keypoints) = worker.result()
            else:
                wait_right = self._start_right(
                    partial(worker.detect, gr, rcfg) if worker else None, partial(self._detect, gr, rcfg)
                )  # fmt: skip
                rl, tdl, sl = self._detect(gl, rcfg)
                rr, tdr, sr = wait_right()
            t1 = time.perf_counter()
            # 2. Only regions that take part in a geometric candidate pair need a descriptor.
            valid = (
                candidate_pairs(rl, rr, cfg) if len(rl) and len(rr) else np.zeros((len(rl), len(rr)), bool)
            )
            use_l, use_r = np.nonzero(valid.any(axis=1))[0], np.nonzero(valid.any(axis=0))[0]
            wait_described = self._start_right(
                partial(worker.describe, use_r, gl) if worker else None, partial(self._describe, (gr, rr, use_r))
            )  # fmt: skip
            dl_sub, tsl, pl = self._describe((gl, rl, use_l))
            dr_sub, tsr, pr = wait_described()
            for side, d in (("left", sl), ("right", sr), ("left", pl), ("right", pr)):
                steps.update({f"{side}_{k}": v for k, v in d.items()})
            t2 = time.perf_counter()
            # 3. Matching among the described regions (the ratio and mutual tests only ever look at candidates).
            sub = match_regions(
                gl, gr, rl.subset(use_l), rr.subset(use_r), dl_sub, dr_sub, cfg, valid[np.ix_(use_l, use_r)],
                refine_elsewhere=lambda c, s, d0: self._start_right(
                    partial(worker.refine, c, s, d0) if worker else None, partial(ncc_refine, gl, gr, c, s, d0, cfg)
                ), timings_ms=steps,
            )  # fmt: skip
            matches = replace(sub, left_index=use_l[sub.left_index], right_index=use_r[sub.right_index])
            t3 = time.perf_counter()
            desc_l = np.zeros((len(rl), DESCRIPTOR_DIM), dtype=np.float32)
            desc_l[use_l] = dl_sub
        landmarks = self.landmarks_from_matches(rl, rr, desc_l, matches)
        t4 = time.perf_counter()
        # 4. Corner keypoints for the odometry, when the previous pair gave few landmarks.
        if not self.keypoints_next:
            keypoints = None
        elif prefetched:
            keypoints = pre_keypoints  # found in the worker with the pair's right regions
        else:
            keypoints = pair_keypoints(gl, gr, cfg)
        self.follow(len(rl), len(landmarks))
        t5 = time.perf_counter()
        t = {
            "detect_left": tdl,
            "detect_right": tdr,
            "describe": tsl + tsr,
            "detect_describe_wall": 1e3 * (t2 - t0),
            "detect_wall": 1e3 * (t1 - t0),
            "describe_wall": 1e3 * (t2 - t1),
            "match": 1e3 * (t3 - t2),
            "triangulate": 1e3 * (t4 - t3),
            "keypoints": 1e3 * (t5 - t4),
            "total": 1e3 * (t5 - t0),
            # This process's CPU time, plus the worker process's share (the CPU times it reported).
            "cpu_total": 1e3 * (time.process_time() - c0)
            + (tdr + tsr + t_keypoints if worker is not None else 0.0),
            "described_left": float(use_l.size),
            "described_right": float(use_r.size),
            "sparse_scene": float(sparse),
            "contrast": t_contrast,
            "gain_left": gain_l,
            "gain_right": gain_r,
            "right_prefetched": float(prefetched),
            **steps,
        }
        logger.debug(
            "front end: %d/%d regions (%d/%d described), %d landmarks, %.1f ms",
            len(rl), len(rr), use_l.size, use_r.size, len(landmarks), t["total"],
        )  # fmt: skip
        return FrontendResult(landmarks, rl, rr, matches, t, keypoints, make_thumbnail(gl))

    def _search(
        self, gl: NDArray[np.uint8], gr: NDArray[np.uint8], rcfg: RegionConfig, steps: dict[str, float]
    ) -> tuple[EllipseRegions, EllipseRegions, StereoMatches, NDArray[np.float32], float, float]:
        """Steps 1-3 with ``right_regions="search"``: the left image's regions found in the right image along
        their rows (:func:`~vision_submaps.frontend.matching.search_along_rows`), refined by NCC (half of them
        on the second thread with ``parallel_detect``), the matched ones described. The right regions are the
        matched left ellipses moved by their disparities.

        Returns:
            (left regions, right regions, matches, (N_left, D) descriptors (zero where not matched), CPU ms of
            the left detection, CPU ms of its description).
        """
        cfg = self.cfg
        rl, tdl, sl = self._detect(gl, rcfg)
        steps.update({f"left_{k}": v for k, v in sl.items()})
        t0 = time.perf_counter()
        d0, ratio, kept = search_along_rows(gl, gr, rl, cfg)
        idx = np.flatnonzero(kept)
        t1 = time.perf_counter()
        disparity, ncc = refine_split(
            gl, gr, rl.center_px[idx], rl.shape_px2[idx], d0[idx], cfg,
            lambda c, sh, d: self._start_right(None, partial(ncc_refine, gl, gr, c, sh, d, cfg)),
        )  # fmt: skip
        ok = np.isfinite(disparity) & (ncc >= cfg.min_ncc)
        ok &= (disparity >= cfg.min_disparity_px) & (disparity <= cfg.max_disparity_px)
        il = idx[ok]
        t2 = time.perf_counter()
        steps["match_search"] = steps.get("match_search", 0.0) + 1e3 * (t1 - t0)
        steps["match_ncc"] = steps.get("match_ncc", 0.0) + 1e3 * (t2 - t1)
        moved = rl.subset(il)
        rr = replace(moved, center_px=moved.center_px - np.stack([disparity[ok], np.zeros(il.size)], axis=1))
        m = il.size
        matches = StereoMatches(
            il, np.arange(m, dtype=np.intp), disparity[ok], np.full(m, np.nan), ratio[il], ncc[ok]
        )
        dl_sub, tsl, pl = self._describe((gl, rl, il))
        steps.update({f"left_{k}": v for k, v in pl.items()})
        desc_l = np.zeros((len(rl), DESCRIPTOR_DIM), dtype=np.float32)
        desc_l[il] = dl_sub
        return rl, rr, matches, desc_l, tdl, tsl

    def _start_right(
        self, in_worker: Callable[[], Callable[[], _R]] | None, here: Callable[[], _R]
    ) -> Callable[[], _R]:
        """Start a step of the right image where the front end runs it; returns a function that waits for its
        result.

        ``in_worker`` sends the step to the worker process (None when the worker is off or not started yet),
        ``here`` computes it in this process: on the second thread when ``parallel_detect`` is on, else when
        the result is asked for (serial).
        """
        if in_worker is not None:
            return in_worker()
        if self._pool is not None:
            return self._pool.submit(here).result
        return here

    def _detect(
        self, grey: NDArray[np.uint8], rcfg: RegionConfig
    ) -> tuple[EllipseRegions, float, dict[str, float]]:
        """Regions of one image, the CPU time of the calling thread (ms) and that of each step (ms)."""
        steps: dict[str, float] = {}
        t0 = time.thread_time()
        regions = detect_regions(grey, rcfg, timings_ms=steps)
        return regions, 1e3 * (time.thread_time() - t0), steps

    def _describe(
        self, job: tuple[NDArray[np.uint8], EllipseRegions, NDArray[np.intp]]
    ) -> tuple[NDArray[np.float32], float, dict[str, float]]:
        """Descriptors of the regions ``index`` of one image, the CPU time of the calling thread (ms) and that
        of each step (ms)."""
        grey, regions, index = job
        steps: dict[str, float] = {}
        t0 = time.thread_time()
        desc = self.describer.describe(
            grey, regions.center_px[index], regions.shape_px2[index], timings_ms=steps
        )
        return desc, 1e3 * (time.thread_time() - t0), steps

    def landmarks_from_matches(
        self, rl: EllipseRegions, rr: EllipseRegions, desc_l: NDArray[np.float32], matches: StereoMatches
    ) -> StereoLandmarks:
        """Assemble :class:`StereoLandmarks` (triangulated when a camera is set) from matches."""
        cfg = self.cfg
        if len(matches) == 0:
            return StereoLandmarks.empty(desc_l.shape[1] if desc_l.ndim == 2 else 128)
        il, ir = matches.left_index, matches.right_index
        center = rl.center_px[il]
        shape = rl.shape_px2[il]
        axes, angle = ellipse_axes(shape)
        disparity = matches.disparity_px
        right_center = np.stack([center[:, 0] - disparity, rr.center_px[ir, 1]], axis=1)
        if self.camera is not None:
            points = triangulate(center, disparity, self.camera)
            cov = triangulation_covariance(
                center, disparity, self.camera, cfg.sigma_u_px, cfg.sigma_v_px, cfg.sigma_d_px
            )
        else:
            points = np.full((len(matches), 3), np.nan)
            cov = np.full((len(matches), 3, 3), np.nan)
        ncc = np.nan_to_num(matches.ncc, nan=1.0)
        quality = np.clip(0.5 * np.clip(ncc, 0.0, 1.0) + 0.5 * (1.0 - matches.ratio), 0.0, 1.0)
        return StereoLandmarks(
            center_px=center,
            shape_px2=shape,
            major_px=axes[:, 0],
            minor_px=axes[:, 1],
            angle_deg=angle,
            disparity_px=disparity,
            right_center_px=right_center,
            point_cam_m=points,
            point_cov_m2=cov,
            descriptor=np.ascontiguousarray(desc_l[il], dtype=np.float32),
            quality=quality,
        )


def match_and_triangulate(
    left: NDArray[np.generic],
    right: NDArray[np.generic],
    rig: StereoRig | StereoCamera | None,
    cfg: StereoConfig | None = None,
) -> StereoLandmarks:
    """The front end for one rectified pair: regions, descriptors, stereo matches, 3-D points with covariance.

    For a sequence, build one :class:`StereoFrontend` and call its ``process`` per frame instead (it keeps
    the descriptor modules and the detection threads).

    Args:
        left: (H, W) grey or (H, W, 3) BGR rectified left image.
        right: the rectified right image, same size.
        rig: the rectified rig (``vision_submaps.camera.rig.StereoRig`` with ``is_rectified`` or rectified images,
            or a :class:`StereoCamera`); None gives disparities only, with nan points.
        cfg: front-end parameters.

    Returns:
        The landmarks of the pair (empty for flat images).

    Raises:
        InputError: the images are not images or differ in size.
        CalibrationError: the rig has non-finite or impossible values.
    """
    # One pair: the second image in a thread (a worker process's start-up would cost more than it saves).
    with StereoFrontend(rig, replace(cfg or StereoConfig(), right_in_process=False)) as frontend:
        return frontend.process(left, right).landmarks

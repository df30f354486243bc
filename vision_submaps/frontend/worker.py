"""One image's region detection and description in a child process, for the stereo front end.

Two threads of one interpreter share its lock. MSER itself runs without it, but the numpy-heavy steps after
it (moments of the point lists, filters, nested suppression, patch sampling, SIFT histograms) are many short
calls that hand the lock back and forth when both images are processed at once, which costs CPU time
(docs/frontend.md, "Speed"). An :class:`ImageWorker` runs the right image's steps, and half of the NCC
refinement of the matches, in a child process (``python -m vision_submaps.frontend.worker``) instead, which has
an interpreter of its own (the outputs are the same: every region, descriptor and match is computed by the same
code on the same data). Requests and replies are pickles over the child's stdin and stdout; the child keeps the
pair's images and the right regions, so later requests carry only indices and match parameters. Starting the
child costs ≈ 1.5 s once per front end (importing torch); it says when it is ready, and the front end uses its
thread until then. So the worker pays for sequences, not for a single pair.

The child limits OpenCV's, OpenMP's and BLAS's thread pools to one thread (the front end's two workers are the
parent's thread and this process).
"""

from __future__ import annotations

import logging
import os
import pickle
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import VisionSubmapsError

if TYPE_CHECKING:
    from .config import StereoConfig
    from .regions import EllipseRegions, RegionConfig

log = logging.getLogger(__name__)

#: Per-step CPU times of one call, ms (the ``timings_ms`` dictionaries of detect_regions and describe).
Steps = dict[str, float]


class ImageWorker:
    """A child process that detects and describes the right image of each pair and refines some matches.

    Usage per pair: :meth:`detect` (or :meth:`detect_ahead` for a pair read ahead, with its corner keypoints)
    sends the right image and returns at once, with :meth:`result` to wait for its regions; :meth:`describe`
    sends the indices of the regions to describe (and the left image), its result is their descriptors;
    optionally :meth:`refine` for the NCC refinement of some matches. The child answers its requests in order;
    a reply that was not taken before the next request is dropped then (and at :meth:`close`), so every
    :meth:`result` is the reply to its own request.

    Args:
        cfg: the front end's parameters (detection, description, refinement).

    Raises:
        VisionSubmapsError: the child process cannot be started.
    """

    def __init__(self, cfg: StereoConfig) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        try:
            self._proc: subprocess.Popen[bytes] | None = subprocess.Popen(
                [sys.executable, "-m", "vision_submaps.frontend.worker"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=env,
            )
        except OSError as exc:
            raise VisionSubmapsError(f"cannot start the front end's worker process: {exc}") from exc
        self._unread = 0  # replies the child has been asked for and that were not read yet
        self._send(("config", cfg))
        # The child announces itself once its imports are done; until then the front end does without it.
        self._ready = threading.Event()
        self._settled = threading.Event()  # set when the child is ready or known to have failed
        self._startup = threading.Thread(target=self._await_ready, name="image-worker-start", daemon=True)
        self._startup.start()

    @property
    def ready(self) -> bool:
        """True once the child has started (importing torch takes ≈ 1.5 s); requests before that would wait."""
        return self._ready.is_set()

    def wait_ready(self, timeout_s: float) -> bool:
        """Block until the child has started, has failed to, or ``timeout_s`` has passed; returns :attr:`ready`."""
        self._settled.wait(timeout_s)
        return self.ready

    def _await_ready(self) -> None:
        try:
            self._read_ready()
        finally:
            self._settled.set()

    def _read_ready(self) -> None:
        proc = self._proc
        if proc is None or proc.stdout is None:
            return
        try:
            if pickle.load(proc.stdout) == ("ready", None):
                self._ready.set()
                return
        except (EOFError, OSError, pickle.UnpicklingError, ValueError):
            pass
        if self._proc is not None:  # not closed meanwhile: the child died while starting
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
            log.warning(
                "the front end's worker process did not start (exit code %s); the right image is processed "
                "in a thread instead",
                proc.poll(),
            )

    def detect(self, grey: NDArray[np.uint8], rcfg: RegionConfig) -> Callable[[], Any]:
        """Start detecting the regions of ``grey`` ((H, W) uint8) with ``rcfg``; returns :meth:`result`, which
        gives ``(regions, CPU ms, steps)``."""
        self._request(("detect", grey, rcfg))
        return self.result

    def detect_ahead(
        self, grey: NDArray[np.uint8], rcfg: RegionConfig, left: NDArray[np.uint8] | None
    ) -> Callable[[], Any]:
        """:meth:`detect` for a pair read ahead of its turn, and with ``left`` (the pair's left image) the pair's
        stereo corner keypoints (:func:`~vision_submaps.frontend.keypoints.stereo_keypoints`); returns
        :meth:`result`, which gives ``((regions, CPU ms, steps), (keypoints or None, CPU ms))``."""
        self._request(("detect_ahead", grey, rcfg, left))
        return self.result

    def describe(self, index: NDArray[np.intp], left: NDArray[np.uint8]) -> Callable[[], Any]:
        """Start describing the regions ``index`` of the last detected image; :meth:`result` returns
        ``((K, 128) float32 descriptors, CPU ms, steps)``. ``left`` is the pair's left image, kept for
        :meth:`refine` (it is sent here because the child is then idle and reads it at once). Returns
        :meth:`result`."""
        self._request(("describe", index, left))
        return self.result

    def refine(
        self, center_px: NDArray[np.float64], shape_px2: NDArray[np.float64], disparity0: NDArray[np.float64]
    ) -> Callable[[], Any]:
        """Start the NCC refinement of matches of the current pair ((M, 2) left centres, (M, 2, 2) ellipses,
        (M,) centroid disparities); returns :meth:`result`, which gives ``((M,) disparities, (M,) peak NCC)``."""
        self._request(("refine", center_px, shape_px2, disparity0))
        return self.result

    def result(self) -> Any:
        """The reply to the last request (waits for it).

        Raises:
            VisionSubmapsError: the request failed in the child (its error is quoted) or the child has died.
        """
        proc = self._alive()
        assert proc.stdout is not None
        self._unread = max(self._unread - 1, 0)
        try:
            status, value = pickle.load(proc.stdout)
        except (EOFError, pickle.UnpicklingError) as exc:
            raise VisionSubmapsError(
                f"the front end's worker process ended unexpectedly (exit code {proc.poll()})"
            ) from exc
        if status != "ok":
            raise VisionSubmapsError(f"the front end's worker process failed: {value}")
        return value

    def close(self) -> None:
        """Stop the child process (it exits when its input is closed).

        Replies not read yet are read first: the child writes a reply before it reads the end of its input,
        and a reply larger than the pipe's buffer would otherwise block it until it is killed. A child that
        has not said it is ready yet has been sent no request (the front end used its thread meanwhile): it is
        stopped at once instead of after its imports.
        """
        self._drain()
        proc, self._proc = self._proc, None
        if proc is None:
            return
        startup = getattr(self, "_startup", None)
        ready = getattr(self, "_ready", None)
        try:
            if ready is not None and not ready.is_set():
                proc.kill()
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
        if startup is not None:
            startup.join(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the child ends anyway when its input closes
            pass

    def _alive(self) -> subprocess.Popen[bytes]:
        if self._proc is None:
            raise VisionSubmapsError("the front end's worker process was closed")
        return self._proc

    def _drain(self) -> None:
        """Read and drop the replies not read yet (a caller that stopped between a request and its result)."""
        while self._unread > 0 and self._proc is not None:
            try:
                self.result()
            except VisionSubmapsError:
                self._unread = 0  # a dead child has nothing more to say; the next request reports it

    def _request(self, message: tuple[Any, ...]) -> None:
        """Send a request that the child answers; an earlier reply nobody read is dropped first, so that
        every result is the reply to its own request."""
        self._drain()
        self._send(message)
        self._unread += 1

    def _send(self, message: tuple[Any, ...]) -> None:
        proc = self._alive()
        assert proc.stdin is not None
        try:
            pickle.dump(message, proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise VisionSubmapsError(
                f"the front end's worker process ended unexpectedly (exit code {proc.poll()})"
            ) from exc


def _serve(inp: IO[bytes], out: IO[bytes]) -> None:
    """The child's loop: one reply per detect/describe request, until the input closes."""
    import cv2

    from .config import StereoConfig
    from .descriptors import RegionDescriptor
    from .matching import ncc_refine, pair_keypoints
    from .regions import detect_regions

    cv2.setNumThreads(1)
    # torch and kornia are loaded before the child says it is ready, not inside the first timed request.
    import kornia.feature  # noqa: F401

    pickle.dump(("ready", None), out, protocol=pickle.HIGHEST_PROTOCOL)
    out.flush()
    cfg = StereoConfig()
    describer = None
    grey: NDArray[np.uint8] | None = None
    left: NDArray[np.uint8] | None = None
    regions: EllipseRegions | None = None
    while True:
        try:
            message = pickle.load(inp)
        except EOFError:
            return
        kind = message[0]
        if kind == "config":
            cfg, describer = message[1], None
            continue
        try:
            steps: Steps = {}
            t0 = time.thread_time()
            if kind in ("detect", "detect_ahead"):
                grey, left = message[1], None
                regions = detect_regions(grey, message[2], timings_ms=steps)
                value: Any = (regions, 1e3 * (time.thread_time() - t0), steps)
                if kind == "detect_ahead":  # with the pair's left image, its keypoints too
                    t0 = time.thread_time()
                    keypoints = None if message[3] is None else pair_keypoints(message[3], grey, cfg)
                    value = (value, (keypoints, 1e3 * (time.thread_time() - t0)))
            elif kind == "describe":
                if grey is None or regions is None:
                    raise VisionSubmapsError("describe before detect")
                if describer is None:
                    describer = RegionDescriptor(cfg.descriptors)
                index, left = message[1], message[2]
                desc = describer.describe(
                    grey, regions.center_px[index], regions.shape_px2[index], timings_ms=steps
                )
                value = (desc, 1e3 * (time.thread_time() - t0), steps)
            elif kind == "refine":
                if grey is None or left is None:
                    raise VisionSubmapsError("refine before describe")
                value = ncc_refine(left, grey, message[1], message[2], message[3], cfg)
            else:
                raise VisionSubmapsError(f"unknown request {kind!r}")
            reply: tuple[str, Any] = ("ok", value)
        except Exception as exc:  # reported to the parent, which raises it
            reply = ("error", f"{type(exc).__name__}: {exc}")
        pickle.dump(reply, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


if __name__ == "__main__":
    # stdout carries the replies only; anything printed by libraries goes to stderr.
    protocol_out = sys.stdout.buffer
    sys.stdout = sys.stderr
    _serve(sys.stdin.buffer, protocol_out)

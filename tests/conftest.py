"""Shared test fixtures: where the real third-party data lives, and skip markers when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Real data (EuRoC snippet, Middlebury, calibration sets, Oxford affine); never copied into the repository.
SHARED_DATA = Path(os.environ.get("VISION_SUBMAPS_DATA", REPO_ROOT.parent / "shared" / "data"))


def pytest_configure(config: pytest.Config) -> None:
    """In a parallel test worker (pytest-xdist, ``-n``), the libraries' own thread pools are limited to one
    thread: the workers already fill the cores, and nested pools would only make them wait for each other.

    A pool is limited when its library is loaded: the environment variables reach the BLAS builds loaded
    later (SciPy bundles its own OpenBLAS, loaded with ``scipy.linalg``) and the processes the tests start;
    ``threadpool_limits`` the ones already loaded."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = "1"
        import cv2
        import torch
        from threadpoolctl import threadpool_limits

        cv2.setNumThreads(1)
        torch.set_num_threads(1)
        threadpool_limits(limits=1)


#: The test files that take longest, longest first (whole runs on real data, the dask cluster, the map's Monte
#: Carlo runs, the worker process tests, the renders): handed to the test workers first, so that the workers
#: finish together (pytest-xdist hands out files in collection order with ``--no-loadscope-reorder``).
LONGEST_FIRST = (
    "tests/batch/test_cluster.py",
    "tests/mapping/test_mapping.py",
    "tests/frontend/test_stereo.py",
    "tests/run/test_euroc.py",
    "tests/calibration/test_calibration.py",
    "tests/run/test_pipeline.py",
    "tests/areas/test_detector.py",
    "tests/synthetic/test_synthetic.py",
    "tests/batch/test_compare.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files of :data:`LONGEST_FIRST` first, in that order; the others after them as collected."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item: pytest.Item) -> int:
        return rank.get(item.path.relative_to(REPO_ROOT).as_posix(), len(rank))

    items.sort(key=key)  # stable: the order within a file and among the others is kept


def shared_data(*parts: str) -> Path:
    """Path inside the shared data folder, or skip the calling test with a reason when it is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real data not available: {path} (set VISION_SUBMAPS_DATA)")
    return path


@pytest.fixture(scope="session")
def euroc_micro() -> Path:
    """The 95-frame EuRoC V1_01 snippet (raw, unrectified stereo)."""
    return shared_data("sequences", "euroc_v101_micro")


@pytest.fixture(scope="session")
def small_ring_loop() -> Path:
    """Every 40th frame of the rendered ring/loop case at 320x240 (6 frames; the camera leaves the lab for
    the north corridor at frame 4), rendered once into the world cache."""
    from vision_submaps.synthetic import CameraConfig, RenderConfig, cached_sequence

    return Path(
        cached_sequence(
            "ring",
            "loop",
            frames=6,
            stride=40,
            camera=CameraConfig(width=320, height=240, focal_px=200.0),
            render=RenderConfig(wall_texels_per_m=120.0, floor_texels_per_m=60.0, ceiling_texels_per_m=40.0),
        )
    )

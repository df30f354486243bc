"""Normalized spectral bisection: block graphs, brute-force optimum, sparse vs dense, degenerate graphs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from vision_submaps.areas.spectral import (
    SpectralConfig,
    _two_means_1d,
    bisect,
    brute_force_min_ncut,
    ncut_value,
)
from vision_submaps.core.config import from_dict
from vision_submaps.core.errors import ConfigError


def two_blocks(n1: int, n2: int, w_in: float, w_link: float, n_links: int = 1) -> np.ndarray:
    n = n1 + n2
    W = np.zeros((n, n))
    W[:n1, :n1] = w_in
    W[n1:, n1:] = w_in
    for k in range(n_links):
        i, j = k % n1, n1 + (k % n2)
        W[i, j] = W[j, i] = w_link
    np.fill_diagonal(W, 0.0)
    return W


def test_two_blocks_split_with_expected_ncut_and_lambda2() -> None:
    W = two_blocks(8, 6, 1.0, 0.1)
    b = bisect(W, SpectralConfig(min_cluster_size=2))
    assert b.split and b.method == "dense"
    assert len(set(b.labels[:8].tolist())) == 1 and len(set(b.labels[8:].tolist())) == 1
    assert b.labels[0] != b.labels[8]
    vol_a, vol_b = 8 * 7 + 0.1, 6 * 5 + 0.1
    assert b.ncut == pytest.approx(0.1 / vol_a + 0.1 / vol_b, rel=1e-12)
    lam = scipy.linalg.eigh(np.diag(W.sum(1)) - W, np.diag(W.sum(1)), eigvals_only=True)
    assert b.lambda2 == pytest.approx(lam[1], rel=1e-9, abs=1e-12)
    assert b.lambda2 < 0.02


def test_single_block_does_not_separate() -> None:
    W = np.ones((12, 12)) - np.eye(12)
    b = bisect(W, SpectralConfig(min_cluster_size=2))
    # A clique has no good cut: any bisection has Ncut ~ 1 and lambda2 = n / (n - 1).
    assert b.lambda2 == pytest.approx(12 / 11, rel=1e-9)
    assert b.ncut > 0.9


def _inertia(f: np.ndarray, labels: np.ndarray) -> float:
    return float(
        sum(np.sum((f[labels == k] - f[labels == k].mean()) ** 2) for k in (0, 1) if np.any(labels == k))
    )


@pytest.mark.parametrize("seed", range(8))
def test_two_means_is_the_least_inertia_of_all_two_way_partitions(seed: int) -> None:
    """The 1-D k-means (k = 2) against every partition of up to 12 values (clumps, outliers, repeats)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 13))
    f = np.concatenate([rng.normal(0.0, 1.0, n - n // 3), rng.normal(4.0, 0.3, n // 3)])
    if seed % 2:
        f[: n // 2] = np.round(f[: n // 2])  # repeated values: a threshold never splits equal values
    codes = np.arange(1, 1 << (n - 1))
    best = min(_inertia(f, ((c >> np.arange(n)) & 1).astype(np.int8)) for c in codes)
    labels = _two_means_1d(f)
    assert set(labels.tolist()) == {0, 1}
    assert _inertia(f, labels) == pytest.approx(best, rel=1e-12, abs=1e-12)
    assert f[labels == 0].max() < f[labels == 1].min()  # side 1 holds the larger values
    assert np.array_equal(_two_means_1d(f), labels)  # no seed, the same answer


def test_two_means_of_equal_values_keeps_one_side_and_finds_a_lone_outlier() -> None:
    assert np.array_equal(_two_means_1d(np.full(7, 0.25)), np.zeros(7, dtype=np.int8))
    f = np.array([0.0, 0.01, 0.02, 0.0, 0.01, 9.0])
    assert np.array_equal(_two_means_1d(f), np.array([0, 0, 0, 0, 0, 1], dtype=np.int8))


def test_the_removed_k_means_settings_say_why() -> None:
    with pytest.raises(
        ConfigError, match="kmeans_restarts' was removed: the two-way k-means is now solved exactly"
    ):
        from_dict(SpectralConfig, {"experimental": {"kmeans_restarts": 3}}, "areas.spectral")


@pytest.mark.parametrize("seed", range(6))
def test_spectral_close_to_brute_force_on_small_graphs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n1 = int(rng.integers(4, 9))
    n2 = int(rng.integers(4, 8))
    W = two_blocks(n1, n2, 1.0, 0.0)
    noise = rng.uniform(0.0, 0.3, W.shape)
    W = W * rng.uniform(0.6, 1.0, W.shape) + (np.triu(noise, 1) > 0.27) * 0.2
    W = np.triu(W, 1)
    W = W + W.T
    exact, _ = brute_force_min_ncut(W)
    b = bisect(W, SpectralConfig(min_cluster_size=1))
    assert b.ncut >= exact - 1e-12
    assert b.ncut <= exact * 1.25 + 1e-9
    assert ncut_value(W, b.labels)[0] == pytest.approx(b.ncut)


def _band(n: int, width: int, seed: int) -> sp.csr_matrix:
    rng = np.random.default_rng(seed)
    rows, cols, vals = [], [], []
    for i in range(n):
        for j in range(i + 1, min(n, i + width)):
            rows.append(i)
            cols.append(j)
            vals.append(rng.uniform(0.2, 1.0))
    U = sp.coo_matrix((vals, (rows, cols)), shape=(n, n))
    return (U + U.T).tocsr()


@pytest.mark.parametrize("method", ["lanczos", "shift_invert"])
def test_sparse_agrees_with_dense(method: str) -> None:
    W = _band(400, 25, 1)
    dense = bisect(W, SpectralConfig(dense_max_nodes=10_000))
    sparse = bisect(W, SpectralConfig(dense_max_nodes=2, sparse_method=method))
    assert dense.method == "dense" and sparse.method == "sparse"
    assert sparse.lambda2 == pytest.approx(dense.lambda2, rel=1e-5)
    assert sparse.ncut == pytest.approx(dense.ncut, rel=1e-6)
    same = np.mean(sparse.labels == dense.labels)
    assert max(same, 1 - same) == 1.0
    f_d, f_s = dense.fiedler / np.linalg.norm(dense.fiedler), sparse.fiedler / np.linalg.norm(sparse.fiedler)
    assert abs(float(f_d @ f_s)) == pytest.approx(1.0, abs=1e-5)
    warm = bisect(W, SpectralConfig(dense_max_nodes=2, sparse_method=method), v0=sparse.fiedler)
    assert warm.lambda2 == pytest.approx(dense.lambda2, rel=1e-5)


def test_isolated_nodes_are_excluded() -> None:
    W = np.zeros((16, 16))
    W[:14, :14] = two_blocks(7, 7, 1.0, 0.05)
    b = bisect(W, SpectralConfig(min_cluster_size=2))
    assert b.labels[14] == -1 and b.labels[15] == -1
    assert b.split and b.labels[0] != b.labels[7]


def test_disconnected_graph_splits_exactly_along_components() -> None:
    W = two_blocks(6, 9, 1.0, 0.0)
    b = bisect(W, SpectralConfig(min_cluster_size=2))
    assert b.method == "components" and b.lambda2 == 0.0 and b.ncut == 0.0
    assert set(b.labels[6:].tolist()) == {0}  # largest volume component is side 0
    assert set(b.labels[:6].tolist()) == {1}


def test_tiny_components_and_tiny_clusters() -> None:
    W = np.zeros((14, 14))
    W[:12, :12] = np.ones((12, 12)) - np.eye(12)
    W[12, 13] = W[13, 12] = 1.0  # a 2-node component
    b = bisect(W, SpectralConfig(min_cluster_size=3))
    assert b.labels[12] == -1 and b.labels[13] == -1  # too small to be a cluster
    assert b.method == "dense"
    # A block with a pendant pair: k-means would cut the pair off; min_cluster_size forces a sweep.
    W2 = two_blocks(10, 2, 1.0, 0.05)
    b2 = bisect(W2, SpectralConfig(min_cluster_size=3))
    assert b2.split
    assert min(np.sum(b2.labels == 0), np.sum(b2.labels == 1)) >= 3
    b3 = bisect(np.ones((4, 4)) - np.eye(4), SpectralConfig(min_cluster_size=3))
    assert not b3.split and np.isnan(b3.ncut)

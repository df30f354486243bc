"""Normalized spectral bisection of a similarity graph (Shi and Malik; paper Sec. II-B and III-B).

The partition follows the paper's three steps: solve the generalized eigenproblem ``L v = λ D v``
(Eq. 2, ``L = D - W``) for its two smallest eigenpairs, stack the eigenvectors as the columns of an
``(N, 2)`` matrix and cluster its rows with k-means (k = 2). The eigenproblem is only ever solved on one
connected graph (see below), whose first eigenvector ``v1`` is constant (``λ1 = 0``); the rows then differ
only in ``v2``, so the k-means is one-dimensional, and it is solved exactly: the two clusters of least
inertia are the values of ``v2`` below and above the best of its ``N - 1`` thresholds, found from cumulative
sums after a sort (no seeds, no restarts, no local optimum, which Lloyd's iterations from a few seeds can
stop in). The quality of the result is the normalized cut

    cut(A, B)   = sum_{i in A, j in B} w_ij                                   (Eq. 4)
    Ncut(A, B)  = cut(A, B) / assoc(A, V) + cut(A, B) / assoc(B, V)           (Eq. 5)
    assoc(A, V) = sum_{u in A, v in V} w_uv = vol(A)                          (Eq. 6)

with the Shi–Malik ``assoc``: every edge leaving a node of A counts, so an edge inside A counts twice
(``assoc(A, V) = cut(A, B) + 2 w(A)`` where ``w(A)`` sums each internal edge once; Eq. (7) holds with
``assoc(A, A)`` over ordered pairs). MRPT's ``CGraphPartitioner::nCut`` counts each internal edge once
(``assoc_AV = cut + w(A)``), so its values are larger than these for the same partition; it also thresholds
the unnormalized Laplacian's Fiedler vector at its mean instead of running k-means.

Numerics. The generalized problem is solved in its symmetric normalized form
``L_sym u = λ u`` with ``L_sym = I - D^-1/2 W D^-1/2`` and ``v = D^-1/2 u`` (same eigenvalues, better
conditioned, and symmetric so that ``eigh``/``eigsh`` apply). Small graphs use dense ``scipy.linalg.eigh``;
large ones sparse shift-invert Lanczos (``eigsh(sigma=-1e-3, which='LM')``): ``L_sym`` is positive
semi-definite with eigenvalues in [0, 2], so a shift just below 0 makes ``L_sym - σI`` positive definite
and the wanted eigenvalues the largest of its inverse.

Degenerate graphs (stated once here, applied in :func:`bisect`):
    * Nodes of zero degree (isolated landmarks) are excluded from the eigenproblem and labelled -1.
    * Connected components with fewer than ``min_cluster_size`` nodes are excluded the same way (label -1):
      they are too small to be an area and would otherwise dominate the split with Ncut = 0.
    * If two or more components remain, the graph is disconnected: ``λ2 = 0`` exactly and a split along
      components is exact (Ncut = 0). The component of largest volume becomes side 0, all others side 1.
    * If k-means leaves a side with fewer than ``min_cluster_size`` nodes, the Fiedler vector is swept
      instead (Shi–Malik's splitting-point search) for the threshold of least Ncut among those leaving both
      sides at least ``min_cluster_size`` nodes.
    * When no admissible split exists (too few nodes), ``split`` is False, Ncut is NaN, labels are 0/-1.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import ConfigError, VisionSubmapsError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SpectralConfig:
    """Parameters of the normalized spectral bisection."""

    dense_max_nodes: int = 200  # graphs with at most this many (non-isolated) nodes use dense eigh
    sparse_method: str = "lanczos"  # larger graphs: "lanczos" (deflated, warm-started) or "shift_invert"
    min_cluster_size: int = 3  # nodes; smaller sides or components are not accepted as a cluster
    seed: int = 0  # seed of the sparse Lanczos solver's random start (results are deterministic)
    sparse_sigma: float = -1e-3  # shift of the shift-invert Lanczos solver (just below 0)
    sparse_tol: float = 1e-7  # relative accuracy of the sparse eigenpairs

    #: Settings under this section's ``experimental:`` (:func:`vision_submaps.core.config.experimental_fields`).
    EXPERIMENTAL_FIELDS: ClassVar[frozenset[str]] = frozenset(
        {
            "dense_max_nodes",
            "sparse_method",
            "min_cluster_size",
            "seed",
            "sparse_sigma",
            "sparse_tol",
        }
    )

    #: Settings that went, and why (a configuration that still names one fails with this reason).
    REMOVED_KEYS: ClassVar[dict[str, str]] = {
        key: "the two-way k-means is now solved exactly (one-dimensional: the first eigenvector is constant), "
        "without seeds, restarts or iterations"
        for key in ("kmeans_restarts", "kmeans_max_iter")
    }

    def __post_init__(self) -> None:
        if self.dense_max_nodes < 2:
            raise ConfigError(f"dense_max_nodes must be >= 2, got {self.dense_max_nodes}")
        if self.min_cluster_size < 1:
            raise ConfigError(f"min_cluster_size must be >= 1, got {self.min_cluster_size}")
        if self.sparse_method not in ("lanczos", "shift_invert"):
            raise ConfigError(
                f"sparse_method must be 'lanczos' or 'shift_invert', got {self.sparse_method!r}"
            )
        if not self.sparse_sigma < 0.0:
            raise ConfigError(f"sparse_sigma must be < 0, got {self.sparse_sigma}")


@dataclass(frozen=True)
class Bisection:
    """The result of one normalized spectral bisection.

    Attributes:
        labels: (N,) int8, side of each node: 0 or 1; -1 for nodes excluded from the partition (zero degree
            or in a component smaller than ``min_cluster_size``).
        split: whether an admissible two-way partition was found (both sides >= ``min_cluster_size``).
        ncut: Ncut(A, B) of the partition (Eqs. 4-6), NaN when ``split`` is False.
        lambda2: second smallest generalized eigenvalue of ``L v = λ D v`` (Eq. 2); 0 for a disconnected
            graph; NaN when not computed.
        cut: cut(A, B) (Eq. 4).
        assoc: (2,) float64, assoc(A, V) and assoc(B, V) (Eq. 6) of sides 0 and 1.
        fiedler: (N,) float64, the generalized eigenvector of ``lambda2`` (zero on excluded nodes, and all
            zero when the split is along components).
        method: "dense", "sparse", "components" or "none".
        swept: True when the Fiedler sweep replaced a k-means result with a too small side.
    """

    labels: NDArray[np.int8]
    split: bool
    ncut: float
    lambda2: float
    cut: float
    assoc: NDArray[np.float64]
    fiedler: NDArray[np.float64]
    method: str
    swept: bool = False


def _check_similarity(W: sp.spmatrix | NDArray[np.float64]) -> sp.csr_matrix:
    M = sp.csr_matrix(W, dtype=np.float64, copy=True)
    if M.shape[0] != M.shape[1]:
        raise VisionSubmapsError(f"similarity matrix must be square, got shape {M.shape}")
    if M.nnz:
        if not np.all(np.isfinite(M.data)) or np.any(M.data < 0.0):
            raise VisionSubmapsError("similarity matrix must be finite and non-negative")
        asym = abs(M - M.T)
        if asym.nnz and asym.max() > 1e-9 * max(1.0, float(abs(M).max())):
            raise VisionSubmapsError("similarity matrix must be symmetric")
    if M.diagonal().any():
        C = M.tocoo()
        off = C.row != C.col
        M = sp.csr_matrix((C.data[off], (C.row[off], C.col[off])), shape=M.shape)
    M.eliminate_zeros()
    M.sort_indices()
    return M


def ncut_value(
    W: sp.spmatrix | NDArray[np.float64], labels: ArrayLike, check: bool = True
) -> tuple[float, float, float, float]:
    """Normalized cut of a two-way partition (Eqs. 4-6, Shi–Malik ``assoc``).

    Args:
        W: (N, N) symmetric non-negative similarity (dense or sparse); the diagonal is ignored.
        labels: (N,) side of each node, 0 or 1; nodes with any other label (e.g. -1) are left out.
        check: validate ``W`` and drop its diagonal (as :func:`bisect`); a caller whose ``W`` is a CSR matrix
            it built itself, symmetric and with an empty diagonal (the covisibility graph), passes False.

    Returns:
        ``(ncut, cut, assoc_A, assoc_B)``; ``ncut`` is NaN if a side has zero association.
    """
    M = _check_similarity(W) if check else sp.csr_matrix(W, dtype=np.float64)
    lab = np.asarray(labels).reshape(-1)
    if lab.shape[0] != M.shape[0]:
        raise VisionSubmapsError(f"labels has {lab.shape[0]} entries for a {M.shape[0]}-node graph")
    return _ncut(M, lab)


def _ncut(M: sp.csr_matrix, lab: NDArray[np.integer]) -> tuple[float, float, float, float]:
    a = (lab == 0).astype(np.float64)
    b = (lab == 1).astype(np.float64)
    Ma = M @ a
    Mb = M @ b
    cut = float(b @ Ma)
    assoc_a = float(a @ (Ma + Mb))
    assoc_b = float(b @ (Ma + Mb))
    if assoc_a <= 0.0 or assoc_b <= 0.0:
        return float("nan"), cut, assoc_a, assoc_b
    return cut / assoc_a + cut / assoc_b, cut, assoc_a, assoc_b


def _two_means_1d(f: NDArray[np.float64]) -> NDArray[np.int8]:
    """Exact k-means (k = 2) of the values ``f`` (n,): labels in {0, 1}, 1 for the larger values.

    In one dimension the two clusters of least inertia are the values below and above a threshold, so the
    optimum is the best of the n - 1 splits of the sorted values; each split's inertia (the within-cluster sum
    of squares) comes from cumulative sums. Of equal inertias the first split in sorted order wins, so the
    result does not depend on a seed. All values equal: every node on side 0.
    """
    n = f.shape[0]
    labels = np.zeros(n, dtype=np.int8)
    if n < 2:
        return labels
    order = np.argsort(f, kind="stable")
    x = f[order] - f[order].mean()  # centred: the sums of squares keep their precision
    s1, s2 = np.cumsum(x), np.cumsum(x * x)
    k = np.arange(1, n, dtype=np.float64)  # size of the lower cluster
    low1, low2 = s1[:-1], s2[:-1]
    up1, up2 = s1[-1] - low1, s2[-1] - low2
    inertia = (low2 - low1 * low1 / k) + (up2 - up1 * up1 / (n - k))
    valid = x[1:] > x[:-1]  # a threshold lies between two different values
    if not valid.any():
        return labels
    best = int(np.argmin(np.where(valid, inertia, np.inf))) + 1
    labels[order[best:]] = 1
    return labels


def _sweep(M: sp.csr_matrix, f: NDArray[np.float64], min_size: int) -> NDArray[np.int8] | None:
    """Best Ncut threshold of the Fiedler vector ``f`` with both sides >= ``min_size``; labels or None.

    The sweep cuts of the Fiedler ordering: for k = 1..N the prefix of the k nodes of smallest ``f`` against
    the rest, with its Ncut (Eqs. 4-6) computed for all k at once from cumulative cut and volume sums.

    Args:
        M: (N, N) symmetric non-negative similarity (CSR).
        f: (N,) values ordering the nodes (the Fiedler vector).
        min_size: smallest allowed side.

    Returns:
        (N,) labels in {0, 1} (0: the prefix), or None when no threshold leaves both sides large enough
        with positive volume.
    """
    n = f.shape[0]
    if n < 2 * min_size:
        return None
    order = np.argsort(f, kind="stable")
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    C = M.tocoo()
    d = np.asarray(M.sum(axis=1)).ravel()
    # back[v]: weight from v to the nodes ranked before it; adding v to the prefix changes the cut by d_v - 2 back_v.
    earlier = rank[C.row] < rank[C.col]
    back = np.bincount(C.col[earlier], weights=C.data[earlier], minlength=n)
    cut_k = np.cumsum((d - 2.0 * back)[order])
    vol_k = np.cumsum(d[order])
    vol = float(vol_k[-1])
    k = np.arange(1, n + 1)
    ok = (vol_k > 0) & (vol - vol_k > 0) & (k >= min_size) & (k <= n - min_size)
    if not np.any(ok):
        return None
    nc = np.full(n, np.inf)
    nc[ok] = cut_k[ok] / vol_k[ok] + cut_k[ok] / (vol - vol_k[ok])
    kbest = int(np.argmin(nc)) + 1
    labels = np.ones(n, dtype=np.int8)
    labels[order[:kbest]] = 0
    return labels


def _eig_two_smallest(
    M: sp.csr_matrix, d: NDArray[np.float64], config: SpectralConfig, v0: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    """Two smallest eigenpairs of ``L v = λ D v`` on a connected graph; ``(λ (2,), V (n, 2), method)``.

    Solved as ``L_sym u = λ u``, ``L_sym = I - A``, ``A = D^-1/2 W D^-1/2``, ``v = D^-1/2 u``. On a
    connected graph the smallest pair is known exactly (``λ1 = 0``, ``u1 = D^1/2 1 / |D^1/2 1|``), so
    the sparse "lanczos" method only computes the largest eigenpair of ``A`` restricted to the complement
    of ``u1`` (``1 - λ2``), warm-started from ``v0``; "shift_invert" computes both pairs with
    ``eigsh(L_sym, k=2, sigma, which='LM')`` (a sparse LU of ``L_sym - σI``).
    """
    n = M.shape[0]
    sqrt_d = np.sqrt(d)
    s = 1.0 / sqrt_d
    A = M.copy()
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    A.data = A.data * s[rows] * s[A.indices]  # D^-1/2 W D^-1/2, eigenvalues in [-1, 1]
    u1 = sqrt_d / np.linalg.norm(sqrt_d)
    start = None
    if v0 is not None and v0.shape[0] == n and np.all(np.isfinite(v0)):
        w = v0 * sqrt_d  # u = D^1/2 v
        w = w - u1 * (u1 @ w)
        nw = float(np.linalg.norm(w))
        start = w / nw if nw > 0.0 else None
    if n <= config.dense_max_nodes:
        Ls = np.eye(n) - A.toarray()
        Ls = 0.5 * (Ls + Ls.T)
        lam, U = scipy.linalg.eigh(Ls, subset_by_index=[0, 1])
        method = "dense"
    elif config.sparse_method == "lanczos":

        def matvec(x: NDArray[np.float64]) -> NDArray[np.float64]:
            x = np.asarray(x).reshape(-1)
            y = A @ (x - u1 * (u1 @ x))
            return y - u1 * (u1 @ y)

        op = spla.LinearOperator((n, n), matvec=matvec, dtype=np.float64)
        rng = np.random.default_rng(config.seed)
        if start is None:
            start = rng.standard_normal(n)
            start -= u1 * (u1 @ start)
        mu, u2 = spla.eigsh(op, k=1, which="LA", v0=start, tol=config.sparse_tol)
        lam = np.array([0.0, 1.0 - float(mu[0])])
        U = np.column_stack([u1, u2[:, 0]])
        method = "sparse"
    else:
        Ls = (sp.identity(n, format="csc") - A).tocsc()
        v0_si = None if start is None else u1 + start
        lam, U = spla.eigsh(Ls, k=2, sigma=config.sparse_sigma, which="LM", v0=v0_si, tol=config.sparse_tol)
        order = np.argsort(lam)
        lam, U = lam[order], U[:, order]
        method = "sparse"
    V = U * s[:, None]  # generalized eigenvectors v = D^-1/2 u
    return np.maximum(lam, 0.0), V, method


def bisect(
    W: sp.spmatrix | NDArray[np.float64],
    config: SpectralConfig | None = None,
    v0: NDArray[np.float64] | None = None,
    check: bool = True,
) -> Bisection:
    """Split a similarity graph in two by normalized spectral clustering (paper Sec. II-B, Eqs. 2, 4-6).

    Args:
        W: (N, N) symmetric, non-negative similarity matrix (dense or scipy.sparse), e.g. the covisibility
            rates of Eq. (3); the diagonal is ignored.
        config: solver parameters; defaults to :class:`SpectralConfig()`.
        v0: optional (N,) warm start for the sparse solver (e.g. the previous call's ``fiedler`` mapped to the
            current nodes); ignored by the dense solver.
        check: validate ``W`` (square, finite, non-negative, symmetric) and drop its diagonal; callers that
            build ``W`` themselves (the covisibility graph) pass False to save the O(E) checks.

    Returns:
        The :class:`Bisection`; see the module docstring for isolated nodes, disconnected graphs and tiny
        clusters.
    """
    cfg = config or SpectralConfig()
    M = _check_similarity(W) if check else sp.csr_matrix(W, dtype=np.float64)
    N = M.shape[0]
    labels = np.full(N, -1, dtype=np.int8)
    fiedler = np.zeros(N, dtype=np.float64)
    none = Bisection(labels, False, float("nan"), float("nan"), 0.0, np.zeros(2), fiedler, "none")
    if N < 2:
        if N == 1:
            labels[:] = 0
        return none
    deg = np.asarray(M.sum(axis=1)).ravel()
    active = np.flatnonzero(deg > 0.0)
    if active.size < 2:
        labels[active] = 0
        return none
    Ma = M if active.size == N else M[active][:, active]
    n_comp, comp = csgraph.connected_components(Ma, directed=False)
    sizes = np.bincount(comp, minlength=n_comp)
    big = np.flatnonzero(sizes >= cfg.min_cluster_size)
    core_mask = np.isin(comp, big)
    core = active[core_mask]
    if core.size < 2 * cfg.min_cluster_size or core.size < 2:
        labels[core] = 0
        return none
    if big.size >= 2:
        vols = np.bincount(comp, weights=deg[active], minlength=n_comp)
        main = big[np.argmax(vols[big])]
        labels[core] = np.where(comp[core_mask] == main, 0, 1).astype(np.int8)
        nc, cut, aa, ab = _ncut(M, labels)
        return Bisection(labels, True, nc, 0.0, cut, np.array([aa, ab]), fiedler, "components")

    Mc = M if core.size == N else M[core][:, core]
    dc = deg[core]
    v0c = None
    if v0 is not None:
        v0_all = np.asarray(v0, dtype=np.float64).reshape(-1)
        if v0_all.shape[0] == N:
            v0c = v0_all[core]
    lam, V, method = _eig_two_smallest(Mc, dc, cfg, v0c)
    # k-means of the rows of [v1 v2]: v1 is constant on a connected graph, so it is k-means of v2 alone.
    core_labels = _two_means_1d(V[:, 1])
    swept = False
    sizes01 = np.bincount(core_labels, minlength=2)
    if sizes01.min() < cfg.min_cluster_size:
        alt = _sweep(Mc, V[:, 1], cfg.min_cluster_size)
        if alt is None:
            labels[core] = 0
            return Bisection(labels, False, float("nan"), float(lam[1]), 0.0, np.zeros(2), fiedler, method)
        core_labels, swept = alt, True
    labels[core] = core_labels
    fiedler[core] = V[:, 1]
    nc, cut, aa, ab = _ncut(M, labels)
    return Bisection(labels, True, nc, float(lam[1]), cut, np.array([aa, ab]), fiedler, method, swept)


def brute_force_min_ncut(
    W: sp.spmatrix | NDArray[np.float64], min_cluster_size: int = 1
) -> tuple[float, NDArray[np.int8]]:
    """Exact minimum Ncut over all two-way partitions (reference for tests; O(2^N), N <= 20).

    Args:
        W: (N, N) symmetric non-negative similarity, every node with positive degree.
        min_cluster_size: both sides must have at least this many nodes.

    Returns:
        ``(ncut_min, labels)`` with labels (N,) in {0, 1}.
    """
    M = _check_similarity(W)
    N = M.shape[0]
    if N > 20:
        raise VisionSubmapsError(f"brute force is limited to 20 nodes, got {N}")
    Wd = M.toarray()
    d = Wd.sum(axis=1)
    # Enumerate partitions with node N-1 fixed on side 1 (each unordered partition once).
    codes = np.arange(1, 1 << (N - 1), dtype=np.int64)
    bits = ((codes[:, None] >> np.arange(N - 1)[None, :]) & 1).astype(np.float64)
    A = np.concatenate([bits, np.zeros((codes.size, 1))], axis=1)  # indicator of side 0
    B = 1.0 - A
    cut = np.einsum("ki,ij,kj->k", A, Wd, B)
    va, vb = A @ d, B @ d
    na = A.sum(axis=1)
    ok = (na >= min_cluster_size) & (N - na >= min_cluster_size) & (va > 0) & (vb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        nc = np.where(ok, cut / va + cut / vb, np.inf)
    k = int(np.argmin(nc))
    return float(nc[k]), (1 - A[k]).astype(np.int8)

"""Local maps and the topological map that links them; recognition of revisited local maps.

A :class:`LocalMap` is a node of the topological map: the landmarks of one area, the frames during which it
was active and its pose ``T_world_map`` (4x4, maps points from the local map frame into the world frame).
A :class:`MapEdge` links two local maps with the relative transform ``T_from_to`` and the frame of the
transition.

Revisits (paper Sec. I: a relocation step keeps the topological map from growing on loops). When a new area
is detected, the descriptors of the landmarks matched in the current frame are compared with the descriptor
set of every closed local map:

1. nearest and second-nearest neighbour by L2 distance between unit-norm descriptors (float32 (N, 128)
   RootSIFT), Lowe's ratio test ``d1 < ratio * d2``;
2. at least ``min_matches`` matches;
3. geometric consistency of the matched 3D points (world frame positions now vs. those stored with the
   map): a rigid transform fitted by RANSAC on 3-point samples (Kabsch), refined on its inliers; at least
   ``min_inliers`` inliers within ``inlier_threshold_m`` and at least ``min_inlier_ratio`` of the matches.

The closed map with the most inliers is re-entered: it becomes the active map again (its landmark set grows by
the landmarks of the new cluster) and a "revisit" edge is added, instead of creating a new local map. The
fitted transform ``T_stored_now`` (current world estimate -> world estimate stored with the map) is returned
so that the caller can correct drift; with no drift it is the identity.
"""

from __future__ import annotations

import bisect
import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vision_submaps.core.errors import VisionSubmapsError

from .config import TopologyConfig

#: Edge kind (and ``frames.csv`` ``event``) of a young map recognised as a closed map of the same place: the
#: active map changes (``new_area`` 1) but the area does not.
RECOGNISED_EVENT = "recognised"

logger = logging.getLogger(__name__)

#: Metres of camera path before and after a crossing whose chord gives its direction of travel.
DOOR_CHORD_M = 0.5
#: A crossing walks back through a door when its direction is more than 120° from the first crossing's.
DOOR_AGAINST_COS = -0.5

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LocalMap:
    """One node of the topological map.

    Attributes:
        id: local map id (0, 1, 2, ... in creation order).
        first_frame: frame at which the map was created.
        last_frame: last frame at which it was active.
        landmark_ids: (k,) int64 landmarks of the map.
        T_world_map: (4, 4) pose of the map frame in the world frame.
    """

    id: int
    first_frame: int
    last_frame: int
    landmark_ids: NDArray[np.int64]
    T_world_map: Array


@dataclass(frozen=True)
class MapEdge:
    """A transition between two local maps.

    Attributes:
        from_id: map left.
        to_id: map entered.
        T_from_to: (4, 4) pose of map ``to_id`` in the frame of map ``from_id``.
        frame: transition frame.
        kind: "new" (the map entered was created), "revisit" (a closed map was re-entered) or "recognised"
            (a map created at a recent split was recognised as a closed map of the same place and the robot
            continues in that one: the active map changes, the area does not).
        entered_frame: the frame at which the camera entered the area, as the area detector dates it (the
            decision ``frame`` comes later, once the evidence has persisted); ``frame`` when not dated.
    """

    from_id: int
    to_id: int
    T_from_to: Array
    frame: int
    kind: str
    entered_frame: int = -1

    def __post_init__(self) -> None:
        if self.entered_frame < 0:
            object.__setattr__(self, "entered_frame", int(self.frame))


@dataclass(frozen=True)
class RevisitMatch:
    """Evidence that the current view shows a closed local map.

    Attributes:
        map_id: the recognised map.
        n_matches: descriptor matches passing the ratio test.
        n_inliers: matches consistent with the rigid fit.
        rmse_m: RMS residual of the inliers, metres (a door re-entry: the distance between the two crossings).
        T_stored_now: (4, 4) rigid transform mapping current world positions onto the stored ones.
        query_index: (n_inliers,) rows of the current frame's landmarks that matched.
        map_landmark_ids: (n_inliers,) int64 the matched landmarks of the map.
        door_frame: for a re-entry through the door the map was left by (:meth:`TopologicalMap.find_door_revisit`,
            no landmark evidence: no matches, identity transform), the frame of that earlier crossing; else -1.
    """

    map_id: int
    n_matches: int
    n_inliers: int
    rmse_m: float
    T_stored_now: Array
    query_index: NDArray[np.intp]
    map_landmark_ids: NDArray[np.int64]
    door_frame: int = -1


@dataclass(frozen=True)
class TransitionEvent:
    """The outcome of :meth:`TopologicalMap.transition`.

    Attributes:
        frame: transition frame.
        kind: "new" or "revisit".
        previous_map_id: the map that was closed.
        active_map_id: the map now active.
        revisit: the recognition evidence for a revisit, else None.
    """

    frame: int
    kind: str
    previous_map_id: int
    active_map_id: int
    revisit: RevisitMatch | None


@dataclass
class _Appearance:
    ids: NDArray[np.int64]
    descriptors: NDArray[np.float32]
    points_world: Array


def _rigid_fit(A: Array, B: Array) -> Array:
    """Least-squares rigid transform (4, 4) with ``B ≈ R A + t`` (Kabsch, no scale); A, B (n, 3)."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    H = (A - ca).T @ (B - cb)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T))) or 1.0])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    return T


def ransac_rigid(
    src: Array, dst: Array, threshold_m: float, iterations: int, seed: int
) -> tuple[Array, NDArray[np.bool_]]:
    """RANSAC rigid fit ``dst ≈ T src`` on 3D-3D correspondences, refined on the inliers.

    Args:
        src: (n, 3) points, metres.
        dst: (n, 3) corresponding points, metres.
        threshold_m: inlier residual, metres.
        iterations: number of 3-point samples.
        seed: sampling seed.

    Returns:
        ``(T (4, 4), inliers (n,) bool)``.
    """
    n = src.shape[0]
    if n < 3:
        return np.eye(4), np.zeros(n, dtype=bool)
    rng = np.random.default_rng(seed)
    best = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        idx = rng.choice(n, 3, replace=False)
        a = src[idx]
        if np.linalg.norm(np.cross(a[1] - a[0], a[2] - a[0])) < 1e-6:
            continue  # collinear sample
        T = _rigid_fit(a, dst[idx])
        res = np.linalg.norm(src @ T[:3, :3].T + T[:3, 3] - dst, axis=1)
        inl = res < threshold_m
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < 3:
        return np.eye(4), best
    T = _rigid_fit(src[best], dst[best])
    res = np.linalg.norm(src @ T[:3, :3].T + T[:3, 3] - dst, axis=1)
    return T, res < threshold_m


def ratio_matches(
    query: NDArray[np.float32], train: NDArray[np.float32], ratio: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Nearest-neighbour matches passing Lowe's ratio test between unit-norm descriptors.

    Args:
        query: (m, D) float32 descriptors.
        train: (n, D) float32 descriptors.
        ratio: accept when ``d1 < ratio * d2``.

    Returns:
        ``(query_index, train_index)`` of the accepted matches.
    """
    if query.shape[0] == 0 or train.shape[0] < 2:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    # Descriptors are unit norm: |a - b|^2 = 2 - 2 a.b ; float64 avoids cancellation near 0.
    sim = query.astype(np.float64) @ train.astype(np.float64).T
    d2 = np.maximum(2.0 - 2.0 * sim, 0.0)
    part = np.argpartition(d2, 1, axis=1)[:, :2]
    rows = np.arange(query.shape[0])
    a, b = d2[rows, part[:, 0]], d2[rows, part[:, 1]]
    first = np.where(a <= b, part[:, 0], part[:, 1])
    d1, dsecond = np.sqrt(np.minimum(a, b)), np.sqrt(np.maximum(a, b))
    ok = d1 < ratio * dsecond
    return rows[ok], first[ok]


class TopologicalMap:
    """Local maps, their transitions, and revisit recognition.

    Args:
        config: recognition parameters.
        first_frame: frame at which the first local map starts.
        T_world_map: (4, 4) pose of the first local map (identity by default).
        landmark_ids: initial landmarks of the first local map.
    """

    def __init__(
        self,
        config: TopologyConfig | None = None,
        first_frame: int = 0,
        T_world_map: ArrayLike | None = None,
        landmark_ids: ArrayLike = (),
    ) -> None:
        self.config = config or TopologyConfig()
        T = np.eye(4) if T_world_map is None else _as_pose(T_world_map)
        self._maps: list[LocalMap] = [
            LocalMap(
                0, int(first_frame), int(first_frame), np.unique(np.asarray(landmark_ids, dtype=np.int64)), T
            )
        ]
        self._edges: list[MapEdge] = []
        self._appearance: dict[int, _Appearance] = {}
        self._active = 0
        # Camera path (observe): the frames seen, in order, and the metres travelled up to each.
        self._path_frames: list[int] = []
        self._path_m: list[float] = []
        self._path_xyz: list[Array] = []
        self._camera: Array | None = None

    @property
    def active(self) -> LocalMap:
        """The active local map."""
        return self._maps[self._active]

    @property
    def maps(self) -> tuple[LocalMap, ...]:
        return tuple(self._maps)

    @property
    def edges(self) -> tuple[MapEdge, ...]:
        return tuple(self._edges)

    def observe(self, frame: int, landmark_ids: ArrayLike, camera_world: ArrayLike | None = None) -> None:
        """Record that the active map is active at ``frame`` and holds ``landmark_ids`` too; ``camera_world``
        ((3,) metres) extends the camera path that bounds a recognition's correction (``max_shift_m``)."""
        if camera_world is not None:
            c = np.asarray(camera_world, dtype=np.float64).reshape(3)
            step = float(np.linalg.norm(c - self._camera)) if self._camera is not None else 0.0
            self._path_frames.append(int(frame))
            self._path_m.append((self._path_m[-1] if self._path_m else 0.0) + step)
            self._path_xyz.append(c)
            self._camera = c
        m = self.active
        ids = np.union1d(m.landmark_ids, np.asarray(landmark_ids, dtype=np.int64))
        self._maps[self._active] = replace(m, last_frame=max(m.last_frame, int(frame)), landmark_ids=ids)

    def find_revisit(
        self, descriptors: ArrayLike, points_world: ArrayLike, exclude: tuple[int, ...] = ()
    ) -> RevisitMatch | None:
        """The closed local map shown by the current view, if any (see the module docstring).

        Args:
            descriptors: (m, D) float32 unit-norm descriptors of the landmarks matched now.
            points_world: (m, 3) their world positions now, metres.
            exclude: map ids not to consider.
        """
        cfg = self.config
        q = np.asarray(descriptors, dtype=np.float32)
        P = np.asarray(points_world, dtype=np.float64)
        if q.ndim != 2 or P.shape != (q.shape[0], 3):
            raise VisionSubmapsError(
                f"descriptors (m, D) and points_world (m, 3) expected, got {q.shape}, {P.shape}"
            )
        best: RevisitMatch | None = None
        for map_id, app in self._appearance.items():
            if map_id in exclude or map_id == self._active:
                continue
            qi, ti = ratio_matches(q, app.descriptors, cfg.ratio)
            if qi.size < cfg.min_matches:
                continue
            T, inl = ransac_rigid(
                P[qi], app.points_world[ti], cfg.inlier_threshold_m, cfg.ransac_iterations, cfg.seed
            )
            n_in = int(inl.sum())
            if n_in < cfg.min_inliers or n_in < cfg.min_inlier_ratio * qi.size:
                continue
            shift, bound = self._correction(T, map_id)
            if shift > bound:
                logger.debug(
                    "map %d: %d inliers but the fit moves the camera %.2f m (at most %.2f m): another place",
                    map_id, n_in, shift, bound,
                )  # fmt: skip
                continue
            res = P[qi[inl]] @ T[:3, :3].T + T[:3, 3] - app.points_world[ti[inl]]
            rmse = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
            if best is None or n_in > best.n_inliers:
                best = RevisitMatch(map_id, int(qi.size), n_in, rmse, T, qi[inl], app.ids[ti[inl]])
        return best

    def _correction(self, T_stored_now: Array, map_id: int) -> tuple[float, float]:
        """How far a recognition of ``map_id`` would move the camera, and how far odometry can have drifted
        since that map was last active (metres; infinite bound without a camera path or with the test off)."""
        cfg = self.config
        if self._camera is None or cfg.max_shift_m <= 0.0:
            return 0.0, math.inf
        c = self._camera
        shift = float(np.linalg.norm(T_stored_now[:3, :3] @ c + T_stored_now[:3, 3] - c))
        k = bisect.bisect_right(self._path_frames, self._maps[map_id].last_frame)  # frames up to last_frame
        since = self._path_m[-1] - (self._path_m[k - 1] if k else 0.0)
        return shift, cfg.max_shift_m + cfg.max_shift_per_m * since

    def _crossing(self, frame: int) -> tuple[Array, Array] | None:
        """Where the camera was at ``frame`` and its unit direction of travel over the half metre before and
        after it (None without a camera path, or when it did not move that far)."""
        if not self._path_frames or frame < self._path_frames[0]:
            return None
        path_xyz = getattr(self, "_path_xyz", None)  # absent in a checkpoint of an older version
        if not path_xyz or len(path_xyz) != len(self._path_frames):
            return None
        k = bisect.bisect_right(self._path_frames, frame) - 1
        m = self._path_m[k]
        a = bisect.bisect_left(self._path_m, m - DOOR_CHORD_M)
        b = min(bisect.bisect_left(self._path_m, m + DOOR_CHORD_M), len(self._path_m) - 1)
        d = path_xyz[b] - path_xyz[a]
        n = float(np.linalg.norm(d))
        return (path_xyz[k], d / n) if n >= DOOR_CHORD_M else None

    def find_door_revisit(self, entered_frame: int, exclude: tuple[int, ...] = ()) -> RevisitMatch | None:
        """The closed map the camera walks back into through the door it left it by, if any.

        A door joins exactly two areas. If the active map B was entered from map A through a door at ``c``,
        crossed in direction ``d``, then a crossing out of B at ``c'`` in direction ``d'`` with ``c'`` close to
        ``c`` and ``d'`` against ``d`` is the same door walked back: the camera is in A again. Close means within
        what odometry can have drifted since that crossing (the bound of the landmark recognition,
        ``max_shift_m + max_shift_per_m x`` metres travelled since; the door is a place, not a view); against
        means more than 120° apart (a door is crossed roughly across its wall, each way). The crossings are
        the camera positions at the frames the area detector dated the entries at.

        Used when the landmarks do not recognise A (:meth:`find_revisit` first): walking back into a room, the
        camera faces the walls it had its back to on the way out. The re-entered map keeps the current pose
        (no landmark fit, identity transform). Of several doors into B that match, the nearest (relative to its
        bound) is taken; an entry by recognition (edge kind "recognised") was not at a door and is skipped.
        """
        cfg = self.config
        now = self._crossing(entered_frame) if entered_frame >= 0 and cfg.max_shift_m > 0.0 else None
        if now is None:
            return None
        c_now, d_now = now
        best: tuple[float, float, MapEdge] | None = None
        for e in self._edges:
            if e.to_id != self._active or e.from_id in exclude or e.from_id == self._active:
                continue
            if e.kind == RECOGNISED_EVENT:  # recognised somewhere inside the area, not at a door
                continue
            then = self._crossing(e.entered_frame)
            if then is None:
                continue
            c, d = then
            k = bisect.bisect_right(self._path_frames, e.entered_frame)
            since = self._path_m[-1] - (self._path_m[k - 1] if k else 0.0)
            bound = cfg.max_shift_m + cfg.max_shift_per_m * since
            dist = float(np.linalg.norm(c_now - c))
            if (
                dist <= bound
                and float(d_now @ d) <= DOOR_AGAINST_COS
                and (best is None or dist / bound < best[0])
            ):
                best = (dist / bound, dist, e)
        if best is None:
            return None
        _, dist, e = best
        logger.info(
            "frame %d: back through the door of frame %d into local map %d (%.0f %% of the drift bound away)",
            entered_frame, e.entered_frame, e.from_id, 100 * best[0],
        )  # fmt: skip
        empty = np.zeros(0, dtype=np.int64)
        return RevisitMatch(e.from_id, 0, 0, dist, np.eye(4), empty.astype(np.intp), empty, e.entered_frame)

    def transition(
        self,
        frame: int,
        closed_landmark_ids: ArrayLike,
        closed_descriptors: ArrayLike,
        closed_points_world: ArrayLike,
        new_landmark_ids: ArrayLike,
        current_descriptors: ArrayLike,
        current_points_world: ArrayLike,
        T_world_new: ArrayLike,
        exclude: tuple[int, ...] = (),
        recognition: bool = False,
        entered_frame: int = -1,
    ) -> TransitionEvent:
        """Close the active map and enter a new or a revisited one (call on every detected new area).

        Args:
            frame: transition frame.
            closed_landmark_ids: (c,) int64 landmarks leaving with the closed map.
            closed_descriptors: (c, D) float32 their descriptors (the map's appearance for later revisits).
            closed_points_world: (c, 3) their world positions, metres.
            new_landmark_ids: (k,) int64 landmarks of the new area (the detector's new cluster).
            current_descriptors: (m, D) float32 descriptors of the landmarks matched in this frame.
            current_points_world: (m, 3) their world positions, metres.
            T_world_new: (4, 4) pose given to a newly created map (e.g. the camera pose now).
            exclude: closed maps not to consider for a revisit (besides the map being closed).
            recognition: the active map is a young map being recognised as a closed one (see
                :class:`MapEdge`); a revisit is then recorded with the edge kind "recognised".
            entered_frame: the detector's dating of the entry into the area (``frame`` when negative).

        Returns:
            The :class:`TransitionEvent`; ``active`` is updated.
        """
        closed = self.active
        c_ids = np.asarray(closed_landmark_ids, dtype=np.int64).reshape(-1)
        c_desc = np.asarray(closed_descriptors, dtype=np.float32)
        c_pts = np.asarray(closed_points_world, dtype=np.float64)
        if c_desc.shape[0] != c_ids.size or c_pts.shape != (c_ids.size, 3):
            raise VisionSubmapsError(
                "closed_landmark_ids, closed_descriptors and closed_points_world disagree in length"
            )
        new_ids = np.asarray(new_landmark_ids, dtype=np.int64).reshape(-1)
        self._store_appearance(closed.id, c_ids, c_desc, c_pts)
        kept = np.setdiff1d(closed.landmark_ids, new_ids)
        self._maps[closed.id] = replace(closed, last_frame=int(frame), landmark_ids=np.union1d(kept, c_ids))
        match = self.find_revisit(current_descriptors, current_points_world, exclude=(closed.id, *exclude))
        if match is None and not recognition:
            match = self.find_door_revisit(int(entered_frame), exclude=exclude)
        if match is not None:
            target = self._maps[match.map_id]
            grown = np.union1d(target.landmark_ids, new_ids)
            self._maps[match.map_id] = replace(target, last_frame=int(frame), landmark_ids=grown)
            # The revisited map's frame expressed in the current world estimate: p_now = T_stored_now^-1 p_stored.
            T_now_map = np.linalg.inv(match.T_stored_now) @ target.T_world_map
            T_from_to = np.linalg.inv(closed.T_world_map) @ T_now_map
            kind = RECOGNISED_EVENT if recognition else "revisit"
            self._edges.append(
                MapEdge(closed.id, match.map_id, T_from_to, int(frame), kind, int(entered_frame))
            )
            self._active = match.map_id
            logger.info(
                "frame %d: re-entered local map %d (%d inliers)", frame, match.map_id, match.n_inliers
            )
            return TransitionEvent(int(frame), "revisit", closed.id, match.map_id, match)
        T_new = _as_pose(T_world_new)
        new_id = len(self._maps)
        self._maps.append(LocalMap(new_id, int(frame), int(frame), np.unique(new_ids), T_new))
        self._edges.append(
            MapEdge(
                closed.id,
                new_id,
                np.linalg.inv(closed.T_world_map) @ T_new,
                int(frame),
                "new",
                int(entered_frame),
            )
        )
        self._active = new_id
        logger.info("frame %d: new local map %d", frame, new_id)
        return TransitionEvent(int(frame), "new", closed.id, new_id, None)

    def _store_appearance(
        self, map_id: int, ids: NDArray[np.int64], desc: NDArray[np.float32], pts: Array
    ) -> None:
        old = self._appearance.get(map_id)
        if old is not None:
            keep = ~np.isin(old.ids, ids)
            ids = np.concatenate([old.ids[keep], ids])
            desc = np.concatenate([old.descriptors[keep], desc])
            pts = np.concatenate([old.points_world[keep], pts])
        self._appearance[map_id] = _Appearance(ids, desc, pts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``local_maps.json``): maps with frames, landmark counts and poses; edges."""
        return {
            "active_map": self._active,
            "local_maps": [
                {
                    "id": m.id,
                    "first_frame": m.first_frame,
                    "last_frame": m.last_frame,
                    "n_landmarks": int(m.landmark_ids.size),
                    "T_world_map": m.T_world_map.tolist(),
                }
                for m in self._maps
            ],
            "edges": [
                {
                    "from": e.from_id,
                    "to": e.to_id,
                    "frame": e.frame,
                    "kind": e.kind,
                    "entered_frame": e.entered_frame,
                    "T_from_to": e.T_from_to.tolist(),
                }
                for e in self._edges
            ],
        }


def _as_pose(T: ArrayLike) -> Array:
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)) or not math.isclose(float(M[3, 3]), 1.0):
        raise VisionSubmapsError(f"expected a finite 4x4 homogeneous transform, got shape {M.shape}")
    return M


__all__ = [
    "LocalMap",
    "MapEdge",
    "RevisitMatch",
    "TopologicalMap",
    "TransitionEvent",
    "ransac_rigid",
    "ratio_matches",
]

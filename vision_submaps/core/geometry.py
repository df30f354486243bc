"""Rigid-body geometry shared by every stage: SO(3)/SE(3) maps, quaternions and pose helpers.

Conventions (written once for the whole package):
    * ``T_a_b`` is a 4x4 homogeneous transform that maps a point expressed in frame ``b`` into frame ``a``:
      ``p_a = T_a_b @ p_b``. So ``T_world_cam`` is the camera's pose in the world.
    * Camera frames follow OpenCV: x right, y down, z forward (optical axis).
    * Quaternions are stored ``(x, y, z, w)`` where a name says ``quat_xyzw`` (TUM order) and
      ``(w, x, y, z)`` where it says ``quat_wxyz`` (EuRoC order).
    * Everything here is float64.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def skew(v: ArrayLike) -> Array:
    """Cross-product matrix ``[v]x`` of a 3-vector, so that ``skew(a) @ b == cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=np.float64).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_exp(phi: ArrayLike) -> Array:
    """Rotation matrix of the rotation vector ``phi`` (3,), radians (Rodrigues' formula)."""
    phi = np.asarray(phi, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(phi))
    K = skew(phi)
    if theta < 1e-8:
        # Second-order Taylor expansion keeps the result orthonormal to machine precision near zero.
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(theta) / theta * K + (1.0 - np.cos(theta)) / theta**2 * K @ K


def so3_log(R: ArrayLike) -> Array:
    """Rotation vector (3,) of the rotation matrix ``R`` (3, 3); the inverse of :func:`so3_exp`."""
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    cos_theta = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos_theta))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * w
    if np.pi - theta < 1e-6:
        # Near pi the antisymmetric part vanishes; recover the axis from the symmetric part.
        B = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / max(axis[k], 1e-12)
        axis /= np.linalg.norm(axis)
        return theta * axis
    return theta / (2.0 * np.sin(theta)) * w


def se3(R: ArrayLike, t: ArrayLike) -> Array:
    """4x4 transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def se3_inverse(T: ArrayLike) -> Array:
    """Inverse of a rigid transform (4, 4) without a general matrix inverse."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    return se3(R.T, -R.T @ T[:3, 3])


def transform_points(T_a_b: ArrayLike, points_b: ArrayLike) -> Array:
    """Apply ``T_a_b`` (4, 4) to points (N, 3) given in frame b; returns (N, 3) in frame a."""
    T = np.asarray(T_a_b, dtype=np.float64)
    P = np.asarray(points_b, dtype=np.float64).reshape(-1, 3)
    return P @ T[:3, :3].T + T[:3, 3]


def quat_xyzw_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix of a unit quaternion given as ``(x, y, z, w)``; the quaternion is normalised first."""
    x, y, z, w = np.asarray(q, dtype=np.float64).reshape(4) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_xyzw(R: ArrayLike) -> Array:
    """Unit quaternion ``(x, y, z, w)`` with ``w >= 0`` of a rotation matrix (3, 3)."""
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    # Shepperd's method: pick the largest of the four squared components for numerical stability.
    tr = np.trace(R)
    candidates = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s])
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s])
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def is_rotation(R: ArrayLike, tol: float = 1e-6) -> bool:
    """True when ``R`` is a 3x3 finite orthonormal matrix with determinant +1 (within ``tol``)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.allclose(R @ R.T, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol)

"""Renderer of the synthetic indoor worlds: planar textured quads, homography warping and a z-buffer.

Every surface of a world (wall, floor, ceiling, furniture face) is a planar rectangle carrying a texture.
Wall decorations are painted into the wall textures; furniture is a textured box. For a rectangle with
texture origin ``O``, unit axes ``U`` (right) and ``V`` (down) and ``s`` texels per metre, a texel centre
``(a, b)`` sits at the world point ``O + U (a + 0.5) / s + V (b + 0.5) / s``. In a camera with rotation
``R``, translation ``t`` and intrinsics ``K`` the texture-to-image map is the homography

    H = K [R U, R V, R O + t] diag-ish(1/s ...)                                     (pinhole projection)

which ``cv2.warpPerspective`` applies exactly (bilinear, sub-pixel). Because the map is projective, the
inverse depth of a plane is affine in pixel coordinates, ``1/z = g . (x, y, 1)`` with
``g = K^-T n / (n . p0)`` for the plane ``n . p = n . p0`` in camera coordinates; a per-pixel inverse-depth
buffer resolves visibility between rectangles. Large rectangles are cut into tiles so each tile can pick
its own mip level (``cv2.pyrDown`` pyramid, with the level-L texel ``a`` at level-0 texel ``2^L a``) and
avoid aliasing when minified; rectangles are clipped against the near plane before projecting.

The renderer is deterministic: textures come from the world seed, image noise from ``(seed, frame)``.
:mod:`vision_submaps.synthetic.scene` builds the tiles and texture pyramids this module draws.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.geometry import se3_inverse

from .camera import CameraConfig
from .scene import RenderConfig, Scene, Texture, build_scene, decoration_art

# RenderConfig, Scene, build_scene and decoration_art live in scene.py; importing them from here still works.
__all__ = [
    "RENDER_VERSION",
    "RenderConfig",
    "Scene",
    "build_scene",
    "decoration_art",
    "project_points",
    "render_stereo_pair",
    "render_view",
]

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: Bumped whenever rendering changes pixels, so cached sequences are re-rendered.
RENDER_VERSION = 3  # 2, 3: a stride keeps the full-rate frames (exposure adaptation, then image noise)


# ------------------------------------------------------------------------------------------------- rendering


def _clip_near(poly: Array, near: float) -> Array:
    """Sutherland-Hodgman clip of a polygon (M, 3) in camera coordinates against z >= near."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


def project_points(points_w: Array, T_world_cam: Array, cam: CameraConfig) -> tuple[Array, Array]:
    """Project world points into a camera.

    Args:
        points_w: (N, 3) world points, metres.
        T_world_cam: (4, 4) camera pose (OpenCV camera axes).
        cam: intrinsics (``focal_px``, principal point).

    Returns:
        ``(uv, z)``: (N, 2) float64 pixel coordinates (pixel centres at integers) and (N,) float64 depth along
        the optical axis in metres; points with ``z <= 0`` are behind the camera and their ``uv`` is meaningless.
    """
    P = np.asarray(points_w, np.float64).reshape(-1, 3)
    T_cam_world = se3_inverse(T_world_cam)
    Pc = P @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([cam.focal_px * Pc[:, 0] / z + cam.cx, cam.focal_px * Pc[:, 1] / z + cam.cy], axis=1)
    return uv, z


def render_view(
    scene: Scene, T_world_cam: Array, cam: CameraConfig
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Render one noiseless view.

    Args:
        scene: built with :func:`build_scene`.
        T_world_cam: (4, 4) float64 camera pose, OpenCV axes.
        cam: intrinsics and image size.

    Returns:
        ``(image, depth)``: image (H, W) uint8 grey or (H, W, 3) BGR uint8 (``scene.config.colour``), and depth
        (H, W) float32 along the optical axis in metres (``inf`` where no surface is seen).
    """
    view = _start_view(scene, T_world_cam, cam)
    cc = scene.corners_w @ view.R.T + view.t  # (N, 4, 3) tile corners in camera coordinates
    for i in _tiles_in_view(scene, cc, np.asarray(T_world_cam, np.float64)[:3, 3], cam):
        _draw_tile(view, scene, i, cc[i])
    with np.errstate(divide="ignore"):
        depth = np.where(view.invz > 0, 1.0 / view.invz, np.inf).astype(np.float32)
    out = view.img[..., 0] if view.nch == 1 else view.img
    return out, depth


@dataclass
class _View:
    """What :func:`render_view` draws with: the camera, world-to-camera ``R``, ``t``, and the two buffers."""

    cam: CameraConfig
    R: Array  # (3, 3) rotation world -> camera
    t: Array  # (3,) translation world -> camera, metres
    K: Array  # (3, 3) intrinsics
    Kinv: NDArray[np.floating[Any]]  # (3, 3) their inverse
    near: float  # near clipping plane, metres
    nch: int  # image channels (1 grey, 3 BGR)
    gx: NDArray[np.float32]  # (H, W) column of every pixel
    gy: NDArray[np.float32]  # (H, W) row of every pixel
    img: NDArray[np.uint8]  # (H, W, nch) image being drawn
    invz: NDArray[np.float32]  # (H, W) inverse depth of what is drawn so far (0: nothing)


def _start_view(scene: Scene, T_world_cam: Array, cam: CameraConfig) -> _View:
    """Camera pose and intrinsics of one view, its pixel grid, and an empty image and inverse-depth buffer."""
    cfg = scene.config
    W, H = cam.width, cam.height
    K = cam.K
    T_cw = se3_inverse(np.asarray(T_world_cam, np.float64))
    nch = 3 if cfg.colour else 1
    img = np.full((H, W, nch), cfg.background_dn, np.uint8)
    invz = np.zeros((H, W), np.float32)
    grid = scene._grids.get((W, H))
    if grid is None:
        gy, gx = np.mgrid[0:H, 0:W].astype(np.float32)
        grid = (gx, gy)
        scene._grids[(W, H)] = grid
    gx, gy = grid
    Kinv = np.linalg.inv(K)
    return _View(cam, T_cw[:3, :3], T_cw[:3, 3], K, Kinv, cfg.near_m, nch, gx, gy, img, invz)


def _tiles_in_view(scene: Scene, cc: Array, centre_w: Array, cam: CameraConfig) -> NDArray[np.intp]:
    """Tiles that may be seen, nearest first: vectorised culling of back faces, tiles behind the near plane
    and tiles entirely outside a frustum side (``cc``: (N, 4, 3) corners in camera coordinates)."""
    W, H = cam.width, cam.height
    f = cam.focal_px
    front = np.einsum("ij,ij->i", scene.normal_w, centre_w - scene.corners_w[:, 0]) > 1e-9
    z = cc[..., 2]
    x, y = cc[..., 0], cc[..., 1]
    keep = front & np.any(z >= scene.config.near_m, axis=1)
    keep &= ~np.all(f * x + (cam.cx + 0.5) * z < 0, axis=1)
    keep &= ~np.all(f * x - (W - 0.5 - cam.cx) * z > 0, axis=1)
    keep &= ~np.all(f * y + (cam.cy + 0.5) * z < 0, axis=1)
    keep &= ~np.all(f * y - (H - 0.5 - cam.cy) * z > 0, axis=1)
    idx = np.nonzero(keep)[0]
    # Front to back, so that fewer pixels are written twice.
    return idx[np.argsort(np.linalg.norm(cc[idx].mean(axis=1), axis=1))]


def _draw_tile(view: _View, scene: Scene, i: int, cc_i: Array) -> None:
    """Draw tile ``i`` (corners ``cc_i`` (4, 3) in camera coordinates) where it is nearer than what is drawn."""
    poly = _clip_near(cc_i, view.near)
    if len(poly) < 3:
        return
    box = _pixel_box(view.cam, poly)
    if box is None:
        return
    x0, y0, x1, y1 = box
    # Inverse depth is affine over the tile, so its largest value is at a vertex: skip tiles entirely
    # behind what is already drawn (front-to-back order makes this catch most hidden tiles).
    if float(np.max(1.0 / poly[:, 2])) < float(view.invz[y0:y1, x0:x1].min()):
        return
    tex = scene.textures[int(scene.tex_index[i])]
    R, t = view.R, view.t
    Oc = R @ scene.origin_w[i] + t
    Uc = R @ scene.u_w[i]
    Vc = R @ scene.v_w[i]
    nc = R @ scene.uxv_w[i]
    A = np.column_stack([Uc, Vc, Oc])
    d = float(nc @ Oc)
    if abs(d) < 1e-12:
        return  # the plane passes through the camera centre: seen edge-on
    level = _mip_level(tex, nc, cc_i.mean(axis=0), view.cam.focal_px)
    warped = _warp_texture(tex, level, view.K @ A, box)
    m, iz = _coverage(view, A, scene.uv_bounds[i], box)
    if tex.has_holes:
        m &= warped[..., -1] >= 128
    np.copyto(view.img[y0:y1, x0:x1], warped[..., : view.nch], where=m[..., None])
    np.copyto(view.invz[y0:y1, x0:x1], iz, where=m)


def _pixel_box(cam: CameraConfig, poly: Array) -> tuple[int, int, int, int] | None:
    """Pixel bounds ``(x0, y0, x1, y1)`` (one pixel of margin, clipped to the image) of a polygon (M, 3) in
    front of the camera, or None when it lies outside the image."""
    f = cam.focal_px
    px = np.stack([f * poly[:, 0] / poly[:, 2] + cam.cx, f * poly[:, 1] / poly[:, 2] + cam.cy], axis=1)
    x0 = max(0, int(np.floor(px[:, 0].min())) - 1)
    y0 = max(0, int(np.floor(px[:, 1].min())) - 1)
    x1 = min(cam.width, int(np.ceil(px[:, 0].max())) + 2)
    y1 = min(cam.height, int(np.ceil(px[:, 1].max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _mip_level(tex: Texture, nc: Array, pc: Array, f: float) -> int:
    """Mip level from the texel footprint at the tile centre ``pc`` (camera coordinates, plane normal ``nc``):
    s * r / (f * sqrt(cos)) texels per pixel."""
    r = float(np.linalg.norm(pc))
    cosang = max(abs(float(nc @ pc)) / max(r, 1e-9), 0.05)
    texels_per_px = tex.texels_per_m * r / (f * np.sqrt(cosang))
    return int(np.clip(np.floor(np.log2(max(texels_per_px, 1e-9)) + 0.3), 0, len(tex.levels) - 1))


def _warp_texture(tex: Texture, level: int, KA: Array, box: tuple[int, int, int, int]) -> NDArray[np.uint8]:
    """Mip level ``level`` of ``tex`` warped into the pixel box (``KA``: ``K`` times the plane's texture axes and
    origin in camera coordinates); (h, w, C) with the last channel alpha."""
    x0, y0, x1, y1 = box
    src = tex.levels[level]
    s = tex.texels_per_m
    k = float(2**level)
    M = np.array([[k / s, 0.0, 0.5 / s], [0.0, k / s, 0.5 / s], [0.0, 0.0, 1.0]])
    Hm = KA @ M
    Hm = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) @ Hm
    warped = cv2.warpPerspective(
        src, Hm, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    if warped.ndim == 2:
        warped = warped[..., None]
    return warped


def _coverage(
    view: _View, A: Array, uv_bounds: Array, box: tuple[int, int, int, int]
) -> tuple[NDArray[np.bool_], NDArray[np.float32]]:
    """Pixels of the box where the tile is seen in front of what is drawn, and the tile's inverse depth there.

    Coverage is decided per pixel centre in texture space (not by rasterising the projected polygon), so
    surfaces meeting along an edge leave no cracks and never stick out past each other. With
    P = A^-1 K^-1, P (x, y, 1) = (u, v, 1) / z for the plane point seen at pixel (x, y): the third
    component is the inverse depth, and the bounds test needs no division.
    """
    x0, y0, x1, y1 = box
    # float32 per pixel is ample: texture coordinates need ~0.1 mm, inverse depth ~1e-4 relative.
    P = (np.linalg.inv(A) @ view.Kinv).astype(np.float32)
    bx, by = view.gx[y0:y1, x0:x1], view.gy[y0:y1, x0:x1]
    iz = P[2, 0] * bx + P[2, 1] * by + P[2, 2]
    un = P[0, 0] * bx + P[0, 1] * by + P[0, 2]
    vn = P[1, 0] * bx + P[1, 1] * by + P[1, 2]
    u0, u1, v0, v1 = (np.float32(v) for v in uv_bounds)
    m = iz > view.invz[y0:y1, x0:x1]
    m &= un >= u0 * iz
    m &= un <= u1 * iz
    m &= vn >= v0 * iz
    m &= vn <= v1 * iz
    return m, iz


def _vignette(scene: Scene, W: int, H: int) -> NDArray[np.float32]:
    key = (-W, -H)
    v = scene._grids.get(key)
    if v is None:
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
        rr = ((xx - (W - 1) / 2) ** 2 + (yy - (H - 1) / 2) ** 2) / (((W - 1) / 2) ** 2 + ((H - 1) / 2) ** 2)
        v = ((1.0 - scene.config.vignetting * rr).astype(np.float32), np.zeros(0, np.float32))
        scene._grids[key] = v
    return v[0]


def _photometric(
    img: NDArray[np.uint8], gain: float, scene: Scene, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """Apply exposure gain, vignetting and Gaussian noise; returns uint8 of the same shape."""
    H, W = img.shape[:2]
    vig = _vignette(scene, W, H) * np.float32(gain)
    if img.ndim == 3:
        vig = vig[..., None]
    noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(scene.config.noise_sigma_dn)
    out = img.astype(np.float32) * vig + noise
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def render_stereo_pair(
    scene: Scene,
    T_world_leftcam: Array,
    cam: CameraConfig | None = None,
    gain: float = 1.0,
    seed: int = 0,
    noise: bool = True,
) -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float32]]:
    """Render a rectified stereo pair from the left camera's pose.

    The right camera sits ``cam.baseline_m`` along the left camera's +x axis with the same orientation and
    intrinsics, so a point at depth Z appears with disparity ``focal_px * baseline_m / Z`` pixels.

    Args:
        scene: built with :func:`build_scene`.
        T_world_leftcam: (4, 4) float64 pose of the left camera (OpenCV axes).
        cam: the stereo camera (default :class:`~vision_submaps.synthetic.world.CameraConfig`).
        gain: exposure gain applied to both images (1 = as textured).
        seed: seed of the image noise (use a different one per frame).
        noise: False gives noiseless images without vignetting (for exact tests).

    Returns:
        ``(left, right, depth)``: left and right images (H, W) uint8 grey or (H, W, 3) BGR, and the left
        camera's depth (H, W) float32 along its optical axis, metres (``inf`` where nothing is seen).
    """
    cam = cam or CameraConfig()
    T_wl = np.asarray(T_world_leftcam, np.float64)
    left, depth = render_view(scene, T_wl, cam)
    right, _ = render_view(scene, T_wl @ cam.T_left_right, cam)
    if noise:
        rng = np.random.default_rng([seed, 1234])
        left = _photometric(left, gain, scene, rng)
        right = _photometric(right, gain * scene.config.right_gain, scene, rng)
    return left, right, depth

"""Scene building for the renderer: a world's surfaces as textured tiles, and the render settings.

Every surface of a world (wall, floor, ceiling, furniture face) becomes a planar rectangle carrying a texture;
wall decorations are painted into the wall textures and furniture is a textured box. Rectangles are cut into
tiles of at most ``RenderConfig.tile_m`` so each tile can pick its own mip level when drawn, and every texture
is stored as a ``cv2.pyrDown`` pyramid. Textures come from the world seed, so a scene is the same every time
it is built. :mod:`vision_submaps.synthetic.render` draws the tiles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vision_submaps.core.errors import ConfigError

from . import textures
from .world import SIDES, Decoration, World, furniture_box, wall_frame

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RenderConfig:
    """Appearance and quality settings of the renderer."""

    colour: bool = False  # render BGR images; False renders 8-bit grey (what the pipeline uses)
    wall_texels_per_m: float = 200.0  # texture resolution of walls and furniture, texels per metre
    floor_texels_per_m: float = 100.0  # texture resolution of floors, texels per metre
    ceiling_texels_per_m: float = 60.0  # texture resolution of ceilings, texels per metre
    tile_m: float = 1.25  # largest tile side (walls: width); each tile chooses its own mip level, metres
    near_m: float = 0.05  # near clipping plane, metres
    noise_sigma_dn: float = 1.2  # std of the additive Gaussian image noise, digital numbers (0-255)
    vignetting: float = 0.12  # relative brightness loss in the image corners (0 = none)
    right_gain: float = 0.985  # brightness of the right camera relative to the left one
    background_dn: int = 110  # value of pixels that see no surface (there should be none in closed worlds)
    skirting_m: float = 0.08  # height of the dark skirting board along the bottom of walls, metres

    def __post_init__(self) -> None:
        positive = ("wall_texels_per_m", "floor_texels_per_m", "ceiling_texels_per_m", "tile_m", "near_m")
        for name in positive:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"render.{name} must be a positive number, got {getattr(self, name)!r}")
        checks = (
            ("noise_sigma_dn", 0.0 <= float(self.noise_sigma_dn) <= 100.0, "in [0, 100] grey levels"),
            ("vignetting", 0.0 <= float(self.vignetting) < 1.0, "in [0, 1)"),
            ("right_gain", 0.0 < float(self.right_gain) <= 10.0, "in (0, 10]"),
            ("background_dn", 0 <= int(self.background_dn) <= 255, "in [0, 255]"),
            ("skirting_m", 0.0 <= float(self.skirting_m) <= 1.0, "in [0, 1] m"),
        )
        for name, ok, what in checks:
            if not ok:
                raise ConfigError(f"render.{name} must be {what}, got {getattr(self, name)!r}")


@dataclass
class Texture:
    """A surface texture: its mip pyramid, resolution and whether it has transparent texels."""

    levels: list[NDArray[np.uint8]]  # mip pyramid, level 0 first; (H, W, C) with the last channel alpha
    texels_per_m: float
    has_holes: bool


@dataclass
class Scene:
    """A world turned into renderable tiles and texture pyramids (build once with :func:`build_scene`).

    Attributes:
        world: the world it was built from.
        config: the render settings it was built with.
        corners_w: (N, 4, 3) float64 tile corners in the world frame, metres (order: top-left, top-right,
            bottom-right, bottom-left in texture space).
        origin_w, u_w, v_w: (N, 3) float64 texture origin and unit texture axes of each tile's rectangle.
        normal_w: (N, 3) float64 front-face unit normal; a tile is seen only from the side it points to.
        tex_index: (N,) int texture of each tile.
        uv_bounds: (N, 4) float64 tile extent (u0, u1, v0, v1) in texture metres.
        uxv_w: (N, 3) float64 ``u x v`` of each tile (minus its front normal).
    """

    world: World
    config: RenderConfig
    textures: list[Texture]
    corners_w: Array
    origin_w: Array
    u_w: Array
    v_w: Array
    normal_w: Array
    tex_index: NDArray[np.int64]
    uv_bounds: Array
    uxv_w: Array
    _grids: dict[tuple[int, int], tuple[NDArray[np.float32], NDArray[np.float32]]] = field(
        default_factory=dict, repr=False
    )


class _Builder:
    def __init__(self, cfg: RenderConfig) -> None:
        self.cfg = cfg
        self.textures: list[Texture] = []
        self.tiles: list[
            tuple[Array, Array, Array, Array, Array, int, tuple[float, float, float, float]]
        ] = []

    def add_texture(self, bgra: NDArray[np.uint8], texels_per_m: float) -> int:
        if self.cfg.colour:
            img = bgra
        else:
            grey = cv2.cvtColor(np.ascontiguousarray(bgra[..., :3]), cv2.COLOR_BGR2GRAY)
            img = np.dstack([grey, bgra[..., 3]])
        levels = [np.ascontiguousarray(img)]
        while min(levels[-1].shape[:2]) >= 16:
            levels.append(cv2.pyrDown(levels[-1]))
        self.textures.append(Texture(levels, texels_per_m, bool(np.any(bgra[..., 3] < 255))))
        return len(self.textures) - 1

    def add_rect(
        self,
        origin: Array,
        u: Array,
        normal: Array,
        size_m: tuple[float, float],
        tex: int,
        pad_m: float = 1e-6,
        inner_pad_m: float = 0.001,
    ) -> None:
        """Add a rectangle ``origin + [0, w] u + [0, h] v`` (v = u x normal) cut into tiles.

        Tiles grow by ``pad_m`` at the rectangle's edges and by ``inner_pad_m`` between each other, so that
        rounding never leaves a pixel uncovered where two surfaces or tiles meet.
        """
        u = u / np.linalg.norm(u)
        normal = normal / np.linalg.norm(normal)
        v = np.cross(u, normal)
        w, h = size_m
        tile = self.cfg.tile_m
        # Vertical surfaces are seen at a similar distance from top to bottom: one tile row up to 3 m high.
        tile_v = max(tile, 3.0) if abs(normal[2]) < 0.5 else tile
        nu, nv = max(1, int(np.ceil(w / tile - 1e-9))), max(1, int(np.ceil(h / tile_v - 1e-9)))
        for i in range(nu):
            for j in range(nv):
                u0 = i * w / nu - (pad_m if i == 0 else inner_pad_m)
                u1 = (i + 1) * w / nu + (pad_m if i == nu - 1 else inner_pad_m)
                v0 = j * h / nv - (pad_m if j == 0 else inner_pad_m)
                v1 = (j + 1) * h / nv + (pad_m if j == nv - 1 else inner_pad_m)
                corners = np.array(
                    [origin + a * u + b * v for a, b in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))]
                )
                self.tiles.append((corners, origin.copy(), u, v, normal, tex, (u0, u1, v0, v1)))


def _rgba(img: NDArray[np.uint8], alpha: NDArray[np.uint8] | None = None) -> NDArray[np.uint8]:
    a = np.full(img.shape[:2], 255, np.uint8) if alpha is None else alpha
    return np.dstack([img, a])


def _paste(
    dst: NDArray[np.uint8], src: NDArray[np.uint8], x0: int, y0: int, alpha: NDArray[np.uint8] | None = None
) -> None:
    """Alpha-blend ``src`` (h, w, 3) into the BGR channels of ``dst`` (H, W, 3 or 4) at column x0, row y0."""
    h, w = src.shape[:2]
    H, W = dst.shape[:2]
    xa, ya, xb, yb = max(0, x0), max(0, y0), min(W, x0 + w), min(H, y0 + h)
    if xb <= xa or yb <= ya:
        return
    s = src[ya - y0 : yb - y0, xa - x0 : xb - x0].astype(np.float64)
    region = dst[ya:yb, xa:xb, :3].astype(np.float64)
    a = 1.0 if alpha is None else alpha[ya - y0 : yb - y0, xa - x0 : xb - x0, None].astype(np.float64) / 255.0
    dst[ya:yb, xa:xb, :3] = np.clip(a * s + (1 - a) * region, 0, 255).astype(np.uint8)


def decoration_art(
    deco: Decoration, width_px: int, height_px: int
) -> tuple[NDArray[np.uint8], NDArray[np.uint8] | None]:
    """Artwork (BGR (h, w, 3), optional alpha (h, w)) of a wall decoration, or a furniture front."""
    rng = np.random.default_rng(deco.seed)
    if deco.kind == "picture":
        return textures.framed_photo(width_px, height_px, deco.image or "astronaut", deco.colour, rng), None
    if deco.kind == "poster":
        return textures.poster(width_px, height_px, deco.colour, rng), None
    if deco.kind == "blob":
        return textures.blob(width_px, height_px, deco.colour, rng)
    if deco.kind == "clock":
        return textures.clock(width_px, height_px, deco.colour, rng)
    if deco.kind == "window":
        return textures.window(width_px, height_px, deco.colour, rng), None
    if deco.kind == "whiteboard":
        return textures.whiteboard(width_px, height_px, deco.colour, rng), None
    if deco.kind == "shelf":
        return textures.bookshelf(width_px, height_px, deco.colour, rng), None
    if deco.kind in ("cabinet", "desk"):
        return textures.cabinet(width_px, height_px, deco.colour, rng), None
    raise ConfigError(f"no artwork for decoration kind {deco.kind!r}")


def _wall_texture(world: World, area_i: int, side: str, cfg: RenderConfig) -> NDArray[np.uint8]:
    area = world.areas[area_i]
    wf = wall_frame(area, side)
    s = cfg.wall_texels_per_m
    W, H = int(round(wf.length_m * s)), int(round(wf.height_m * s))
    rng = np.random.default_rng([world.seed, area_i, SIDES.index(side), 1])
    img = textures.surface(area.wall.texture, W, H, area.wall.colour, rng, s)  # BGR; alpha added at the end
    sk = int(round(cfg.skirting_m * s))
    dark = tuple(int(0.45 * c) for c in area.wall.colour)
    img[H - sk :, :, :3] = textures.bgr((dark[0], dark[1], dark[2]))
    img[H - sk : H - sk + 2, :, :3] = np.clip(
        img[H - sk : H - sk + 2, :, :3].astype(int) + 40, 0, 255
    ).astype(np.uint8)
    casing = (90, 70, 55) if np.mean(area.wall.colour) > 120 else (225, 220, 210)
    for at, width, height in world.openings(area.name, side):
        u = wf.u_of(at)
        x0, x1 = int(round((u - width / 2) * s)), int(round((u + width / 2) * s))
        y_top = int(round((wf.height_m - height) * s))
        textures.door_frame(img, x0, x1, y_top, int(round(0.07 * s)), casing)
    # Light switches beside doors and power sockets along the skirting: small fittings every real wall has.
    free = np.ones(W, bool)
    for at, width, _ in world.openings(area.name, side):
        u = wf.u_of(at)
        x0, x1 = int(round((u - width / 2 - 0.25) * s)), int(round((u + width / 2 + 0.25) * s))
        free[max(0, x0) : max(0, x1)] = False
        xs = int(round((u + width / 2 + 0.18) * s))
        if xs < W - 0.1 * s:
            textures.wall_plate(img, xs, int(round((wf.height_m - 1.1) * s)), int(0.085 * s), "switch")
    for deco in world.decorations:
        if deco.area == area.name and deco.side == side and deco.is_furniture:
            u = wf.u_of(deco.at_m)
            free[
                max(0, int((u - deco.size_m[0] / 2 - 0.1) * s)) : max(
                    0, int((u + deco.size_m[0] / 2 + 0.1) * s)
                )
            ] = False
    step = rng.uniform(2.2, 3.2)
    for u in np.arange(rng.uniform(0.6, 1.6), wf.length_m - 0.4, step):
        xs = int(round(u * s))
        if free[min(W - 1, xs)]:
            textures.wall_plate(img, xs, int(round((wf.height_m - 0.3) * s)), int(0.08 * s), "socket")
    for deco in world.decorations:
        if deco.area != area.name or deco.side != side or deco.is_furniture:
            continue
        w, h = deco.size_m
        u = wf.u_of(deco.at_m)
        pw, ph = max(4, int(round(w * s))), max(4, int(round(h * s)))
        art, alpha = decoration_art(deco, pw, ph)
        x0 = int(round((u - w / 2) * s))
        y0 = int(round((wf.height_m - deco.z_m - h / 2) * s))
        # A soft shadow below and right of the item makes it stand off the wall a little.
        shadow = np.zeros((ph, pw, 3), np.uint8)
        sh_alpha = np.full((ph, pw), 60, np.uint8) if alpha is None else (alpha // 4)
        _paste(img, shadow, x0 + max(1, pw // 60), y0 + max(2, ph // 40), sh_alpha)
        _paste(img, art, x0, y0, alpha)
    alpha = np.full((H, W), 255, np.uint8)
    for at, width, height in world.openings(area.name, side):
        u = wf.u_of(at)
        x0, x1 = int(round((u - width / 2) * s)), int(round((u + width / 2) * s))
        y_top = int(round((wf.height_m - height) * s))
        alpha[y_top:, x0:x1] = 0
    return _rgba(img, alpha)


def build_scene(world: World, cfg: RenderConfig | None = None) -> Scene:
    """Draw every texture of ``world`` and cut its surfaces into tiles.

    Args:
        world: the loaded world.
        cfg: render settings (default :class:`RenderConfig`).

    Returns:
        A :class:`Scene` to pass to :func:`render_view` or :func:`render_stereo_pair`.
    """
    cfg = cfg or RenderConfig()
    b = _Builder(cfg)
    up = np.array([0.0, 0.0, 1.0])
    for ai, area in enumerate(world.areas):
        x0, y0, x1, y1 = area.box_m
        for side in SIDES:
            wf = wall_frame(area, side)
            tex = b.add_texture(_wall_texture(world, ai, side, cfg), cfg.wall_texels_per_m)
            b.add_rect(wf.origin, wf.u_axis, wf.inward, (wf.length_m, wf.height_m), tex)
        s = cfg.floor_texels_per_m
        rng = np.random.default_rng([world.seed, ai, 9])
        W, H = int(round((x1 - x0) * s)), int(round((y1 - y0) * s))
        floor = textures.surface(area.floor.texture, W, H, area.floor.colour, rng, s)
        tex = b.add_texture(_rgba(floor), s)
        b.add_rect(np.array([x0, y1, 0.0]), np.array([1.0, 0, 0]), up, (x1 - x0, y1 - y0), tex)
        s = cfg.ceiling_texels_per_m
        W, H = int(round((x1 - x0) * s)), int(round((y1 - y0) * s))
        ceil = textures.surface(area.ceiling.texture, W, H, area.ceiling.colour, rng, s)
        tex = b.add_texture(_rgba(ceil), s)
        b.add_rect(np.array([x0, y0, area.height_m]), np.array([1.0, 0, 0]), -up, (x1 - x0, y1 - y0), tex)
    s = cfg.wall_texels_per_m
    for deco in world.decorations:
        if not deco.is_furniture:
            continue
        corners, hh = furniture_box(world, deco)
        h = float(hh[0])
        w, d, _ = deco.size_m
        fl, fr, br, bl = (np.array([c[0], c[1], h]) for c in corners)
        ua = (fr - fl) / np.linalg.norm(fr - fl)
        n_in = (fl - bl) / np.linalg.norm(fl - bl)
        rng = np.random.default_rng(deco.seed + 1)
        art, _ = decoration_art(deco, int(round(w * s)), int(round(h * s)))
        b.add_rect(fl, ua, n_in, (w, h), b.add_texture(_rgba(art), s))
        side_col = tuple(int(0.85 * c) for c in deco.colour)
        side_col3 = (side_col[0], side_col[1], side_col[2])
        for origin, u, n in ((bl, n_in, -ua), (fr, -n_in, ua)):
            img = textures.plaster(int(round(d * s)), int(round(h * s)), side_col3, rng, s)
            b.add_rect(origin, u, n, (d, h), b.add_texture(_rgba(img), s))
        top = textures.plaster(int(round(w * s)), int(round(d * s)), deco.colour, rng, s)
        # Top face: u along the wall, v (= u x up) points from the front edge towards the wall.
        b.add_rect(fl, ua, up, (w, d), b.add_texture(_rgba(top), s))
    tiles = b.tiles
    return Scene(
        world=world,
        config=cfg,
        textures=b.textures,
        corners_w=np.array([t[0] for t in tiles]),
        origin_w=np.array([t[1] for t in tiles]),
        u_w=np.array([t[2] for t in tiles]),
        v_w=np.array([t[3] for t in tiles]),
        normal_w=np.array([t[4] for t in tiles]),
        tex_index=np.array([t[5] for t in tiles], dtype=np.int64),
        uv_bounds=np.array([t[6] for t in tiles]),
        uxv_w=np.cross(np.array([t[2] for t in tiles]), np.array([t[3] for t in tiles])),
    )

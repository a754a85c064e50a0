"""The static world of a scene: terrain, road, lane markings, barriers, roadside props.

Pure NumPy: every element is a :class:`Surface` (triangles, normals, texture
coordinates and a material description); :mod:`simgen.render` turns them into
pyrender meshes. World frame: z up, y along the road, x to the right (m).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from centerloc3d.scene import SceneConfig

# heights above the road plane (m): enough to avoid depth fighting at 200 m with a 24-bit depth buffer
ROAD_Z, MARK_Z = 0.01, 0.02


@dataclass
class Surface:
    """Triangles with one material.

    Attributes:
        positions: ``(V, 3)`` vertices (m).
        faces: ``(F, 3)`` vertex indices.
        normals: ``(V, 3)`` unit normals.
        uv: ``(V, 2)`` texture coordinates (repeat-wrapped), or None.
        color: rgba in [0, 1] (multiplied with the texture).
        texture: name of a procedural texture (``asphalt``, ``grass``, ``concrete``) or None.
        occluder: True when it can hide a vehicle (kept in the segmentation pass).
        roughness, metallic: PBR material parameters.
        closed: a closed solid with outward faces (its back faces are culled).
    """

    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    uv: np.ndarray | None = None
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    texture: str | None = None
    occluder: bool = False
    roughness: float = 0.9
    metallic: float = 0.0
    name: str = ""
    closed: bool = False


def quad(x0: float, x1: float, y0: float, y1: float, z: float, uv_scale: float | None = None, **kw) -> Surface:
    """A horizontal rectangle ``[x0, x1] x [y0, y1]`` at height ``z``, facing up."""
    pos = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float64)
    uv = None if uv_scale is None else pos[:, :2] / uv_scale
    return Surface(pos, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0.0, 1.0], (4, 1)), uv, **kw)


def quads(rects: np.ndarray, z: float, **kw) -> Surface:
    """Many horizontal rectangles ``(N, 4)`` rows ``(x0, x1, y0, y1)`` merged into one surface."""
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    x0, x1, y0, y1 = rects.T
    pos = np.stack([np.stack([x0, y0], -1), np.stack([x1, y0], -1), np.stack([x1, y1], -1), np.stack([x0, y1], -1)], 1)
    pos = np.concatenate([pos, np.full(pos.shape[:2] + (1,), z)], -1).reshape(-1, 3)
    base = 4 * np.arange(len(rects))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], 0)
    return Surface(pos, faces, np.tile([0.0, 0.0, 1.0], (len(pos), 1)), None, **kw)


# the six faces of a box: outward normal and 4 corners (x, y, z selectors: 0 = lo, 1 = hi), counter-clockwise from outside
_BOX_FACES = (
    ((1, 0, 0), ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1))),
    ((-1, 0, 0), ((0, 1, 0), (0, 0, 0), (0, 0, 1), (0, 1, 1))),
    ((0, 1, 0), ((1, 1, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1))),
    ((0, -1, 0), ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1))),
    ((0, 0, 1), ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))),
    ((0, 0, -1), ((0, 1, 0), (1, 1, 0), (1, 0, 0), (0, 0, 0))),
)
_BOX_SELECT = np.array([c for _, corners in _BOX_FACES for c in corners], dtype=bool)  # (24, 3)
_BOX_NORMALS = np.repeat(np.array([n for n, _ in _BOX_FACES], dtype=np.float64), 4, axis=0)  # (24, 3)
_BOX_TRIS = np.array([[4 * k, 4 * k + 1, 4 * k + 2] for k in range(6)] + [[4 * k, 4 * k + 2, 4 * k + 3] for k in range(6)])


def boxes_surface(lo, hi, **kw) -> Surface:
    """Axis-aligned boxes ``lo (N, 3)`` .. ``hi (N, 3)`` (m) as one flat-shaded closed surface (24 vertices each)."""
    lo = np.asarray(lo, dtype=np.float64).reshape(-1, 3)
    hi = np.asarray(hi, dtype=np.float64).reshape(-1, 3)
    pos = np.where(_BOX_SELECT[None], hi[:, None, :], lo[:, None, :]).reshape(-1, 3)
    faces = (_BOX_TRIS[None] + 24 * np.arange(len(lo))[:, None, None]).reshape(-1, 3)
    return Surface(pos, faces, np.tile(_BOX_NORMALS, (len(lo), 1)), None, closed=True, **kw)


def box_surface(lo, hi, **kw) -> Surface:
    """One axis-aligned box (see :func:`boxes_surface`)."""
    return boxes_surface([lo], [hi], **kw)


@dataclass
class World:
    """Everything static in a frame, plus the sky colours (top, horizon) as rgb in [0, 1]."""

    surfaces: list[Surface] = field(default_factory=list)
    sky_top: tuple = (0.35, 0.55, 0.85)
    sky_horizon: tuple = (0.75, 0.82, 0.9)


def build_world(scene: SceneConfig, y_range: tuple[float, float], rng: np.random.Generator, plate: bool = False) -> World:
    """The static world of ``scene`` between ``y_range`` (m), randomised by ``rng``.

    Terrain (grass or urban pavement) far beyond the road, carriageways with
    shoulders, lane markings (dashed between lanes of a carriageway, solid at
    its edges), barriers in medians and at the edges, trees or buildings,
    and a distant skyline.

    ``plate=True`` (a scene with ``background.plate``): an empty world, the
    real plate shows everything static and only the vehicles are rendered
    (``rng`` is not used).
    """
    if plate:
        return World(surfaces=[])
    road = scene.road
    y0, y1 = y_range
    lo, hi = road.extent_x
    surfaces: list[Surface] = []
    urban = road.terrain == "urban"
    ground_col = (0.55, 0.55, 0.55, 1) if urban else tuple(np.r_[np.array([0.33, 0.45, 0.22]) * rng.uniform(0.85, 1.15), 1])
    surfaces.append(quad(-600, 600, -50, y1 + 1500, 0.0, uv_scale=4.0, color=ground_col,
                         texture="concrete" if urban else "grass", name="terrain"))
    asphalt = tuple(np.r_[np.full(3, rng.uniform(0.55, 0.85)), 1.0])
    mk = road.markings
    white = (0.92, 0.92, 0.9, 1.0)
    dash_rects, solid_rects = [], []
    period = mk.dash_length + mk.gap_length
    phase = rng.uniform(0, period)
    ys = np.arange(y0 - 50 - phase, y1 + 400, period)
    for cw in road.carriageways:
        (left, right), lw = road.span(cw), road.width_of(cw)
        surfaces.append(quad(left - road.shoulder, right + road.shoulder, -50, y1 + 1500, ROAD_Z, uv_scale=3.0,
                             color=asphalt, texture="asphalt", name="road"))
        for x in (left, right):
            solid_rects.append((x - mk.line_width / 2, x + mk.line_width / 2, -50, y1 + 1500))
        for i in range(1, cw.lanes):
            x = left + i * lw
            dash_rects += [(x - mk.line_width / 2, x + mk.line_width / 2, y, y + mk.dash_length) for y in ys]
    surfaces.append(quads(np.array(solid_rects + dash_rects), MARK_Z, color=white, roughness=0.6, name="markings"))
    if road.barriers:
        spans = sorted(road.span(c) for c in road.carriageways)
        xs = [spans[0][0] - road.shoulder - 0.3, spans[-1][1] + road.shoulder + 0.3]
        xs += [0.5 * (a[1] + b[0]) for a, b in zip(spans, spans[1:]) if b[0] - a[1] > 0.6]
        xs = np.asarray(xs)
        rails_lo = np.stack([xs - 0.12, np.full_like(xs, -50.0), np.full_like(xs, 0.45)], -1)
        rails_hi = np.stack([xs + 0.12, np.full_like(xs, y1 + 1500), np.full_like(xs, 0.8)], -1)
        px, py = (a.ravel() for a in np.meshgrid(xs, np.arange(y0 - 20, y1 + 200, 4.0)))
        posts_lo = np.stack([px - 0.08, py, np.zeros_like(px)], -1)
        posts_hi = np.stack([px + 0.08, py + 0.16, np.full_like(px, 0.6)], -1)
        surfaces.append(boxes_surface(np.concatenate([rails_lo, posts_lo]), np.concatenate([rails_hi, posts_hi]),
                                      color=(0.7, 0.72, 0.75, 1), occluder=True, metallic=0.6, roughness=0.4, name="barriers"))
    surfaces += _props(lo - road.shoulder - 4, hi + road.shoulder + 4, y0, y1, urban, rng)
    return World(surfaces=surfaces,
                 sky_top=tuple(np.clip(np.array([0.35, 0.55, 0.85]) * rng.uniform(0.8, 1.1), 0, 1)),
                 sky_horizon=tuple(np.clip(np.array([0.78, 0.84, 0.9]) * rng.uniform(0.9, 1.05), 0, 1)))


def _props(x_left: float, x_right: float, y0: float, y1: float, urban: bool, rng) -> list[Surface]:
    """Trees (grass) or buildings (urban) beside the road, and a far skyline."""
    blocks = []
    for side, x_edge in ((-1, x_left), (1, x_right)):
        y = y0 - 30 + rng.uniform(0, 20)
        while y < y1 + 300:
            depth = rng.uniform(4, 12) if urban else rng.uniform(2, 5)
            width = rng.uniform(8, 25) if urban else depth
            height = rng.uniform(6, 25) if urban else rng.uniform(4, 12)
            gap = rng.uniform(2, 15) if urban else rng.uniform(3, 25)
            x_near = x_edge + side * rng.uniform(3, 15)
            x_far = x_near + side * depth
            blocks.append((min(x_near, x_far), max(x_near, x_far), y, y + width, height))
            y += width + gap
    surfaces = []
    colors = [(0.6, 0.55, 0.5, 1), (0.7, 0.68, 0.62, 1), (0.5, 0.5, 0.55, 1)] if urban else [(0.16, 0.3, 0.12, 1), (0.22, 0.36, 0.15, 1)]
    blocks = np.asarray(blocks).reshape(-1, 5)
    for k, col in enumerate(colors):
        mine = blocks[k::len(colors)]
        if len(mine):
            surfaces.append(boxes_surface(np.stack([mine[:, 0], mine[:, 2], np.zeros(len(mine))], -1),
                                          np.stack([mine[:, 1], mine[:, 3], mine[:, 4]], -1), color=col, occluder=True, name="props"))
    x = np.arange(-700, 700, 45.0)
    y = y1 + 700 + rng.uniform(0, 200, size=len(x))
    lo = np.stack([x, y, np.zeros_like(x)], -1)
    hi = np.stack([x + rng.uniform(20, 60, size=len(x)), y + rng.uniform(40, 80, size=len(x)), rng.uniform(10, 60, size=len(x))], -1)
    surfaces.append(boxes_surface(lo, hi, color=(0.55, 0.6, 0.65, 1), name="skyline"))
    return surfaces


def procedural_texture(name: str, rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """A tileable ``(size, size, 3)`` uint8 texture: ``asphalt``, ``grass`` or ``concrete``."""
    def tileable_noise(scale: int) -> np.ndarray:
        f = np.fft.fft2(rng.normal(size=(size, size)))
        fy, fx = np.meshgrid(np.fft.fftfreq(size), np.fft.fftfreq(size), indexing="ij")
        lowpass = np.exp(-(fx ** 2 + fy ** 2) * (size / scale) ** 2)
        out = np.real(np.fft.ifft2(f * lowpass))
        return (out - out.mean()) / (out.std() + 1e-9)

    fine, mid = tileable_noise(128), tileable_noise(16)
    if name == "asphalt":
        v = 0.42 + 0.05 * fine + 0.03 * mid
        img = np.stack([v, v, v * 1.02], -1)
    elif name == "grass":
        v = 0.8 + 0.12 * fine + 0.1 * mid
        img = np.stack([0.75 * v, v, 0.55 * v], -1)
    elif name == "concrete":
        v = 0.75 + 0.04 * fine + 0.05 * mid
        img = np.stack([v, v * 0.98, v * 0.95], -1)
    else:
        raise ValueError(f"unknown procedural texture {name!r}")
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)

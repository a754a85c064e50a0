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


def box_surface(lo, hi, **kw) -> Surface:
    """An axis-aligned box with flat-shaded faces (24 vertices)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    faces_def = [  # (normal, 4 corners as (x, y, z) selectors 0 = lo, 1 = hi), counter-clockwise seen from outside
        ((1, 0, 0), [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)]),
        ((-1, 0, 0), [(0, 1, 0), (0, 0, 0), (0, 0, 1), (0, 1, 1)]),
        ((0, 1, 0), [(1, 1, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)]),
        ((0, -1, 0), [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)]),
        ((0, 0, 1), [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]),
        ((0, 0, -1), [(0, 1, 0), (1, 1, 0), (1, 0, 0), (0, 0, 0)]),
    ]
    pos, nrm, faces = [], [], []
    for k, (n, corners) in enumerate(faces_def):
        for c in corners:
            pos.append([hi[i] if c[i] else lo[i] for i in range(3)])
            nrm.append(n)
        faces += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    return Surface(np.array(pos), np.array(faces), np.array(nrm, dtype=np.float64), None, closed=True, **kw)


def merge(surfaces: list[Surface]) -> Surface:
    """Concatenate surfaces that share the first one's material."""
    first = surfaces[0]
    offsets = np.cumsum([0] + [len(s.positions) for s in surfaces[:-1]])
    return Surface(
        np.concatenate([s.positions for s in surfaces]),
        np.concatenate([s.faces + o for s, o in zip(surfaces, offsets)]),
        np.concatenate([s.normals for s in surfaces]),
        None, first.color, first.texture, first.occluder, first.roughness, first.metallic, first.name,
        all(s.closed for s in surfaces))


@dataclass
class World:
    """Everything static in a frame, plus the sky colours (top, horizon) as rgb in [0, 1]."""

    surfaces: list[Surface] = field(default_factory=list)
    sky_top: tuple = (0.35, 0.55, 0.85)
    sky_horizon: tuple = (0.75, 0.82, 0.9)


def build_world(scene: SceneConfig, y_range: tuple[float, float], rng: np.random.Generator) -> World:
    """The static world of ``scene`` between ``y_range`` (m), randomised by ``rng``.

    Terrain (grass or urban pavement) far beyond the road, carriageways with
    shoulders, lane markings (dashed between lanes of a carriageway, solid at
    its edges), barriers in medians and at the edges, trees or buildings,
    and a distant skyline.
    """
    road = scene.road
    y0, y1 = y_range
    lo, hi = road.extent_x
    surfaces: list[Surface] = []
    urban = road.terrain == "urban"
    ground_col = (0.55, 0.55, 0.55, 1) if urban else tuple(np.r_[np.array([0.33, 0.45, 0.22]) * rng.uniform(0.85, 1.15), 1])
    surfaces.append(quad(-600, 600, -50, y1 + 1500, 0.0, uv_scale=4.0, color=ground_col,
                         texture="concrete" if urban else "grass", name="terrain"))
    asphalt = tuple(np.r_[np.full(3, rng.uniform(0.55, 0.85)), 1.0])
    lw, mk = road.lane_width, road.markings
    white = (0.92, 0.92, 0.9, 1.0)
    dash_rects, solid_rects = [], []
    period = mk.dash_length + mk.gap_length
    phase = rng.uniform(0, period)
    ys = np.arange(y0 - 50 - phase, y1 + 400, period)
    for cw in road.carriageways:
        left, right = cw.offset, cw.offset + cw.lanes * lw
        surfaces.append(quad(left - road.shoulder, right + road.shoulder, -50, y1 + 1500, ROAD_Z, uv_scale=3.0,
                             color=asphalt, texture="asphalt", name="road"))
        for x in (left, right):
            solid_rects.append((x - mk.line_width / 2, x + mk.line_width / 2, -50, y1 + 1500))
        for i in range(1, cw.lanes):
            x = left + i * lw
            dash_rects += [(x - mk.line_width / 2, x + mk.line_width / 2, y, y + mk.dash_length) for y in ys]
    surfaces.append(quads(np.array(solid_rects + dash_rects), MARK_Z, color=white, roughness=0.6, name="markings"))
    if road.barriers:
        spans = sorted((c.offset, c.offset + c.lanes * lw) for c in road.carriageways)
        xs = [spans[0][0] - road.shoulder - 0.3, spans[-1][1] + road.shoulder + 0.3]
        xs += [0.5 * (a[1] + b[0]) for a, b in zip(spans, spans[1:]) if b[0] - a[1] > 0.6]
        rails = [box_surface((x - 0.12, -50, 0.45), (x + 0.12, y1 + 1500, 0.8)) for x in xs]
        posts = [box_surface((x - 0.08, y, 0.0), (x + 0.08, y + 0.16, 0.6)) for x in xs for y in np.arange(y0 - 20, y1 + 200, 4.0)]
        surfaces.append(merge(rails + posts))
        surfaces[-1].color, surfaces[-1].occluder, surfaces[-1].metallic, surfaces[-1].roughness = (0.7, 0.72, 0.75, 1), True, 0.6, 0.4
        surfaces[-1].name = "barriers"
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
    for k, col in enumerate(colors):
        mine = [b for i, b in enumerate(blocks) if i % len(colors) == k]
        if mine:
            s = merge([box_surface((b[0], b[2], 0.0), (b[1], b[3], b[4])) for b in mine])
            s.color, s.occluder, s.name = col, True, "props"
            surfaces.append(s)
    far = [box_surface((x, y1 + 700 + rng.uniform(0, 200), 0.0), (x + rng.uniform(20, 60), y1 + 760 + rng.uniform(0, 200), rng.uniform(10, 60)))
           for x in np.arange(-700, 700, 45.0)]
    s = merge(far)
    s.color, s.name = (0.55, 0.6, 0.65, 1), "skyline"
    surfaces.append(s)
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

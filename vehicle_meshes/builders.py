"""Procedural vehicle meshes (trimesh, no downloads, no pyrender).

Local frame of a vehicle: length along +y (the front is at +y), width along x,
bottom at z = 0, centred at x = y = 0; metres. The ground-truth box is
``[-w/2, w/2] x [-l/2, l/2] x [0, h]``. Every builder keeps every vertex inside
that box and (for ``'shaped'``) touches all six of its faces, so the 2D and 3D
boxes of the rendered vehicle equal its label. :func:`pose_matrix` places the
local frame in the world at a :class:`simgen.traffic.Vehicle`'s centre and yaw.

Meshes are small (a few hundred triangles) because rendering is CPU-bound.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import trimesh

from centerloc3d.constants import VEHICLE_STYLES

from .types import check_vehicle_type

STYLES = VEHICLE_STYLES  # the names a scene's traffic.style may take

# (rgb, weight, metallic, roughness): a realistic body palette (white, black, grey, silver dominate)
CAR_PALETTE = (
    ((0.92, 0.92, 0.90), 0.26, 0.1, 0.35),  # white
    ((0.04, 0.04, 0.05), 0.20, 0.3, 0.30),  # black
    ((0.35, 0.36, 0.38), 0.15, 0.4, 0.35),  # grey
    ((0.70, 0.71, 0.73), 0.14, 0.7, 0.30),  # silver
    ((0.60, 0.05, 0.05), 0.08, 0.3, 0.35),  # red
    ((0.08, 0.18, 0.45), 0.08, 0.3, 0.35),  # blue
    ((0.06, 0.22, 0.12), 0.03, 0.3, 0.40),  # dark green
    ((0.55, 0.47, 0.35), 0.03, 0.3, 0.45),  # beige / brown
    ((0.85, 0.70, 0.10), 0.02, 0.2, 0.40),  # yellow
    ((0.85, 0.35, 0.05), 0.01, 0.2, 0.40),  # orange
)
BUS_PALETTE = (
    ((0.92, 0.92, 0.90), 0.35, 0.1, 0.40),  # white
    ((0.85, 0.70, 0.10), 0.20, 0.1, 0.40),  # yellow
    ((0.60, 0.08, 0.08), 0.15, 0.1, 0.40),  # red
    ((0.10, 0.25, 0.55), 0.15, 0.1, 0.40),  # blue
    ((0.10, 0.40, 0.20), 0.15, 0.1, 0.40),  # green
)
WINDOW = ((0.05, 0.07, 0.09, 1.0), 0.0, 0.08)
TYRE = ((0.05, 0.05, 0.05, 1.0), 0.0, 0.90)
TRIM = ((0.10, 0.10, 0.11, 1.0), 0.1, 0.70)
HEADLIGHT = ((0.95, 0.95, 0.88, 1.0), 0.2, 0.15)
TAILLIGHT = ((0.75, 0.04, 0.04, 1.0), 0.1, 0.25)

_EPS = 0.012  # m: inset of body panels so that trim parts reach the box faces without z-fighting
_WHEEL_SECTIONS = 12


@dataclass
class Part:
    """One coloured piece of a vehicle: a mesh in the local frame (m) and its PBR material."""

    mesh: trimesh.Trimesh
    color: tuple  # rgba, floats in [0, 1]
    metallic: float
    roughness: float
    name: str
    glow: float = 0.0  # lamps: the least shading factor of the part in the lambert shading (1: as bright as its colour)
    gloss: float = 0.0  # clear-coat paint: how much of an overcast sky its upward faces reflect (lambert shading; 0-1)


def _check_dims(dims) -> np.ndarray:
    d = np.asarray(dims, dtype=np.float64)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"dims must be (3,) = (l, w, h) metres, finite and > 0; got {d.shape} {d.ravel()[:3].tolist()}")
    return d


def body_color(rng: np.random.Generator, palette=CAR_PALETTE) -> tuple[tuple, float, float]:
    """``(rgba, metallic, roughness)``: a palette colour with a small jitter (+-0.03 per channel)."""
    weights = np.array([p[1] for p in palette])
    i = int(np.searchsorted(np.cumsum(weights), rng.uniform() * weights.sum(), side="right"))
    rgb, _, metallic, roughness = palette[min(i, len(palette) - 1)]
    jitter = rng.uniform(-0.03, 0.03, size=3)
    rgba = tuple(float(c) for c in np.clip(np.asarray(rgb) + jitter, 0.0, 1.0)) + (1.0,)
    return rgba, float(metallic), float(roughness)


def _part(mesh, material, name) -> Part:
    color, metallic, roughness = material
    return Part(mesh, tuple(float(c) for c in color), float(metallic), float(roughness), name)


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Copies of ``arrays`` that cannot be written (the cached unit meshes are shared by every vehicle)."""
    copies = tuple(np.array(a) for a in arrays)
    for a in copies:
        a.flags.writeable = False
    return copies


@functools.cache
def _unit_box() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (the corners of [0, 1]^3), faces and face normals of trimesh's box (read-only)."""
    box = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    return _read_only(box.vertices, box.faces, box.face_normals)


def _box(x0, x1, y0, y1, z0, z1) -> trimesh.Trimesh:
    """``trimesh.creation.box(bounds=...)``'s mesh (the same vertices, by the same arithmetic), built without
    its overhead: a shaped vehicle has 5-10 boxes and a frame dozens of vehicles."""
    vertices, faces, normals = _unit_box()
    lo = np.array([x0, y0, z0], dtype=np.float64)
    return trimesh.Trimesh(vertices * (np.array([x1, y1, z1], dtype=np.float64) - lo) + lo, faces.copy(),
                           face_normals=normals.copy(), process=False)


def _hexahedron(corners) -> trimesh.Trimesh:
    """A convex hexahedron from ``(8, 3)`` corners in box order: bottom quad 0-3, top quad 4-7 above it."""
    v = np.asarray(corners, dtype=np.float64)
    faces = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                      [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    mesh = trimesh.Trimesh(v, faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _frustum(bottom, top, z0, z1) -> trimesh.Trimesh:
    """Hexahedron between the rectangles ``bottom = (x0, x1, y0, y1)`` at ``z0`` and ``top`` at ``z1``."""
    def rect(r, z):
        x0, x1, y0, y1 = r
        return [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]
    return _hexahedron(rect(bottom, z0) + rect(top, z1))


def _panel(quad, outward, shrink=0.86, depth=0.004) -> trimesh.Trimesh:
    """A thin slab on a planar quad ``(4, 3)``: shrunk toward its centre, ``depth`` m each side of the plane."""
    q = np.asarray(quad, dtype=np.float64)
    g = q.mean(0)
    q = g + shrink * (q - g)
    n = np.cross(q[1] - q[0], q[3] - q[0])
    n = n / np.linalg.norm(n)
    if np.dot(n, outward) < 0:
        n = -n
    return _hexahedron(np.concatenate([q - depth * n, q + depth * n]))


@functools.cache
def _unit_cylinder() -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of trimesh's cylinder of radius 1 and height 1 (axis z, centred; read-only)."""
    mesh = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=_WHEEL_SECTIONS)
    return _read_only(mesh.vertices, mesh.faces)


def _wheel(x_center, y_center, radius, width) -> trimesh.Trimesh:
    """A cylinder with its axis along x, standing on z = 0: the unit cylinder scaled to ``radius`` and
    ``width``, turned a quarter about y (``(x, y, z) -> (z, y, -x)``) and moved onto the ground at
    ``(x_center, y_center)``."""
    unit, faces = _unit_cylinder()
    vertices = np.column_stack([width * unit[:, 2] + x_center, radius * unit[:, 1] + y_center,
                                radius - radius * unit[:, 0]])
    return trimesh.Trimesh(vertices, faces.copy(), process=False)


def _wheels(axles_y, radius, w) -> list[Part]:
    width = min(0.24, 0.14 * w)
    x = w / 2 - 0.004 - width / 2  # outer face just proud of inset body panels, never coplanar
    parts = []
    for i, y in enumerate(axles_y):
        for side, sx in (("l", -x), ("r", x)):
            parts.append(_part(_wheel(sx, y, radius, width), TYRE, f"wheel_{i}{side}"))
    return parts


def _end_trim(l, w, z0, z1, zl0, zl1, light_inset=0.08, light_width=0.30) -> list[Part]:
    """Bumpers (z0..z1) and head/tail lights (zl0..zl1) reaching the front (+y) and rear (-y) faces."""
    parts = []
    for end, s, light, name in (("front", 1.0, HEADLIGHT, "headlight"), ("rear", -1.0, TAILLIGHT, "taillight")):
        inner, outer = s * (l / 2 - _EPS - 0.01), s * l / 2
        y0, y1 = min(inner, outer), max(inner, outer)
        parts.append(_part(_box(-w / 2 + 0.04, w / 2 - 0.04, y0, y1, z0, z1), TRIM, f"bumper_{end}"))
        ly0, ly1 = min(s * (l / 2 - _EPS - 0.005), s * (l / 2 - 0.004)), max(s * (l / 2 - _EPS - 0.005), s * (l / 2 - 0.004))
        lw = min(light_width, 0.2 * w)
        for side, sx in (("l", -1.0), ("r", 1.0)):
            xa, xb = sx * (w / 2 - light_inset), sx * (w / 2 - light_inset - lw)
            parts.append(_part(_box(min(xa, xb), max(xa, xb), ly0, ly1, zl0, zl1), light, f"{name}_{side}"))
    return parts


def _greenhouse(bottom, top, z0, z1, material, name) -> list[Part]:
    """A tapered cabin (frustum) and dark windows on its four sloped faces."""
    cabin = _frustum(bottom, top, z0, z1)
    (bx0, bx1, by0, by1), (tx0, tx1, ty0, ty1) = bottom, top
    faces = {
        "window_front": ([[bx0, by1, z0], [bx1, by1, z0], [tx1, ty1, z1], [tx0, ty1, z1]], [0, 1, 0]),
        "window_rear": ([[bx0, by0, z0], [bx1, by0, z0], [tx1, ty0, z1], [tx0, ty0, z1]], [0, -1, 0]),
        "window_left": ([[bx0, by0, z0], [bx0, by1, z0], [tx0, ty1, z1], [tx0, ty0, z1]], [-1, 0, 0]),
        "window_right": ([[bx1, by0, z0], [bx1, by1, z0], [tx1, ty1, z1], [tx1, ty0, z1]], [1, 0, 0]),
    }
    parts = [_part(cabin, material, name)]
    for wname, (quad, out) in faces.items():
        parts.append(_part(_panel(quad, np.asarray(out, dtype=float)), WINDOW, wname))
    return parts


def box_parts(dims, rng: np.random.Generator) -> list[Part]:
    """One part, exactly the ground-truth box ``(l, w, h)`` (m), in a random body colour."""
    l, w, h = _check_dims(dims)
    return [_part(_box(-w / 2, w / 2, -l / 2, l / 2, 0.0, h), body_color(rng), "body")]


def _car(l, w, h, rng) -> list[Part]:
    paint = body_color(rng)
    r = min(0.33, 0.23 * h, 0.1 * l)
    zc, zb = min(0.55 * r, 0.15 * h), 0.6 * h
    front_over, rear_over = max(0.2 * l, r + 0.05), max(0.18 * l, r + 0.05)
    cab_rear, cab_front = -l / 2 + 0.12 * l, l / 2 - 0.33 * l
    bottom = (-w / 2 + 0.04, w / 2 - 0.04, cab_rear, cab_front)
    top = (-w / 2 + 0.09 * w, w / 2 - 0.09 * w, cab_rear + 0.08 * l, cab_front - 0.2 * l)
    parts = [_part(_box(-w / 2, w / 2, -l / 2 + _EPS, l / 2 - _EPS, zc, zb), paint, "body")]
    parts += _greenhouse(bottom, top, zb, h, paint, "cabin")
    bonnet_bottom = (-w / 2 + 0.05, w / 2 - 0.05, cab_front - 0.05, l / 2 - _EPS - 0.03)
    parts.append(_part(_hexahedron([[bonnet_bottom[0], bonnet_bottom[2], zb], [bonnet_bottom[1], bonnet_bottom[2], zb],
                                    [bonnet_bottom[1], bonnet_bottom[3], zb], [bonnet_bottom[0], bonnet_bottom[3], zb],
                                    [bonnet_bottom[0], bonnet_bottom[2], zb + 0.04 * h], [bonnet_bottom[1], bonnet_bottom[2], zb + 0.04 * h],
                                    [bonnet_bottom[1], bonnet_bottom[3], zb + 0.015 * h], [bonnet_bottom[0], bonnet_bottom[3], zb + 0.015 * h]]),
                       paint, "bonnet"))
    span = zb - zc
    parts += _end_trim(l, w, zc, zc + 0.3 * span, zc + 0.62 * span, zc + 0.88 * span)
    parts += _wheels([l / 2 - front_over, -l / 2 + rear_over], r, w)
    return parts


def _truck(l, w, h, rng) -> list[Part]:
    paint, cargo_paint = body_color(rng), body_color(rng, BUS_PALETTE[:1] + CAR_PALETTE)
    r = min(0.48, 0.2 * h, 0.1 * l)
    zc = 0.6 * r
    cab_len = min(2.3, max(1.6, 0.35 * l), 0.5 * l)
    cab_top = 0.9 * h
    belt = zc + 0.45 * (cab_top - zc)
    cab_back, front = l / 2 - cab_len, l / 2 - _EPS
    setback = min(0.3, 0.15 * cab_len)
    cargo_front = cab_back - 0.1
    chassis_top = zc + 0.2 * (belt - zc)
    parts = [
        _part(_box(-w / 2 + 0.25 * w, w / 2 - 0.25 * w, -l / 2 + 2 * _EPS, front - 0.05, zc, chassis_top), TRIM, "chassis"),
        _part(_box(-w / 2, w / 2, cab_back, front, zc, belt), paint, "cab"),
        _part(_box(-w / 2, w / 2, -l / 2 + _EPS, cargo_front, chassis_top, h), cargo_paint, "cargo"),
    ]
    bottom = (-w / 2 + 0.03, w / 2 - 0.03, cab_back, front - setback)
    top = (-w / 2 + 0.08, w / 2 - 0.08, cab_back, front - setback - 0.12 * (cab_top - belt))
    parts += _greenhouse(bottom, top, belt, cab_top, paint, "cab_upper")
    parts.append(_part(_box(-w / 2 + 0.06, w / 2 - 0.06, front - setback - 0.02, front - 0.01, belt, belt + 0.03), paint, "bonnet"))
    span = belt - zc
    parts += _end_trim(l, w, zc, zc + 0.3 * span, zc + 0.5 * span, zc + 0.75 * span, light_inset=0.1)
    axles = [l / 2 - max(0.5 * cab_len, r + 0.1)]
    rear = -l / 2 + max(0.2 * (cargo_front + l / 2), r + 0.1)
    axles += [rear, rear + 2 * r + 0.15] if l >= 7.0 else [rear]
    if l >= 14.0:  # tractor drive axle under the front of the trailer
        axles.append(cab_back - r - 0.4)
    parts += _wheels(axles, r, w)
    return parts


def _bus(l, w, h, rng) -> list[Part]:
    paint = body_color(rng, BUS_PALETTE)
    r = min(0.5, 0.18 * h, 0.08 * l)
    zc = 0.6 * r
    roof = min(0.12, 0.05 * h)
    x_in, y_in = w / 2 - _EPS, l / 2 - _EPS
    parts = [
        _part(_box(-x_in, x_in, -y_in, y_in, zc, h - roof), paint, "body"),
        _part(_frustum((-x_in, x_in, -y_in, y_in), (-x_in + 0.12, x_in - 0.12, -y_in + 0.12, y_in - 0.12), h - roof, h), paint, "roof"),
    ]
    band = (0.42 * h, min(0.82 * h, h - roof - 0.02))
    for side, s in (("left", -1.0), ("right", 1.0)):
        xa, xb = s * (x_in - 0.005), s * w / 2
        parts.append(_part(_box(min(xa, xb), max(xa, xb), -l / 2 + 0.6, l / 2 - min(1.2, 0.15 * l), *band), WINDOW, f"window_{side}"))
    parts.append(_part(_box(-w / 2 + 0.12, w / 2 - 0.12, y_in - 0.005, l / 2, 0.35 * h, min(0.86 * h, h - roof - 0.02)), WINDOW, "window_front"))
    parts.append(_part(_box(-w / 2 + 0.2, w / 2 - 0.2, -l / 2, -y_in + 0.005, 0.55 * h, band[1]), WINDOW, "window_rear"))
    parts += _end_trim(l, w, zc, zc + 0.12 * h, zc + 0.15 * h, zc + 0.22 * h, light_inset=0.12)
    front_axle = l / 2 - max(0.22 * l, r + 0.2)
    rear_axle = -l / 2 + max(0.28 * l, r + 0.2)
    axles = [front_axle, rear_axle] + ([rear_axle + 2 * r + 0.2] if l >= 14.0 else [])
    parts += _wheels(axles, r, w)
    return parts


_SHAPED = {"Car": _car, "Truck": _truck, "Bus": _bus}


def shaped_parts(vehicle_type: str, dims, rng: np.random.Generator) -> list[Part]:
    """A recognisable vehicle of ``vehicle_type`` filling the box ``dims = (l, w, h)`` (m).

    Car: body, tapered cabin, bonnet; Truck: cab (with bonnet) and cargo box;
    Bus: one tall body with a window band. All have wheels (cylinders along x
    standing on z = 0), dark windows, bumpers, head and tail lights. Every
    vertex lies inside the box and the parts together reach all six faces.
    """
    d = _check_dims(dims)
    return _SHAPED[check_vehicle_type(vehicle_type)](*(float(v) for v in d), rng)


def vehicle_parts(vehicle_type: str, dims, style: str, rng: np.random.Generator) -> list[Part]:
    """The parts of one vehicle: ``style`` is ``'box'`` (:func:`box_parts`), ``'shaped'`` (:func:`shaped_parts`)
    or ``'detailed'`` (:mod:`vehicle_meshes.detailed`: body types, sky-reflecting glass, number plates)."""
    check_vehicle_type(vehicle_type)
    if style == "box":
        return box_parts(dims, rng)
    if style == "shaped":
        return shaped_parts(vehicle_type, dims, rng)
    if style == "detailed":
        from .detailed import DETAILED

        return DETAILED[vehicle_type](*(float(v) for v in _check_dims(dims)), rng)
    raise ValueError(f"unknown vehicle style {style!r}; expected one of {', '.join(STYLES)}")


def pose_matrix(center, dims, yaw: float) -> np.ndarray:
    """``(4, 4)`` local-to-world transform of a vehicle with box centre ``center (3,)`` (m, z = h/2), ``dims``, ``yaw`` (rad).

    Rotates by ``yaw`` about +z (counter-clockwise seen from above, +y toward -x)
    and moves the local bottom centre to ``(x, y, z - h/2)``.
    """
    c, d = np.asarray(center, dtype=np.float64), _check_dims(dims)
    if c.shape != (3,):
        raise ValueError(f"center must be (3,), got {c.shape}")
    co, si = np.cos(float(yaw)), np.sin(float(yaw))
    return np.array([[co, -si, 0.0, c[0]], [si, co, 0.0, c[1]], [0.0, 0.0, 1.0, c[2] - d[2] / 2], [0.0, 0.0, 0.0, 1.0]])


def parts_bounds(parts: list[Part]) -> np.ndarray:
    """``(2, 3)`` min / max corner (m) of all the parts' vertices."""
    v = np.concatenate([p.mesh.vertices for p in parts])
    return np.stack([v.min(0), v.max(0)])

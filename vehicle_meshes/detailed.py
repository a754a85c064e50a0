"""The ``'detailed'`` vehicle style: body types, glass that reflects the sky, number plates (for real views).

Same local frame and the same guarantee as :mod:`vehicle_meshes.builders`:
every vertex lies inside the ground-truth box ``[-w/2, w/2] x [-l/2, l/2] x
[0, h]`` and the parts together touch its six faces, so the label is the tight
box of the mesh. What it adds to ``'shaped'``, for a network that must later
see real vehicles:

- cars of five body types (saloon, hatchback, estate, SUV, van), chosen from
  the sampled size (tall ones are SUVs and vans) and the stream ``rng``; a
  lower body whose top is narrower than its bottom and whose bonnet slopes
  down to the nose;
- windscreen and rear window that reflect the (overcast) sky: a light grey
  that varies per vehicle, while side windows stay dark;
- white number plates front and rear, dark wheel arches;
- clear-coat paint (``Part.gloss`` 1 on every painted part): with a scene's
  ``appearance.sky_sheen`` its upward faces mirror an overcast sky;
- trucks: rigid (cab + box) or, from 12 m, tractor and semi-trailer with a gap;
  buses with a reflecting windscreen.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .builders import (
    BUS_PALETTE,
    CAR_PALETTE,
    TRIM,
    Part,
    _box,
    _end_trim,
    _hexahedron,
    _panel,
    _part,
    _wheels,
    body_color,
)

CAR_BODIES = ("saloon", "hatchback", "estate", "suv", "van")
SIDE_GLASS = ((0.07, 0.08, 0.10, 1.0), 0.0, 0.10)
PLATE = ((0.90, 0.90, 0.86, 1.0), 0.0, 0.50)
_EPS = 0.012  # m, as in builders: body panels inset so that trim reaches the box faces


def sky_glass(rng: np.random.Generator) -> tuple:
    """Material of a window facing the sky: grey 0.45-0.75 with a slight blue tint (overcast reflection)."""
    g = float(rng.uniform(0.45, 0.75))
    return ((g * 0.96, g * 0.98, g * 1.03, 1.0), 0.0, 0.08)


def car_body_type(dims, rng: np.random.Generator) -> str:
    """One of :data:`CAR_BODIES` for a car of ``dims = (l, w, h)`` (m); takes exactly one uniform draw."""
    l, _, h = (float(v) for v in dims)
    u = float(rng.uniform())
    if h >= 1.72:
        return "van" if (l >= 4.6 and u < 0.5) else "suv"
    if l < 4.1:
        return "hatchback" if u < 0.8 else "saloon"
    return ("saloon", "hatchback", "estate")[min(int(u * 3), 2)]


# (cabin rear, cabin front) as fractions of the length from the rear; roof start / end inset (fraction of l);
# belt height (fraction of h)
_CAR_SHAPES = {
    "saloon": (0.20, 0.68, 0.12, 0.19, 0.58),
    "hatchback": (0.04, 0.68, 0.13, 0.19, 0.58),
    "estate": (0.03, 0.68, 0.05, 0.19, 0.58),
    "suv": (0.04, 0.70, 0.07, 0.16, 0.60),
    "van": (0.02, 0.80, 0.03, 0.14, 0.52),
}


def _clear_coat(parts: list[Part], *paints) -> list[Part]:
    """``parts`` with those painted in one of ``paints`` (rgba colours) glossy: their upward faces mirror the sky."""
    colors = {tuple(float(c) for c in rgba) for rgba in paints}
    return [replace(p, gloss=1.0) if p.color in colors else p for p in parts]


def _lamps(parts: list[Part], rng: np.random.Generator) -> list[Part]:
    """``parts`` with the head lights lit (daytime running lights: 80 % of vehicles) and the tail lights glowing
    faintly; takes exactly one uniform draw."""
    on = float(rng.uniform()) < 0.8
    glow = {"headlight": 1.0 if on else 0.0, "taillight": 0.5 if on else 0.0}
    return [replace(p, glow=glow.get(p.name.rsplit("_", 1)[0], 0.0)) for p in parts]


def _plates(l, w, z) -> list[Part]:
    """Number plates (0.52 x 0.11 m, narrower on narrow vehicles) on the front and rear faces at height ``z``."""
    pw, ph = min(0.52, 0.4 * w), 0.11
    parts = []
    for end, s in (("front", 1.0), ("rear", -1.0)):
        y0, y1 = sorted((s * (l / 2 - 0.006), s * l / 2))
        parts.append(_part(_box(-pw / 2, pw / 2, y0, y1, z, z + ph), PLATE, f"plate_{end}"))
    return parts


def _glasshouse(bottom, top, z0, z1, paint, glass_front, glass_rear, name) -> list[Part]:
    """A cabin (frustum from ``bottom`` at z0 to ``top`` at z1) with sky-reflecting front/rear and dark side windows."""
    from .builders import _frustum

    (bx0, bx1, by0, by1), (tx0, tx1, ty0, ty1) = bottom, top
    windows = {
        "window_front": ([[bx0, by1, z0], [bx1, by1, z0], [tx1, ty1, z1], [tx0, ty1, z1]], [0, 1, 0], glass_front),
        "window_rear": ([[bx0, by0, z0], [bx1, by0, z0], [tx1, ty0, z1], [tx0, ty0, z1]], [0, -1, 0], glass_rear),
        "window_left": ([[bx0, by0, z0], [bx0, by1, z0], [tx0, ty1, z1], [tx0, ty0, z1]], [-1, 0, 0], SIDE_GLASS),
        "window_right": ([[bx1, by0, z0], [bx1, by1, z0], [tx1, ty1, z1], [tx1, ty0, z1]], [1, 0, 0], SIDE_GLASS),
    }
    parts = [_part(_frustum(bottom, top, z0, z1), paint, name)]
    for wname, (quad, out, material) in windows.items():
        shrink = 0.90 if wname in ("window_front", "window_rear") else 0.84
        parts.append(_part(_panel(quad, np.asarray(out, dtype=float), shrink=shrink), material, wname))
    return parts


def detailed_car(l, w, h, rng: np.random.Generator, body: str | None = None) -> list[Part]:
    """A car of body type ``body`` (None: :func:`car_body_type`) filling ``(l, w, h)`` (m)."""
    body = car_body_type((l, w, h), rng) if body is None else body
    if body not in _CAR_SHAPES:
        raise ValueError(f"unknown car body {body!r}; expected one of {', '.join(CAR_BODIES)}")
    cab_rear_f, cab_front_f, roof_rear_f, roof_front_f, belt_f = _CAR_SHAPES[body]
    paint = body_color(rng)
    glass = sky_glass(rng)
    r = min(0.33, 0.23 * h, 0.1 * l)
    zc, zb = min(0.55 * r, 0.15 * h), belt_f * h
    nose = zb - (0.10 if body != "van" else 0.05) * h  # the bonnet slopes down to the nose
    inset = 0.05 * w  # tumblehome: the top of the lower body is narrower than its bottom
    y_rear, y_front = -l / 2 + _EPS, l / 2 - _EPS
    lower = [[-w / 2, y_rear, zc], [w / 2, y_rear, zc], [w / 2, y_front, zc], [-w / 2, y_front, zc],
             [-w / 2 + inset, y_rear + 0.03 * l, zb], [w / 2 - inset, y_rear + 0.03 * l, zb],
             [w / 2 - inset, y_front - 0.05 * l, nose], [-w / 2 + inset, y_front - 0.05 * l, nose]]
    parts = [_part(_hexahedron(lower), paint, "body")]
    cab_rear, cab_front = -l / 2 + cab_rear_f * l, -l / 2 + cab_front_f * l
    bottom = (-w / 2 + inset + 0.01, w / 2 - inset - 0.01, max(cab_rear, y_rear + 0.03 * l + 0.01), cab_front)
    top = (-w / 2 + 0.14 * w, w / 2 - 0.14 * w, bottom[2] + roof_rear_f * l, cab_front - roof_front_f * l)
    parts += _glasshouse(bottom, top, zb, h, paint, glass, glass, "cabin")
    span = zb - zc
    parts += _lamps(_end_trim(l, w, zc, zc + 0.28 * span, zc + 0.55 * span, zc + 0.78 * span), rng)
    parts += _plates(l, w, zc + 0.30 * span)
    front_over, rear_over = max(0.19 * l, r + 0.05), max(0.19 * l, r + 0.05)
    parts += _wheels([l / 2 - front_over, -l / 2 + rear_over], r, w)
    return _clear_coat(parts, paint[0])


def detailed_truck(l, w, h, rng: np.random.Generator) -> list[Part]:
    """A rigid truck (cab + cargo box) or, from 12 m, a tractor with a semi-trailer, filling ``(l, w, h)`` (m)."""
    paint, cargo_paint = body_color(rng), body_color(rng, BUS_PALETTE[:1] + CAR_PALETTE)
    glass = sky_glass(rng)
    r = min(0.48, 0.2 * h, 0.1 * l)
    zc = 0.6 * r
    cab_len = min(2.3, max(1.6, 0.3 * l), 0.5 * l)
    cab_top = min(0.92 * h, 3.0)
    belt = zc + 0.45 * (cab_top - zc)
    front = l / 2 - _EPS
    cab_back = front - cab_len
    semi = l >= 12.0
    gap = 0.6 if semi else 0.15
    cargo_front = cab_back - gap
    floor = zc + (0.55 if semi else 0.35) * (belt - zc)
    parts = [
        _part(_box(-0.25 * w, 0.25 * w, -l / 2 + 2 * _EPS, front - 0.05, zc, zc + 0.2 * (belt - zc)), TRIM, "chassis"),
        _part(_box(-w / 2, w / 2, cab_back, front, zc, belt), paint, "cab"),
        _part(_box(-w / 2, w / 2, -l / 2 + _EPS, cargo_front, floor, h), cargo_paint, "cargo"),
    ]
    setback = min(0.3, 0.15 * cab_len)
    bottom = (-w / 2 + 0.03, w / 2 - 0.03, cab_back, front - setback)
    top = (-w / 2 + 0.08, w / 2 - 0.08, cab_back, front - setback - 0.12 * (cab_top - belt))
    parts += _glasshouse(bottom, top, belt, cab_top, paint, glass, SIDE_GLASS, "cab_upper")
    span = belt - zc
    parts += _lamps(_end_trim(l, w, zc, zc + 0.3 * span, zc + 0.5 * span, zc + 0.75 * span, light_inset=0.1), rng)
    parts += _plates(l, w, zc + 0.32 * span)
    axles = [l / 2 - max(0.5 * cab_len, r + 0.1)]
    if semi:
        axles.append(cab_back - r - 0.2)  # tractor drive axle
        axles += [-l / 2 + 1.2 + i * (2 * r + 0.15) for i in range(3)]  # trailer bogie
    else:
        rear = -l / 2 + max(0.2 * (cargo_front + l / 2), r + 0.1)
        axles += [rear, rear + 2 * r + 0.15] if l >= 7.0 else [rear]
    parts += _wheels(axles, r, w)
    return _clear_coat(parts, paint[0], cargo_paint[0])


def detailed_bus(l, w, h, rng: np.random.Generator) -> list[Part]:
    """A bus filling ``(l, w, h)`` (m): :func:`vehicle_meshes.builders` bus with a sky-reflecting windscreen and plates."""
    from .builders import _bus

    parts = _bus(l, w, h, rng)
    parts = _clear_coat(parts, next(p.color for p in parts if p.name == "body"))  # the body's paint, its roof's too
    glass = sky_glass(rng)
    parts = [_part(p.mesh, glass, p.name) if p.name == "window_front" else p for p in parts]
    zc = 0.6 * min(0.5, 0.18 * h, 0.08 * l)  # as in the bus builder: the plates sit just above its bumpers
    return parts + _plates(l, w, zc + 0.12 * h + 0.005)


DETAILED = {"Car": detailed_car, "Truck": detailed_truck, "Bus": detailed_bus}

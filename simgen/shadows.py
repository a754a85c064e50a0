"""Shadows of vehicles on the ground, drawn in the image: contact (ambient) shadows and sun shadows.

The renderer draws vehicles only over a real plate, so their shadows on the
plate's road are drawn here, in image space: each vehicle darkens the plate
under it (its footprint grown by :data:`CONTACT_MARGIN`, blurred by
:data:`CONTACT_SOFTNESS`) and, with a sun, along the box's shadow (the
footprint and the top face projected along the sun's rays onto z = 0). The
shadows are not geometry: the labels (the tight box of each mesh) and the
instance masks do not change.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel, box_corners_bev, project_points

CONTACT_MARGIN = 0.15  # m: the contact shadow reaches this far beyond the footprint
CONTACT_SOFTNESS = 0.30  # m: Gaussian sigma of the contact shadow's edge
SUN_SOFTNESS = 0.15  # m: Gaussian sigma of a sun shadow's edge (overcast penumbra is wider: use contact)


def sun_direction(light: dict) -> np.ndarray:
    """``(3,)`` unit vector toward the sun of ``light`` (``sun_elevation`` and ``sun_azimuth`` in degrees,
    the azimuth clockwise from +y seen from above)."""
    el, az = math.radians(light["sun_elevation"]), math.radians(light["sun_azimuth"])
    return np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])


def _grown_footprint(boxes: np.ndarray, margin: float) -> np.ndarray:
    """``(N, 4, 2)`` footprints of ``(N, 7)`` boxes grown by ``margin`` (m) on every side."""
    grown = boxes.copy()
    grown[:, 3:5] += 2 * margin
    return box_corners_bev(grown)


def sun_shadow_polygons(boxes: np.ndarray, to_sun: np.ndarray) -> list[np.ndarray]:
    """Ground polygons ``[(K, 2)]`` (m) of the boxes' sun shadows: hull of the footprint and of the top face
    pushed along the sun's rays onto z = 0 (``to_sun (3,)``: unit vector toward the sun, z > 0)."""
    d = np.asarray(to_sun, dtype=np.float64)
    if d[2] <= 1e-3:
        raise ValueError(f"the sun must be above the horizon (to_sun z > 0), got {d.tolist()}")
    feet = box_corners_bev(boxes)  # (N, 4, 2)
    shift = boxes[:, 5:6, None] * d[None, None, :2] / d[2]  # (N, 1, 2): a point at height h lands h d_xy / d_z away
    out = []
    for foot, top in zip(feet, feet - shift):
        hull = cv2.convexHull(np.concatenate([foot, top]).astype(np.float32))
        out.append(hull.reshape(-1, 2).astype(np.float64))
    return out


def _draw_soft(mask: np.ndarray, camera: CameraModel, polygon: np.ndarray, softness: float, strength: float) -> None:
    """Darken ``mask`` ``(H, W)`` float32 (in place, max-combined) by ``strength`` inside the ground
    ``polygon (K, 2)`` (m) projected into the image, its edge blurred by ``softness`` (m) at its distance."""
    pts = np.concatenate([polygon, np.zeros((len(polygon), 1))], 1)
    uv, depth = project_points(camera.P, pts, return_depth=True)
    if np.any(depth <= 0) or not np.all(np.isfinite(uv)):
        return  # behind the camera: no shadow rather than a wrong one
    area_px = abs(cv2.contourArea(uv.astype(np.float32)))
    area_m = abs(cv2.contourArea(polygon.astype(np.float32)))
    if area_px < 1.0 or area_m <= 0:
        return
    sigma = max(0.5, softness * math.sqrt(area_px / area_m))  # px per metre at the shadow, times the softness
    pad = int(math.ceil(3 * sigma)) + 1
    h, w = mask.shape
    x0, y0 = np.floor(uv.min(0)).astype(int) - pad
    x1, y1 = np.ceil(uv.max(0)).astype(int) + pad + 1
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if cx0 >= cx1 or cy0 >= cy1:
        return
    tile = np.zeros((y1 - y0, x1 - x0), dtype=np.float32)
    cv2.fillPoly(tile, [np.round((uv - [x0, y0]) * 16).astype(np.int32)], 1.0, lineType=cv2.LINE_AA, shift=4)
    tile = cv2.GaussianBlur(tile, (0, 0), sigma) * np.float32(strength)
    region = mask[cy0:cy1, cx0:cx1]
    np.maximum(region, tile[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0], out=region)


def ground_shadow_mask(camera: CameraModel, boxes, contact: float, sun: float = 0.0, to_sun=None) -> np.ndarray | None:
    """``(H, W)`` float32 darkening (0 = none .. 1 = black) of the ground under and beside the vehicles.

    Args:
        camera: the rendering camera.
        boxes: ``(N, 7)`` boxes ``(x, y, z, l, w, h, yaw)`` (m, rad) of the vehicles.
        contact: strength (0..1) of the contact shadow under each vehicle.
        sun: strength (0..1) of the sun shadows; needs ``to_sun (3,)`` (unit, toward the sun).

    Returns None when there is nothing to draw (no vehicle, both strengths 0).
    """
    boxes = np.atleast_2d(np.asarray(boxes, dtype=np.float64))
    if boxes.size == 0 or (contact <= 0 and sun <= 0):
        return None
    if boxes.shape[1] != 7:
        raise ValueError(f"boxes must be (N, 7), got {boxes.shape}")
    w, h = camera.image_size
    mask = np.zeros((h, w), dtype=np.float32)
    if sun > 0:
        for polygon in sun_shadow_polygons(boxes, np.asarray(to_sun, dtype=np.float64)):
            _draw_soft(mask, camera, polygon, SUN_SOFTNESS, sun)
    if contact > 0:
        for polygon in _grown_footprint(boxes, CONTACT_MARGIN):
            _draw_soft(mask, camera, polygon, CONTACT_SOFTNESS, contact)
    return mask


def darken(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """``image (H, W, 3)`` uint8 times ``1 - mask`` (a new array; ``image`` itself when ``mask`` is None)."""
    if mask is None:
        return image
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    out = image.copy()
    if len(rows) == 0:
        return out
    box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    keep = 1.0 - mask[box][..., None]
    out[box] = np.clip(np.rint(image[box].astype(np.float32) * keep), 0, 255).astype(np.uint8)
    return out

"""A synthetic road image of a known camera: solid edge lines and 3 m + 6 m dashed lane dividers, 3.5 m lanes."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from centerloc3d.geometry import CameraModel

ROAD_CAMERA = CameraModel(1400.0, 0.30, -0.15, 7.5, (1280, 720))
LANE_WIDTH, DASH, GAP, LINE_WIDTH = 3.5, 3.0, 6.0, 0.15


def render_road(camera: CameraModel = ROAD_CAMERA, seed: int = 0, lane_width: float = LANE_WIDTH,
                dash: float = DASH, gap: float = GAP, y_max: float = 250.0) -> tuple[np.ndarray, np.ndarray]:
    """``(image (H, W, 3) uint8 BGR, road mask (H, W) bool)``: grey road with white markings, seeded noise.

    Lanes are ``lane_width`` (3.5 m) wide, three of them centred on x = 0: solid lines at the outer edges,
    dashed dividers (``dash`` 3 m, ``gap`` 6 m) between the lanes; the markings are 0.15 m wide, from
    y = 4 m to ``y_max`` (250 m); the mask covers the road up to ``y_max``.
    """
    w, h = camera.image_size
    rng = np.random.default_rng(seed)
    image = np.full((h, w, 3), 60, np.uint8)
    mask = np.zeros((h, w), np.uint8)

    def fill(x0, x1, y0, y1, target, value):
        corners = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        uv = camera.project(corners)
        cv2.fillConvexPoly(target, np.round(uv * 16).astype(np.int32), value, lineType=cv2.LINE_AA, shift=4)

    half = lane_width / 2.0
    edges = (-half - lane_width, half + lane_width)
    # the road surface, in pieces so that far corners stay in front of the camera
    for y in np.arange(4.0, 250.0, 10.0):
        fill(edges[0] - 1.0, edges[1] + 1.0, y, y + 10.0, image, (110, 110, 110))
        if y < y_max:
            fill(edges[0] - 1.0, edges[1] + 1.0, y, min(y + 10.0, y_max), mask, 255)
    for x in edges:
        for y in np.arange(4.0, 250.0, 10.0):
            fill(x - LINE_WIDTH / 2, x + LINE_WIDTH / 2, y, y + 10.0, image, (235, 235, 235))
    for x in (-half, half):
        for y in np.arange(4.0, 250.0, dash + gap):
            fill(x - LINE_WIDTH / 2, x + LINE_WIDTH / 2, y, y + dash, image, (235, 235, 235))
    noisy = np.clip(image.astype(np.int16) + rng.integers(-6, 7, image.shape), 0, 255).astype(np.uint8)
    return noisy, mask > 0


@pytest.fixture(scope="session")
def road_image():
    """``(image, mask, camera)`` of :func:`render_road`."""
    image, mask = render_road()
    return image, mask, ROAD_CAMERA


@pytest.fixture(scope="session")
def draw_road():
    """:func:`render_road` itself, for tests that draw roads of other cameras and markings."""
    return render_road

"""A synthetic road image of a known camera: solid edge lines and 3 m + 6 m dashed lane dividers, 3.5 m lanes."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from centerloc3d.geometry import CameraModel

ROAD_CAMERA = CameraModel(1400.0, 0.30, -0.15, 7.5, (1280, 720))
LANE_WIDTH, DASH, GAP, LINE_WIDTH = 3.5, 3.0, 6.0, 0.15


def render_road(camera: CameraModel = ROAD_CAMERA, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(image (H, W, 3) uint8 BGR, road mask (H, W) bool)``: grey road with white markings, seeded noise.

    Lanes are 3.5 m wide between x = -1.75 - 3.5 and x = 1.75 + 3.5 (three lanes): solid lines at the outer edges,
    dashed dividers (3 m dash, 6 m gap) between the lanes; the markings are 0.15 m wide, from y = 4 m to 250 m.
    """
    w, h = camera.image_size
    rng = np.random.default_rng(seed)
    image = np.full((h, w, 3), 60, np.uint8)
    mask = np.zeros((h, w), np.uint8)

    def fill(x0, x1, y0, y1, target, value):
        corners = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        uv = camera.project(corners)
        cv2.fillConvexPoly(target, np.round(uv * 16).astype(np.int32), value, lineType=cv2.LINE_AA, shift=4)

    edges = (-1.75 - LANE_WIDTH, 1.75 + LANE_WIDTH)
    # the road surface, in pieces so that far corners stay in front of the camera
    for y in np.arange(4.0, 250.0, 10.0):
        fill(edges[0] - 1.0, edges[1] + 1.0, y, y + 10.0, image, (110, 110, 110))
        fill(edges[0] - 1.0, edges[1] + 1.0, y, y + 10.0, mask, 255)
    for x in edges:
        for y in np.arange(4.0, 250.0, 10.0):
            fill(x - LINE_WIDTH / 2, x + LINE_WIDTH / 2, y, y + 10.0, image, (235, 235, 235))
    for x in (-1.75, 1.75):
        for y in np.arange(4.0, 250.0, DASH + GAP):
            fill(x - LINE_WIDTH / 2, x + LINE_WIDTH / 2, y, y + DASH, image, (235, 235, 235))
    noisy = np.clip(image.astype(np.int16) + rng.integers(-6, 7, image.shape), 0, 255).astype(np.uint8)
    return noisy, mask > 0


@pytest.fixture(scope="session")
def road_image():
    """``(image, mask, camera)`` of :func:`render_road`."""
    image, mask = render_road()
    return image, mask, ROAD_CAMERA

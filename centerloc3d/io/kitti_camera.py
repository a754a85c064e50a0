"""A :class:`CameraModel` (road-plane world frame) from a KITTI ``P2`` and a ground plane.

The ground plane is Rope3D's ``denorm`` (``a b c d`` in camera coordinates)
where there is one. Plain KITTI has none: its boxes are upright along camera
-y (``rotation_y`` turns about camera y), so the plane is taken level in the
camera frame, ``y = H`` i.e. ``(0, -1, 0, H)``, at the camera height ``H``: a
given value, or (conversion) the median ``y`` of the frame's bottom centres,
else KITTI's mounting height of its colour cameras, 1.65 m.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry import CameraModel
from ..geometry.road_frame import RoadFrame, road_frame
from .files import DataFormatError
from .kitti import read_calib, read_denorm

#: height (m) of KITTI's cameras above the road (KITTI setup: cameras 1.65 m above ground)
KITTI_CAMERA_HEIGHT = 1.65


def level_plane(height: float) -> np.ndarray:
    """``(4,)`` the plane ``y = height`` (camera coordinates, m): KITTI's road under a level camera."""
    height = float(height)
    if not np.isfinite(height) or height <= 0:
        raise ValueError(f"camera height must be a finite number > 0 m, got {height}")
    return np.array([0.0, -1.0, 0.0, height])


def kitti_camera(P2, plane, image_size) -> tuple[CameraModel, RoadFrame]:
    """The camera (world frame of :mod:`centerloc3d.geometry.road_frame`) of ``P2`` ``(3, 4)`` over ``plane`` ``(4,)``.

    ``image_size``: ``(width, height)`` px. Square pixels without skew give a
    paper-form camera (focal, tilt, pan, height, roll, principal point);
    others a general matrix (``CameraModel.from_matrix``).
    """
    frame = road_frame(plane, P2)
    return CameraModel.from_matrix(frame.world_matrix(P2), image_size), frame


def read_kitti_camera(calib, image_size, denorm=None, camera_height: float | None = None) -> tuple[CameraModel, RoadFrame]:
    """The camera of a KITTI / Rope3D calibration file, over ``denorm`` (a file) or the level plane at ``camera_height``.

    Raises:
        ValueError: neither or both of ``denorm`` and ``camera_height``.
        DataFormatError: a malformed file, or a plane no camera frame can be built on (naming the file).
    """
    if (denorm is None) == (camera_height is None):
        raise ValueError("a KITTI camera needs the ground plane: give a denorm file (a b c d) or the camera height (m)")
    calib = Path(calib)
    if not calib.is_file():
        raise FileNotFoundError(f"{calib}: KITTI calibration file not found")
    P2 = read_calib(calib)["P2"]
    if denorm is not None:
        denorm = Path(denorm)
        if not denorm.is_file():
            raise FileNotFoundError(f"{denorm}: ground plane (denorm) file not found")
        plane, source, fieldname = read_denorm(denorm), denorm, "denorm"
    else:
        plane, source, fieldname = level_plane(camera_height), calib, "camera height"
    try:
        return kitti_camera(P2, plane, image_size)
    except ValueError as exc:
        raise DataFormatError(source, fieldname, str(exc)) from None

"""One camera model and one box convention, shared by everything (no torch, no pyrender here)."""
from .boxes import (
    PERSPECTIVES,
    bottom_center_2d,
    box_2d,
    box_corners_bev,
    box_from_base_point,
    box_vertices,
    boxes_from_vertices,
    normalize_yaw,
    perspective_from_center,
    perspective_sign,
    project_box,
    projected_center,
    scale_boxes,
)
from .camera import CameraModel, angles_from_rotation, as_camera, road_vanishing_point_angles, rotation_matrix
from .projection import array_module, backproject_points, project_points, transform_projection

__all__ = [
    "CameraModel", "rotation_matrix", "angles_from_rotation", "as_camera", "road_vanishing_point_angles",
    "project_points", "backproject_points", "transform_projection", "array_module",
    "box_vertices", "box_from_base_point", "boxes_from_vertices", "box_2d", "bottom_center_2d", "projected_center",
    "box_corners_bev", "perspective_from_center", "perspective_sign", "project_box", "scale_boxes",
    "normalize_yaw", "PERSPECTIVES",
]

"""Vehicle types, size priors (from real SVLD-3D labels) and procedural meshes (trimesh, no pyrender)."""
from .builders import STYLES, Part, body_color, box_parts, parts_bounds, pose_matrix, shaped_parts, vehicle_parts
from .types import SIZE_PRIORS, VEHICLE_TYPES, SizePrior, check_vehicle_type, sample_dims, sample_type

__all__ = [
    "VEHICLE_TYPES", "SIZE_PRIORS", "SizePrior", "sample_dims", "sample_type", "check_vehicle_type",
    "Part", "STYLES", "box_parts", "shaped_parts", "vehicle_parts", "body_color", "pose_matrix", "parts_bounds",
]

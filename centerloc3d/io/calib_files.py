"""Read a camera from any calibration file the project knows: official XML or BrnoCompSpeed JSON."""
from __future__ import annotations

import json
from pathlib import Path

from ..geometry import CameraModel
from .files import DataFormatError
from .svld3d import read_calibration


def read_brno_calibration(path, image_size) -> CameraModel:
    """The camera of a BrnoCompSpeed ``system_*.json`` (``camera_calibration: {vp1, vp2, pp, scale}``)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DataFormatError(path, "json", f"not valid JSON ({exc})") from None
    calib = data.get("camera_calibration") if isinstance(data, dict) else None
    if not isinstance(calib, dict):
        raise DataFormatError(path, "camera_calibration", "missing")
    for key in ("vp1", "vp2", "pp", "scale"):
        if key not in calib:
            raise DataFormatError(path, f"camera_calibration.{key}", "missing")
    try:
        return CameraModel.from_vanishing_points(calib["vp1"], calib["vp2"], calib["pp"], calib["scale"], image_size)
    except (TypeError, ValueError) as exc:
        raise DataFormatError(path, "camera_calibration", str(exc)) from None


def read_camera_file(path, image_size) -> CameraModel:
    """A camera from ``*.xml`` (official calibration) or ``*.json`` (BrnoCompSpeed system result)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: calibration file not found")
    if path.suffix.lower() == ".json":
        return read_brno_calibration(path, image_size)
    return read_calibration(path, image_size)

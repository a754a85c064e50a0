"""BrnoCompSpeed system output ``system_*.json``: writer and strict reader.

The layout BrnoCompSpeed's evaluation (``code/eval.py``, ``code/loading.py``)
reads, and the one of the dataset's own files (``json.dumps(..., sort_keys=True)``,
no trailing newline)::

    {"camera_calibration": {"pp": [u, v], "scale": s, "vp1": [u, v], "vp2": [u, v]},
     "cars": [{"frames": [int, ...], "id": int, "posX": [px, ...], "posY": [px, ...]}, ...]}

What the evaluation does with it:

- ``camera_calibration``: ``vp1`` (road direction), ``vp2`` (perpendicular,
  on the horizon), ``pp`` (principal point) give the focal and the road plane
  ``[n, 10]``; ``scale`` is metres per unit of that plane
  (:meth:`CameraModel.from_vanishing_points` / :meth:`CameraModel.to_vanishing_points`).
- ``cars``: one tracked vehicle each. ``frames[i]`` is a 0-based frame index of
  the video (time ``frames[i] / fps``), ``(posX[i], posY[i])`` the tracked point
  of the car in that frame, in pixels of the original 1920x1080 frame. The
  evaluation projects these points **onto the road plane** to measure passed
  distances, finds the lane of each point from the lane dividing lines, and
  interpolates when the track crosses the measurement lines. So the tracked
  point must be a point on the road (a ground contact point of the vehicle),
  the same physical point of the car in every frame.
- Its pre-filter drops cars observed on 5 frames or fewer, cars whose
  positions are a bare number instead of a list, and points within 10 px of
  the image border; ``id`` must be unique (matches are counted by id).

:func:`write_system_output` writes it atomically from a :class:`CameraModel`
(or the four calibration values themselves) and a list of tracks;
:func:`read_system_output` reads and checks one, refusing a malformed file
with a :class:`DataFormatError` that names the file and the key.
(:func:`centerloc3d.io.brnocompspeed.load_system_result` is the lenient reader
the ``brno`` commands use; it accepts what BrnoCompSpeed's loader accepts.)
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from ..geometry import CameraModel
from .brnocompspeed import SystemResult, checked_mapping, checked_records, read_json
from .files import DataFormatError, write_text_atomic

TOP_KEYS = ("camera_calibration", "cars")
CALIBRATION_KEYS = ("pp", "scale", "vp1", "vp2")
SYSTEM_CAR_KEYS = ("frames", "id", "posX", "posY")
ROUND_TRIP_RTOL = 1e-9  # a written camera must come back with this relative precision


# --------------------------------------------------------------------------- camera <-> calibration
def calibration_from_camera(camera: CameraModel) -> dict:
    """BrnoCompSpeed's ``camera_calibration`` of ``camera``: ``{"pp", "scale", "vp1", "vp2"}`` as plain floats.

    Refuses (ValueError) what that form cannot hold: a camera wrapping a
    general matrix (no focal / tilt / pan / height), a camera whose second
    vanishing point is at infinity (pan 0 with roll 0), and any camera that
    :meth:`CameraModel.from_vanishing_points` would not give back to relative
    precision ``1e-9`` on its projection matrix.
    """
    if not isinstance(camera, CameraModel):
        raise TypeError(f"calibration_from_camera: expected a CameraModel, got {type(camera).__name__}")
    if not camera.has_parameters:
        raise ValueError("BrnoCompSpeed's calibration (vp1, vp2, pp, scale) holds only paper-form cameras "
                         "(square pixels, no skew, centre above the road); this camera wraps a general matrix")
    vp = camera.to_vanishing_points()
    for key in ("vp1", "vp2"):
        if not np.all(np.isfinite(vp[key])):
            raise ValueError(f"BrnoCompSpeed's calibration cannot hold this camera: {key} is at infinity "
                             f"({vp[key].tolist()}; pan 0 puts vp2 at infinity)")
    calib = {"pp": [float(v) for v in vp["pp"]], "scale": float(vp["scale"]),
             "vp1": [float(v) for v in vp["vp1"]], "vp2": [float(v) for v in vp["vp2"]]}
    try:
        back = CameraModel.from_vanishing_points(calib["vp1"], calib["vp2"], calib["pp"], calib["scale"], camera.image_size)
    except ValueError as exc:
        raise ValueError(f"BrnoCompSpeed's calibration cannot hold this camera ({exc})") from None
    err = float(np.abs(back.P - camera.P).max() / np.abs(camera.P).max())
    if not err <= ROUND_TRIP_RTOL:
        raise ValueError(f"BrnoCompSpeed's calibration cannot hold this camera: read back, its projection matrix "
                         f"differs by {err:.3g} (relative; at most {ROUND_TRIP_RTOL:g} allowed)")
    return calib


def _calibration(path, where: str, calib) -> dict:
    """Check a ``camera_calibration`` mapping; returns it with plain floats (errors name ``path`` and the key)."""
    if not isinstance(calib, Mapping):
        raise DataFormatError(path, where, f"must be an object {{pp, scale, vp1, vp2}}, got {type(calib).__name__}")
    out = {}
    for key in CALIBRATION_KEYS:
        if key not in calib:
            raise DataFormatError(path, f"{where}.{key}", "missing")
        value = calib[key]
        if key == "scale":
            out[key] = _number(path, f"{where}.{key}", value, positive=True)
            continue
        if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != 2:
            raise DataFormatError(path, f"{where}.{key}", f"must be a list of 2 numbers (pixels), got {_show(value)}")
        out[key] = [_number(path, f"{where}.{key}[{i}]", v) for i, v in enumerate(value)]
    return out


def _camera(path, calib: dict, image_size) -> CameraModel:
    try:
        return CameraModel.from_vanishing_points(calib["vp1"], calib["vp2"], calib["pp"], calib["scale"], image_size)
    except ValueError as exc:
        raise DataFormatError(path, "camera_calibration", str(exc)) from None


# --------------------------------------------------------------------------- checks
def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(path, where: str, value, positive: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise DataFormatError(path, where, f"must be a number, got {_show(value)}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0):
        raise DataFormatError(path, where, f"must be a finite number{' > 0' if positive else ''}, got {x}")
    return x


def _integer(path, where: str, value, minimum: int | None = None) -> int:
    if isinstance(value, (bool, np.bool_)):
        raise DataFormatError(path, where, f"must be an integer, got {_show(value)}")
    if isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        value = int(value)
    if not isinstance(value, (int, np.integer)):
        raise DataFormatError(path, where, f"must be an integer, got {_show(value)}")
    if minimum is not None and value < minimum:
        raise DataFormatError(path, where, f"must be >= {minimum}, got {int(value)}")
    return int(value)


def _coordinate(path, where: str, value):
    """A finite pixel coordinate: an integer stays an int (as the file wrote it), anything else becomes a float."""
    x = _number(path, where, value)
    return int(value) if isinstance(value, (int, np.integer)) else x


def _cars(path, cars_in) -> list[dict]:
    """Check the ``cars`` list; returns ``[{"frames": [int], "id": int, "posX": [px], "posY": [px], ...}]``."""
    cars, seen = [], {}
    for i, (where, car) in enumerate(checked_records(path, cars_in, "cars", SYSTEM_CAR_KEYS)):
        item = dict(car)  # other keys (a system's extras) are kept as they are
        item["id"] = _integer(path, f"{where}.id", car["id"])
        if item["id"] in seen:
            raise DataFormatError(path, f"{where}.id", f"{item['id']} is also the id of cars[{seen[item['id']]}] (ids must be unique)")
        seen[item["id"]] = i
        for key in ("frames", "posX", "posY"):
            value = car[key]
            if not isinstance(value, (list, tuple, np.ndarray)):
                raise DataFormatError(path, f"{where}.{key}", f"must be a list, got {_show(value)}")
            if key == "frames":
                item[key] = [_integer(path, f"{where}.{key}[{j}]", v, minimum=0) for j, v in enumerate(value)]
            else:
                item[key] = [_coordinate(path, f"{where}.{key}[{j}]", v) for j, v in enumerate(value)]
        n = (len(item["frames"]), len(item["posX"]), len(item["posY"]))
        if len(set(n)) != 1:
            raise DataFormatError(path, where, f"frames, posX, posY must have the same length, got {n[0]}, {n[1]}, {n[2]}")
        if n[0] == 0:
            raise DataFormatError(path, f"{where}.frames", "empty: a car needs at least one frame")
        cars.append(item)
    return cars


def validate_system_output(data, path="<system output>") -> dict:
    """Check a parsed system output; returns ``{"camera_calibration": {...}, "cars": [...]}`` with plain numbers.

    Raises DataFormatError naming ``path`` and the key for: a root that is not
    an object, a missing ``camera_calibration`` / ``cars`` or key of theirs, a
    vanishing point that is not 2 numbers, a scale that is not > 0, vanishing
    points no camera has (not orthogonal for any focal), a car whose ``id`` is
    not an integer or not unique, whose ``frames`` are not integers >= 0 or
    ``posX`` / ``posY`` not finite numbers, lists of different lengths or
    empty. Extra keys are kept.
    """
    out = dict(checked_mapping(path, "root", data, TOP_KEYS))
    out["camera_calibration"] = _calibration(path, "camera_calibration", data["camera_calibration"])
    _camera(path, out["camera_calibration"], (1920, 1080))  # vanishing points of some camera
    out["cars"] = _cars(path, data["cars"])
    return out


# --------------------------------------------------------------------------- tracks
def system_output(calibration, cars: Iterable[Mapping]) -> dict:
    """The JSON-ready system output of ``calibration`` and ``cars`` (checked as a read file is).

    Args:
        calibration: a :class:`CameraModel` (converted with :func:`calibration_from_camera`)
            or a mapping ``{"vp1", "vp2", "pp", "scale"}`` (written as it is).
        cars: ``[{"id": int, "frames": [int], "posX": [px], "posY": [px]}, ...]``: per car its
            0-based video frame indices and its tracked road point in original-image pixels
            (numpy arrays accepted).
    """
    calib = calibration_from_camera(calibration) if isinstance(calibration, CameraModel) else calibration
    where = "<system output to write>"
    cars_in = [{k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in dict(c).items()}
               for c in cars]
    return validate_system_output({"camera_calibration": calib, "cars": cars_in}, where)


def dumps_system_output(data: Mapping) -> str:
    """The text BrnoCompSpeed's files hold: ``json.dumps(data, sort_keys=True)``, no NaN, no trailing newline."""
    return json.dumps(data, sort_keys=True, allow_nan=False)


def write_system_output(path, calibration, cars: Iterable[Mapping]) -> Path:
    """Write a BrnoCompSpeed ``system_*.json`` atomically (see :func:`system_output` for the arguments); returns ``path``."""
    path = Path(path)
    try:
        data = system_output(calibration, cars)
    except DataFormatError as exc:  # name the file about to be written, not the placeholder
        raise DataFormatError(path, exc.field, str(exc).split(": ", 2)[-1]) from None
    write_text_atomic(path, dumps_system_output(data))
    return path


def read_system_output(path) -> SystemResult:
    """Read and check a BrnoCompSpeed ``system_*.json`` (:func:`validate_system_output`).

    Returns a :class:`~centerloc3d.io.brnocompspeed.SystemResult` whose
    ``calibration`` holds the four values as written (``vp1``, ``vp2``, ``pp``
    lists of 2 floats, ``scale`` float) and ``cars`` the checked cars;
    ``result.camera(image_size)`` is the camera.

    Raises:
        FileNotFoundError: no such file.
        DataFormatError: not JSON, or malformed (names the file and the key).
    """
    path = Path(path)
    data = validate_system_output(read_json(path, "system output"), path)
    return SystemResult(calibration=data["camera_calibration"], cars=data["cars"], path=str(path))

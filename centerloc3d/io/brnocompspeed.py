"""BrnoCompSpeed (Sochor et al., IEEE T-ITS 2018): ground truth, system results, calibration errors.

``gt_data.pkl`` is a Python 2 pickle of numpy arrays, numpy scalars and sets.
It is read with :class:`RestrictedUnpickler`, which admits exactly the five
globals such a file needs and refuses every other one before anything is
built from it: a pickle that carries code (``os.system``, ``builtins.eval``,
any class with ``__reduce__``) raises :class:`pickle.UnpicklingError` and its
code never runs. The opcodes are scanned before unpickling starts, and
``find_class`` checks again while unpickling (for names the scan cannot see).

Distances follow BrnoCompSpeed's own evaluation (``code/eval.py``): an image
point is projected onto the road plane of the calibration, a distance is
``scale`` times the distance on that plane; the error of a measured distance
is ``|measured - known|`` (m) and ``|measured - known| / known * 100`` (%);
summaries are mean, median, 95th percentile (numpy's linear interpolation)
and maximum. BrnoCompSpeed reports two tables: every distance ("calibration
errors including scale") and only those toward the first vanishing point
("distance error stats"): :func:`distance_errors` gives both.
"""
from __future__ import annotations

import builtins
import importlib
import io
import json
import math
import pickle
import pickletools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..geometry import CameraModel
from .files import DataFormatError

GT_KEYS = ("distanceMeasurement", "measurementLines", "laneDivLines", "cars", "fps", "invalidLanes")
CAR_KEYS = ("carId", "laneIndex", "intersections", "speed", "valid")
USE_PERCENTILE = 95.0  # BrnoCompSpeed's USE_PERCENTIL


# --------------------------------------------------------------------------- restricted unpickler
def _numpy_multiarray():
    try:  # numpy >= 2 spells it numpy._core; numpy 1.x numpy.core
        return importlib.import_module("numpy._core.multiarray")
    except ImportError:  # pragma: no cover - depends on the numpy version
        return importlib.import_module("numpy.core.multiarray")


def _allowed_globals() -> dict:
    mult = _numpy_multiarray()
    table = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
        ("__builtin__", "set"): builtins.set,
        ("builtins", "set"): builtins.set,
    }
    for module in ("numpy.core.multiarray", "numpy._core.multiarray"):
        table[(module, "_reconstruct")] = mult._reconstruct
        table[(module, "scalar")] = mult.scalar
    return table


ALLOWED_GLOBALS = tuple(sorted(_allowed_globals()))


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler admitting only numpy arrays, dtypes, scalars and ``set`` (what ``gt_data.pkl`` holds)."""

    def __init__(self, file, *, source="<pickle>", **kwargs):
        kwargs.setdefault("encoding", "latin1")
        super().__init__(file, **kwargs)
        self._source = source
        self._allowed = _allowed_globals()

    def find_class(self, module, name):
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(_refusal(self._source, f"{module}.{name}")) from None

    def persistent_load(self, pid):
        raise pickle.UnpicklingError(f"{self._source}: refused persistent id {pid!r} (not admitted in a BrnoCompSpeed file)")


def _refusal(source, what: str) -> str:
    return (f"{source}: refused global '{what}': a BrnoCompSpeed ground-truth pickle holds only "
            "numpy arrays, dtypes, scalars and sets; this file may carry code and was not loaded")


def _prescan(data: bytes, source) -> None:
    """Refuse every GLOBAL/INST opcode naming a global outside the admitted set, before unpickling."""
    allowed = _allowed_globals()
    try:
        for op, arg, _ in pickletools.genops(data):
            if op.name in ("GLOBAL", "INST"):
                module, _, name = str(arg).partition(" ")
                if (module, name) not in allowed:
                    raise pickle.UnpicklingError(_refusal(source, f"{module}.{name}"))
    except pickle.UnpicklingError:
        raise
    except Exception as exc:  # truncated or garbage stream
        raise pickle.UnpicklingError(f"{source}: not a valid pickle ({exc})") from None


def restricted_loads(data: bytes, source="<pickle>"):
    """Unpickle ``data`` with :class:`RestrictedUnpickler` (after the opcode scan)."""
    _prescan(data, source)
    return RestrictedUnpickler(io.BytesIO(data), source=source).load()


# --------------------------------------------------------------------------- gt_data.pkl
def to_python(obj):
    """numpy scalars -> Python numbers, sets of numpy scalars -> sets of numbers, recursively in dicts/lists."""
    if isinstance(obj, dict):
        return {to_python(k): to_python(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_python(v) for v in obj)
    if isinstance(obj, (set, frozenset)):
        return {to_python(v) for v in obj}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, bytes):
        return obj.decode("latin1")
    return obj


def _vector(path, where: str, value, sizes=(3,)) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise DataFormatError(path, where, f"must be numbers, got {type(value).__name__}") from None
    if a.size not in sizes:
        raise DataFormatError(path, where, f"must have {' or '.join(map(str, sizes))} numbers, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise DataFormatError(path, where, f"has non-finite values {a.tolist()}")
    return a


def _require_keys(path, where: str, record, keys) -> None:
    """``record`` must be a mapping holding ``keys``; errors name the file and the field."""
    if not isinstance(record, dict):
        raise DataFormatError(path, where, f"must be a mapping, got {type(record).__name__}")
    for key in keys:
        if key not in record:
            raise DataFormatError(path, f"{where}.{key}", "missing")


def _point(path, where: str, value) -> np.ndarray:
    """A homogeneous image point -> ``(3,)`` with last coordinate 1."""
    p = _vector(path, where, value, (2, 3))
    if p.size == 2:
        p = np.append(p, 1.0)
    if abs(p[2]) < 1e-12:
        raise DataFormatError(path, where, f"point at infinity {p.tolist()} cannot be a measured end point")
    return p / p[2]


def _number(path, where: str, value, positive=False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DataFormatError(path, where, f"must be a number, got {value!r}") from None
    if not math.isfinite(x) or (positive and x <= 0):
        raise DataFormatError(path, where, f"must be a finite number{' > 0' if positive else ''}, got {x}")
    return x


def _lines(path, key: str, value) -> np.ndarray:
    if not isinstance(value, (list, tuple, np.ndarray)):
        raise DataFormatError(path, key, f"must be a list of 3-vector lines, got {type(value).__name__}")
    rows = [_vector(path, f"{key}[{i}]", v) for i, v in enumerate(value)]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def validate_gt(gt, path="<gt_data>") -> dict:
    """Check and normalise an unpickled ground truth; errors name ``path`` and the field.

    Returns a dict with ``distanceMeasurement`` ``[{p1, p2 (3,) homogeneous px
    with last coordinate 1, distance (m, float), toVP1 (bool)}]``,
    ``measurementLines`` and ``laneDivLines`` ``(N, 3)`` arrays, ``cars``
    (``carId`` int, ``laneIndex`` set of int, ``intersections`` [{measurementLineId
    int, videoTime float s}], ``speed`` km/h float, ``valid`` bool, other keys
    kept), ``fps`` float, ``invalidLanes`` set of int. Extra top-level keys are kept.
    """
    out = dict(checked_mapping(path, "root", gt, GT_KEYS))
    dms = gt["distanceMeasurement"]
    if not isinstance(dms, (list, tuple)) or not dms:
        raise DataFormatError(path, "distanceMeasurement", "must be a non-empty list of {p1, p2, distance, toVP1}")
    measurements = []
    for i, m in enumerate(dms):
        where = f"distanceMeasurement[{i}]"
        _require_keys(path, where, m, ("p1", "p2", "distance", "toVP1"))
        item = dict(m)
        item["p1"] = _point(path, f"{where}.p1", m["p1"])
        item["p2"] = _point(path, f"{where}.p2", m["p2"])
        if np.allclose(item["p1"], item["p2"], atol=1e-9):
            raise DataFormatError(path, where, "its two end points coincide")
        item["distance"] = _number(path, f"{where}.distance", m["distance"], positive=True)
        if not isinstance(m["toVP1"], (bool, np.bool_, int, np.integer)):
            raise DataFormatError(path, f"{where}.toVP1", f"must be a boolean, got {m['toVP1']!r}")
        item["toVP1"] = bool(m["toVP1"])
        measurements.append(item)
    out["distanceMeasurement"] = measurements
    out["measurementLines"] = _lines(path, "measurementLines", gt["measurementLines"])
    out["laneDivLines"] = _lines(path, "laneDivLines", gt["laneDivLines"])
    out["fps"] = _number(path, "fps", gt["fps"], positive=True)
    try:
        out["invalidLanes"] = {int(v) for v in gt["invalidLanes"]}
    except (TypeError, ValueError):
        raise DataFormatError(path, "invalidLanes", f"must be a set of lane indices, got {gt['invalidLanes']!r}") from None
    cars = []
    for where, car in checked_records(path, gt["cars"], "cars", CAR_KEYS):
        item = dict(car)
        try:
            item["carId"] = int(car["carId"])
            lanes = car["laneIndex"]
            item["laneIndex"] = {int(v) for v in (lanes if isinstance(lanes, (set, frozenset, list, tuple)) else [lanes])}
            item["intersections"] = [{**x, "measurementLineId": int(x["measurementLineId"]), "videoTime": float(x["videoTime"])}
                                     for x in car["intersections"]]
        except (TypeError, ValueError, KeyError) as exc:
            raise DataFormatError(path, where, f"malformed car ({type(exc).__name__}: {exc})") from None
        item["speed"] = _number(path, f"{where}.speed", car["speed"])
        item["valid"] = bool(car["valid"])
        cars.append(item)
    out["cars"] = cars
    return out


def load_gt_data(path) -> dict:
    """Read a BrnoCompSpeed ``gt_data.pkl`` safely (restricted unpickler) and validate it.

    Raises:
        pickle.UnpicklingError: the file names a global outside the admitted
            numpy/builtin set (its code is not run), or is not a pickle.
        DataFormatError: a field is missing or malformed (names file and field).
        FileNotFoundError: no such file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: ground-truth file not found")
    data = path.read_bytes()
    gt = restricted_loads(data, source=path)
    return validate_gt(to_python(gt), path)


# --------------------------------------------------------------------------- system_*.json
@dataclass(frozen=True)
class SystemResult:
    """A BrnoCompSpeed system result ``system_*.json``.

    Attributes:
        calibration: ``{"vp1", "vp2", "pp": (2,) arrays (px), "scale": float (m per plane unit)}``.
        cars: ``[{"id": int, "frames": [int], "posX": [float], "posY": [float], ...}]`` (px).
        path: the file read.
    """

    calibration: dict
    cars: list = field(default_factory=list)
    path: str = ""

    def camera(self, image_size=(1920, 1080)) -> CameraModel:
        """The calibration as a :class:`CameraModel` (``from_vanishing_points``)."""
        c = self.calibration
        try:
            return CameraModel.from_vanishing_points(c["vp1"], c["vp2"], c["pp"], c["scale"], image_size)
        except ValueError as exc:
            raise DataFormatError(self.path, "camera_calibration", str(exc)) from None


def _track(path, where: str, value) -> list:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]  # BrnoCompSpeed's own loader drops such cars; keep them as one-point tracks
    if not isinstance(value, list):
        raise DataFormatError(path, where, f"must be a list of numbers, got {type(value).__name__}")
    try:
        return [float(v) for v in value]
    except (TypeError, ValueError):
        raise DataFormatError(path, where, "must be a list of numbers") from None


def checked_records(path, records, field: str, keys):
    """``(where, record)`` for each record of the list ``records`` (the file's ``field``), each checked to be a
    mapping holding every one of ``keys`` (``where`` is ``field[i]``, for the errors, which name the file)."""
    if not isinstance(records, (list, tuple)):
        raise DataFormatError(path, field, f"must be a list, got {type(records).__name__}")
    for i, record in enumerate(records):
        where = f"{field}[{i}]"
        yield where, checked_mapping(path, where, record, keys)


def checked_mapping(path, where: str, value, keys) -> Mapping:
    """``value``, checked to be a mapping holding every one of ``keys`` (errors name the file and
    ``where.key``; ``where`` is ``"root"`` for the file's top level, whose keys are named alone)."""
    if not isinstance(value, Mapping):
        raise DataFormatError(path, where, f"must be a mapping with {', '.join(keys)}, got {type(value).__name__}")
    prefix = "" if where == "root" else f"{where}."
    for key in keys:
        if key not in value:
            raise DataFormatError(path, f"{prefix}{key}", "missing")
    return value


def read_json(path, what: str):
    """The parsed JSON of the file ``path``; ``what`` names it in the errors.

    Raises:
        FileNotFoundError: no such file.
        DataFormatError: not UTF-8 JSON (names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataFormatError(path, "json", f"not valid JSON ({exc})") from None


def load_system_result(path) -> SystemResult:
    """Read ``system_*.json``: ``{"camera_calibration": {vp1, vp2, pp, scale}, "cars": [{id, frames, posX, posY}]}``."""
    path = Path(path)
    data = read_json(path, "system result")
    if not isinstance(data, dict):
        raise DataFormatError(path, "root", f"must be an object, got {type(data).__name__}")
    calib = data.get("camera_calibration")
    if not isinstance(calib, dict):
        raise DataFormatError(path, "camera_calibration", "missing")
    calibration = {}
    for key in ("vp1", "vp2", "pp"):
        if key not in calib:
            raise DataFormatError(path, f"camera_calibration.{key}", "missing")
        calibration[key] = _vector(path, f"camera_calibration.{key}", calib[key], (2, 3))[:2]
    if "scale" not in calib:
        raise DataFormatError(path, "camera_calibration.scale", "missing")
    calibration["scale"] = _number(path, "camera_calibration.scale", calib["scale"], positive=True)
    cars_in = data.get("cars", [])
    if not isinstance(cars_in, list):
        raise DataFormatError(path, "cars", f"must be a list, got {type(cars_in).__name__}")
    cars = []
    for i, car in enumerate(cars_in):
        where = f"cars[{i}]"
        _require_keys(path, where, car, ("id", "frames", "posX", "posY"))
        item = dict(car)
        item["id"] = int(_number(path, f"{where}.id", car["id"]))
        item["frames"] = [int(f) for f in _track(path, f"{where}.frames", car["frames"])]
        item["posX"] = _track(path, f"{where}.posX", car["posX"])
        item["posY"] = _track(path, f"{where}.posY", car["posY"])
        if not len(item["frames"]) == len(item["posX"]) == len(item["posY"]):
            raise DataFormatError(path, where, f"frames, posX, posY lengths differ ({len(item['frames'])}, "
                                  f"{len(item['posX'])}, {len(item['posY'])})")
        cars.append(item)
    return SystemResult(calibration=calibration, cars=cars, path=str(path))


# --------------------------------------------------------------------------- distances
def distance_marks(gt, to_vp1: bool | None = None) -> list:
    """Measured distances as road marks ``[((u1, v1), (u2, v2), metres), ...]``.

    ``to_vp1``: None for all, True for the distances toward the first
    vanishing point (along the road), False for the others (across).
    """
    return [((float(m["p1"][0]), float(m["p1"][1])), (float(m["p2"][0]), float(m["p2"][1])), float(m["distance"]))
            for m in gt["distanceMeasurement"] if to_vp1 is None or m["toVP1"] == to_vp1]


def error_summary(abs_errors, rel_errors) -> dict:
    """``{count, abs_mean, abs_median, abs_p95, abs_max (m), rel_mean, rel_median, rel_p95, rel_max (%)}``."""
    a, r = np.asarray(abs_errors, dtype=np.float64), np.asarray(rel_errors, dtype=np.float64)
    out = {"count": int(a.size)}
    for prefix, v in (("abs", a), ("rel", r)):
        if v.size == 0:
            stats = (math.nan,) * 4
        else:
            stats = (float(np.mean(v)), float(np.median(v)), float(np.percentile(v, USE_PERCENTILE)), float(np.max(v)))
        out.update(zip((f"{prefix}_mean", f"{prefix}_median", f"{prefix}_p95", f"{prefix}_max"), stats))
    return out


def distance_errors(camera: CameraModel, gt, indices=None) -> dict:
    """Errors of ``camera`` on the measured distances of a session, in BrnoCompSpeed's terms.

    Each distance is measured between the back-projections of its end points
    on the road plane (``camera.backproject(uv, 0)``). An end point beyond the
    horizon gives an infinite error.

    Args:
        camera: any :class:`CameraModel`.
        gt: a ground truth from :func:`load_gt_data`.
        indices: the distances to use (indices into ``distanceMeasurement``); default all.

    Returns:
        ``{"per_distance": [{index, toVP1, distance, measured (m), abs_error (m),
        rel_error (%)}], "all": summary, "toVP1": summary, "across": summary}``
        with summaries from :func:`error_summary` (``all`` is BrnoCompSpeed's
        "calibration errors including scale", ``toVP1`` its "distance error stats").
    """
    items = gt["distanceMeasurement"]
    idx = range(len(items)) if indices is None else [int(i) for i in indices]
    rows = []
    for i in idx:
        m = items[i]
        ends = np.array([m["p1"][:2], m["p2"][:2]], dtype=np.float64)
        world, ok = camera.backproject(ends, 0.0, return_mask=True)
        measured = float(np.linalg.norm(world[0] - world[1])) if ok.all() else math.nan
        err = abs(measured - m["distance"]) if math.isfinite(measured) else math.inf
        rows.append({"index": i, "toVP1": m["toVP1"], "distance": m["distance"], "measured": measured,
                     "abs_error": err, "rel_error": err / m["distance"] * 100.0})

    def summary(sel):
        return error_summary([r["abs_error"] for r in sel], [r["rel_error"] for r in sel])

    return {"per_distance": rows, "all": summary(rows), "toVP1": summary([r for r in rows if r["toVP1"]]),
            "across": summary([r for r in rows if not r["toVP1"]])}


def format_error_table(errors: dict, title: str = "") -> str:
    """BrnoCompSpeed-style text table of :func:`distance_errors` (per distance, then the summaries)."""
    lines = [title] if title else []
    lines.append(f"{'#':>3} {'kind':<7} {'known m':>8} {'measured m':>10} {'abs m':>7} {'rel %':>7}")
    for r in errors["per_distance"]:
        lines.append(f"{r['index']:>3} {'toVP1' if r['toVP1'] else 'across':<7} {r['distance']:>8.3f} "
                     f"{r['measured']:>10.3f} {r['abs_error']:>7.3f} {r['rel_error']:>7.2f}")
    lines.append("")
    lines.append(f"{'distances':<10} {'n':>3} {'mean m':>7} {'median m':>8} {'p95 m':>7} {'max m':>7} "
                 f"{'mean %':>7} {'median %':>8} {'p95 %':>7} {'max %':>7}")
    for name in ("all", "toVP1", "across"):
        s = errors[name]
        lines.append(f"{name:<10} {s['count']:>3} {s['abs_mean']:>7.3f} {s['abs_median']:>8.3f} {s['abs_p95']:>7.3f} "
                     f"{s['abs_max']:>7.3f} {s['rel_mean']:>7.2f} {s['rel_median']:>8.2f} {s['rel_p95']:>7.2f} {s['rel_max']:>7.2f}")
    return "\n".join(lines)

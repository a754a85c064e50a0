"""BrnoCompSpeed: the real gt_data.pkl and system result, the restricted unpickler, distance errors."""
from __future__ import annotations

import builtins
import io
import json
import os
import pickle
import struct

import numpy as np
import pytest

from centerloc3d.calibration.session import lines_intersection, split_marks
from centerloc3d.io.brnocompspeed import (
    RestrictedUnpickler,
    SystemResult,
    distance_errors,
    distance_marks,
    format_error_table,
    load_gt_data,
    load_system_result,
)
from centerloc3d.io.calib_files import read_brno_calibration
from centerloc3d.io.files import DataFormatError

OPTIMAL = "system_dubska_optimal_calib.json"


@pytest.fixture(scope="module")
def session_dir(brno_session):
    return brno_session


@pytest.fixture(scope="module")
def gt(session_dir):
    return load_gt_data(session_dir / "gt_data.pkl")


def brno_ground_truth_distance(calib, p1, p2):
    """BrnoCompSpeed's own computation (code/utils.py), written out independently of CameraModel."""
    vp1, vp2, pp = (np.asarray(calib[k], dtype=float) for k in ("vp1", "vp2", "pp"))
    focal = np.sqrt(-np.dot(vp1 - pp, vp2 - pp))
    ppW = np.append(pp, 0.0)
    vp3W = np.cross(np.append(vp1, focal) - ppW, np.append(vp2, focal) - ppW)
    vp3 = vp3W[:2] / vp3W[2] * focal + pp
    direction = np.append(vp3, focal) - ppW
    plane = np.append(direction / np.linalg.norm(direction), 10.0)

    def on_plane(p):
        ray = np.append(np.asarray(p[:2], dtype=float) / p[2], focal) - ppW
        t = -np.dot(plane, np.append(ppW, 1.0)) / np.dot(plane[:3], ray)
        return ppW + t * ray

    return calib["scale"] * np.linalg.norm(on_plane(p1) - on_plane(p2))


class _Python2Pickler(pickle._Pickler):
    """Protocol 2 as Python 2 wrote it: byte strings as (SHORT_)BINSTRING, not ``_codecs.encode`` calls."""

    dispatch = dict(pickle._Pickler.dispatch)

    def _save_str2(self, obj):
        n = len(obj)
        self.write(pickle.SHORT_BINSTRING + bytes([n]) + obj if n < 256 else pickle.BINSTRING + struct.pack("<i", n) + obj)
        self.memoize(obj)

    dispatch[bytes] = _save_str2


def python2_style_pickle(obj) -> bytes:
    """``__builtin__.set``, ``numpy.core.multiarray._reconstruct``, BINSTRING buffers: like BrnoCompSpeed's files."""
    buf = io.BytesIO()
    _Python2Pickler(buf, protocol=2).dump(obj)
    return buf.getvalue()


def minimal_gt():
    return {
        "distanceMeasurement": [{"p1": np.array([100.0, 500.0, 1.0]), "p2": np.array([150.0, 600.0, 1.0]),
                                 "distance": np.float64(7.0), "toVP1": True}],
        "measurementLines": [np.array([0.1, 0.99, -800.0])],
        "laneDivLines": [np.array([-0.6, 0.8, -200.0]), np.array([-0.4, 0.9, -120.0])],
        "cars": [{"carId": np.int64(3), "laneIndex": {np.int64(1)}, "intersections": [{"measurementLineId": 0, "videoTime": 1.5}],
                  "speed": np.float64(80.5), "valid": np.bool_(True)}],
        "fps": 50.0,
        "invalidLanes": set(),
    }


# --------------------------------------------------------------------------- the real files
def test_real_gt_data_loads(gt):
    assert set(gt) >= {"distanceMeasurement", "measurementLines", "laneDivLines", "cars", "fps", "invalidLanes"}
    assert gt["fps"] == 50.0 and isinstance(gt["fps"], float)
    assert len(gt["distanceMeasurement"]) == 14
    m = gt["distanceMeasurement"][0]
    assert m["p1"].shape == (3,) and m["p1"][2] == 1.0 and m["distance"] == 7.0 and m["toVP1"] is True
    assert sum(d["toVP1"] for d in gt["distanceMeasurement"]) == 8
    assert gt["measurementLines"].shape == (5, 3) and gt["laneDivLines"].shape == (4, 3)
    assert len(gt["cars"]) == 115 and gt["invalidLanes"] == set()
    car = gt["cars"][0]
    assert car["carId"] == 0 and car["laneIndex"] == {1} and isinstance(next(iter(car["laneIndex"])), int)
    assert car["speed"] == pytest.approx(82.93437712438836) and car["valid"] is True
    assert car["intersections"][0] == {"measurementLineId": 3, "videoTime": pytest.approx(0.09495958971434716)}


def test_real_system_result(session_dir):
    res = load_system_result(session_dir / OPTIMAL)
    assert isinstance(res, SystemResult)
    np.testing.assert_array_equal(res.calibration["pp"], [960.5, 540.5])
    np.testing.assert_allclose(res.calibration["vp1"], [-370.809, -37.1511])
    assert res.calibration["scale"] == pytest.approx(0.014347165192208921, rel=1e-15)
    assert len(res.cars) == 3
    for car in res.cars:
        assert isinstance(car["id"], int) and len(car["frames"]) == len(car["posX"]) == len(car["posY"]) > 0
    assert res.cars[0]["frames"][0] == 22 and res.cars[0]["posX"][0] == pytest.approx(809.463)
    cam = res.camera((1920, 1080))
    np.testing.assert_allclose(cam.P, read_brno_calibration(session_dir / OPTIMAL, (1920, 1080)).P, rtol=1e-12)


def test_optimal_calibration_distance_errors(gt, session_dir):
    res = load_system_result(session_dir / OPTIMAL)
    errors = distance_errors(res.camera(), gt)
    s = errors["all"]
    print(f"\noptimal calibration on its session: mean {s['rel_mean']:.2f} %, median {s['rel_median']:.2f} %, "
          f"p95 {s['rel_p95']:.2f} %, max {s['rel_max']:.2f} % (mean {s['abs_mean']:.3f} m); "
          f"toward vp1 only: mean {errors['toVP1']['rel_mean']:.2f} %")
    assert s["count"] == 14 and errors["toVP1"]["count"] == 8 and errors["across"]["count"] == 6
    assert s["rel_mean"] < 3.0
    assert s["rel_max"] < 5.0
    # the same distances as BrnoCompSpeed's own code, to 1e-12 relative (the README's figure)
    for row, m in zip(errors["per_distance"], gt["distanceMeasurement"]):
        assert row["measured"] == pytest.approx(brno_ground_truth_distance(res.calibration, m["p1"], m["p2"]), rel=1e-12)
        assert row["rel_error"] == pytest.approx(abs(row["measured"] - m["distance"]) / m["distance"] * 100)
    table = format_error_table(errors)
    assert "all" in table and "toVP1" in table and f"{s['rel_mean']:.2f}" in table


def test_distance_errors_subset_and_marks(gt, session_dir):
    cam = load_system_result(session_dir / OPTIMAL).camera()
    marks = distance_marks(gt)
    assert len(marks) == 14 and len(distance_marks(gt, to_vp1=True)) == 8 and len(distance_marks(gt, to_vp1=False)) == 6
    assert marks[0][2] == 7.0 and marks[0][0] == pytest.approx(tuple(gt["distanceMeasurement"][0]["p1"][:2]))
    sub = distance_errors(cam, gt, indices=[0, 8])
    assert [r["index"] for r in sub["per_distance"]] == [0, 8] and sub["toVP1"]["count"] == 1


def test_lane_lines_meet_near_the_optimal_vp1(gt, session_dir):
    vp = lines_intersection(gt["laneDivLines"])
    opt = load_system_result(session_dir / OPTIMAL).calibration["vp1"]
    assert np.linalg.norm(vp - opt) < 10.0


def test_split_is_deterministic_stratified_and_disjoint():
    flags = [True] * 8 + [False] * 6
    fit, held = split_marks(flags, 0.5, seed=0)
    assert (fit, held) == split_marks(flags, 0.5, seed=0)
    assert sorted(fit + held) == list(range(14)) and not set(fit) & set(held)
    assert sum(flags[i] for i in fit) == 4 and sum(not flags[i] for i in fit) == 3
    assert split_marks(flags, 0.5, seed=1) != (fit, held)
    assert split_marks(flags, 1.0)[1] == []
    with pytest.raises(ValueError, match="fit_fraction"):
        split_marks(flags, 0.0)


# --------------------------------------------------------------------------- the restricted unpickler
class _RunsShell:
    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return (os.system, (f"touch {self.sentinel}",))


class _RunsEval:
    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return (builtins.eval, (f"open({str(self.sentinel)!r}, 'w').close()",))


DUMPERS = {"python2-protocol2": python2_style_pickle,  # GLOBAL opcodes: refused by the opcode scan
           "protocol4": lambda obj: pickle.dumps(obj, protocol=4)}  # STACK_GLOBAL: refused by find_class


@pytest.mark.parametrize("dumper", sorted(DUMPERS))
@pytest.mark.parametrize("carrier", [_RunsShell, _RunsEval])
def test_pickle_carrying_code_is_refused_without_running(tmp_path, dumper, carrier):
    sentinel = tmp_path / "SENTINEL"
    gt = minimal_gt()
    gt["cars"][0]["speed"] = carrier(sentinel)  # hidden deep inside an otherwise valid file
    path = tmp_path / "gt_data.pkl"
    path.write_bytes(DUMPERS[dumper](gt))
    with pytest.raises(pickle.UnpicklingError) as info:
        load_gt_data(path)
    assert str(path) in str(info.value) and ("system" in str(info.value) or "eval" in str(info.value))
    assert not sentinel.exists()


def test_find_class_refuses_even_without_the_opcode_scan(tmp_path):
    sentinel = tmp_path / "SENTINEL"
    data = pickle.dumps({"x": _RunsShell(sentinel)}, protocol=4)  # STACK_GLOBAL: names come off the stack
    with pytest.raises(pickle.UnpicklingError, match="refused global"):
        RestrictedUnpickler(io.BytesIO(data), source="mem").load()
    assert not sentinel.exists()


def test_python2_style_pickle_of_numpy_and_sets(tmp_path):
    data = python2_style_pickle(minimal_gt())
    assert b"__builtin__" in data and b"multiarray" in data
    path = tmp_path / "gt_data.pkl"
    path.write_bytes(data)
    gt = load_gt_data(path)
    car = gt["cars"][0]
    assert type(car["carId"]) is int and car["laneIndex"] == {1} and type(car["speed"]) is float and car["valid"] is True
    assert type(gt["distanceMeasurement"][0]["distance"]) is float


@pytest.mark.parametrize("field, mutate", [
    ("distanceMeasurement", lambda g: g.pop("distanceMeasurement")),
    ("invalidLanes", lambda g: g.pop("invalidLanes")),
    ("distanceMeasurement[0].p2", lambda g: g["distanceMeasurement"][0].pop("p2")),
    ("distanceMeasurement[0].distance", lambda g: g["distanceMeasurement"][0].update(distance=-1.0)),
    ("distanceMeasurement[0].p1", lambda g: g["distanceMeasurement"][0].update(p1=np.array([1.0, np.nan, 1.0]))),
    ("laneDivLines[1]", lambda g: g["laneDivLines"].__setitem__(1, np.array([1.0, 2.0]))),
    ("cars[0].speed", lambda g: g["cars"][0].pop("speed")),
    ("fps", lambda g: g.update(fps=0.0)),
])
def test_malformed_gt_names_file_and_field(tmp_path, field, mutate):
    gt = minimal_gt()
    mutate(gt)
    path = tmp_path / "bad_gt.pkl"
    path.write_bytes(python2_style_pickle(gt))
    with pytest.raises(DataFormatError) as info:
        load_gt_data(path)
    assert "bad_gt.pkl" in str(info.value) and f"'{field}'" in str(info.value)


def test_not_a_pickle_and_missing(tmp_path):
    path = tmp_path / "gt_data.pkl"
    path.write_bytes(b"\x80\x02}q\x00(X")  # truncated
    with pytest.raises(pickle.UnpicklingError, match="gt_data.pkl"):
        load_gt_data(path)
    path.write_bytes(python2_style_pickle([1, 2]))
    with pytest.raises(DataFormatError, match="root"):
        load_gt_data(path)
    with pytest.raises(FileNotFoundError):
        load_gt_data(tmp_path / "none.pkl")


def test_system_result_errors(tmp_path):
    path = tmp_path / "system_x.json"
    good = {"camera_calibration": {"vp1": [-370.8, -37.2], "vp2": [7801.9, -290.3], "pp": [960.5, 540.5], "scale": 0.0143},
            "cars": [{"id": 0, "frames": [1, 2], "posX": [1.0, 2.0], "posY": [3.0, 4.0]}]}
    path.write_text(json.dumps(good))
    assert load_system_result(path).camera().has_parameters
    for mutate, field in ((lambda d: d["camera_calibration"].pop("scale"), "camera_calibration.scale"),
                          (lambda d: d["camera_calibration"].update(vp1=[1.0, "a"]), "camera_calibration.vp1"),
                          (lambda d: d["cars"][0].update(posY=[3.0]), "cars[0]"),
                          (lambda d: d["cars"][0].pop("frames"), "cars[0].frames")):
        bad = json.loads(json.dumps(good))
        mutate(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(DataFormatError) as info:
            load_system_result(path)
        assert "system_x.json" in str(info.value) and f"'{field}'" in str(info.value)
    path.write_text("{not json")
    with pytest.raises(DataFormatError, match="json"):
        load_system_result(path)

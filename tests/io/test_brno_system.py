"""BrnoCompSpeed system output: writer and strict reader, round trips on the reference files."""
from __future__ import annotations

import json

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel
from centerloc3d.io.brno_system import (
    calibration_from_camera,
    read_system_output,
    validate_system_output,
    write_system_output,
)
from centerloc3d.io.brnocompspeed import load_system_result
from centerloc3d.io.files import DataFormatError

OPTIMAL = "system_dubska_optimal_calib.json"
SIZE = (1920, 1080)


def reference_files(reference_dir):
    files = sorted((reference_dir / "brnocompspeed").glob("*/system_*.json"))
    assert files, "no system_*.json in the reference folder"
    return files


def rel_diff(P, Q) -> float:
    return float(np.abs(np.asarray(P) - np.asarray(Q)).max() / np.abs(np.asarray(Q)).max())


def assert_same_values(a, b, where="root"):
    """Key by key, value by value (numbers compared with ==, so 1800 equals 1800.0)."""
    assert type(a) is type(b) or (isinstance(a, (int, float)) and isinstance(b, (int, float))), where
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            assert_same_values(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_values(x, y, f"{where}[{i}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def test_reference_session_round_trip_values(brno_session, tmp_path):
    src = brno_session / OPTIMAL
    original = json.loads(src.read_text())
    result = read_system_output(src)
    assert len(result.cars) == 3 and result.cars[0]["id"] == 0 and len(result.cars[0]["frames"]) == 50
    out = write_system_output(tmp_path / "copy.json", result.calibration, result.cars)
    written = json.loads(out.read_text())
    assert sorted(written) == ["camera_calibration", "cars"]
    assert_same_values(original, written)
    # the layout of the dataset's own file: sorted keys, json's default separators, no trailing newline
    assert out.read_text() == json.dumps(original, sort_keys=True)
    # the lenient reader the brno commands use reads it too, to the same camera
    np.testing.assert_array_equal(load_system_result(out).camera(SIZE).P, result.camera(SIZE).P)


def test_every_reference_file_round_trips_through_its_camera(reference_dir, tmp_path):
    for src in reference_files(reference_dir):
        original = read_system_output(src)
        cam = original.camera(SIZE)
        out = write_system_output(tmp_path / src.parent.name / src.name, cam, original.cars)
        back = read_system_output(out)
        assert rel_diff(back.camera(SIZE).P, cam.P) <= 1e-9, src
        for key in ("vp1", "vp2", "pp"):
            np.testing.assert_allclose(back.calibration[key], original.calibration[key], rtol=1e-9, atol=1e-9, err_msg=str(src))
        assert back.calibration["scale"] == pytest.approx(original.calibration["scale"], rel=1e-9)
        assert back.cars == original.cars


@pytest.mark.parametrize("name", "ABCDE")
def test_paper_camera_written_then_read_gives_the_same_matrix(paper_scenes, tmp_path, name):
    f, tilt, pan, h, size = paper_scenes[name]
    cam = CameraModel(f, tilt, pan, h, size)
    cars = [{"id": 7, "frames": [3, 4, 5], "posX": np.array([100.5, 110.25, 120.0]), "posY": [500.0, 510.0, 520.0]}]
    out = write_system_output(tmp_path / "s.json", cam, cars)
    back = read_system_output(out)
    assert rel_diff(back.camera(size).P, cam.P) <= 1e-9
    got = back.camera(size)
    for field in ("focal", "tilt", "pan", "height"):
        assert getattr(got, field) == pytest.approx(getattr(cam, field), rel=1e-9, abs=1e-12)
    assert back.cars == [{"frames": [3, 4, 5], "id": 7, "posX": [100.5, 110.25, 120.0], "posY": [500.0, 510.0, 520.0]}]


def test_rolled_off_centre_camera_round_trips(tmp_path):
    cam = CameraModel(2000.0, 0.2, -0.3, 9.0, SIZE, principal_point=(955.3, 547.1), roll=0.03)
    back = read_system_output(write_system_output(tmp_path / "s.json", cam, []))
    assert rel_diff(back.camera(SIZE).P, cam.P) <= 1e-9 and back.cars == []


def test_cameras_the_form_cannot_hold_are_refused(tmp_path):
    with pytest.raises(ValueError, match="vp2 is at infinity"):
        calibration_from_camera(CameraModel(2000.0, 0.2, 0.0, 9.0, SIZE))
    skewed = CameraModel(2000.0, 0.2, 0.3, 9.0, SIZE).P.copy()
    skewed[0] += 0.05 * skewed[1]
    with pytest.raises(ValueError, match="general matrix"):
        write_system_output(tmp_path / "s.json", CameraModel.from_matrix(skewed, SIZE), [])
    assert not (tmp_path / "s.json").exists()


def good():
    return {"camera_calibration": {"pp": [960.5, 540.5], "scale": 0.0143, "vp1": [-370.8, -37.15], "vp2": [7801.85, -290.26]},
            "cars": [{"frames": [1, 2], "id": 0, "posX": [10.0, 11.0], "posY": [20.0, 21.0]},
                     {"frames": [5], "id": 1, "posX": [12.0], "posY": [22.0]}]}


def broken(change):
    data = good()
    change(data)
    return data


MALFORMED = [
    (lambda d: d.pop("cars"), "'cars'", "missing"),
    (lambda d: d.pop("camera_calibration"), "'camera_calibration'", "missing"),
    (lambda d: d["camera_calibration"].pop("scale"), "'camera_calibration.scale'", "missing"),
    (lambda d: d["camera_calibration"].update(scale=-1.0), "'camera_calibration.scale'", "> 0"),
    (lambda d: d["camera_calibration"].update(vp1=[1.0]), "'camera_calibration.vp1'", "2 numbers"),
    (lambda d: d["camera_calibration"].update(vp2=[1.0, "x"]), r"'camera_calibration.vp2\[1\]'", "number"),
    (lambda d: d["camera_calibration"].update(vp2=[-5000.0, -300.0]), "'camera_calibration'", "not orthogonal"),
    (lambda d: d.update(cars={"id": 0}), "'cars'", "list"),
    (lambda d: d["cars"][1].pop("posY"), r"'cars\[1\].posY'", "missing"),
    (lambda d: d["cars"][1].update(id=0), r"'cars\[1\].id'", "unique"),
    (lambda d: d["cars"][0].update(id="a"), r"'cars\[0\].id'", "integer"),
    (lambda d: d["cars"][0].update(frames=[1, 2.5]), r"'cars\[0\].frames\[1\]'", "integer"),
    (lambda d: d["cars"][0].update(frames=[-1, 2]), r"'cars\[0\].frames\[0\]'", ">= 0"),
    (lambda d: d["cars"][0].update(posX=12.0), r"'cars\[0\].posX'", "list"),
    (lambda d: d["cars"][0].update(posX=[1.0, None]), r"'cars\[0\].posX\[1\]'", "number"),
    (lambda d: d["cars"][0].update(posY=[1.0]), r"'cars\[0\]'", "same length"),
    (lambda d: d["cars"][1].update(frames=[], posX=[], posY=[]), r"'cars\[1\].frames'", "empty"),
]


@pytest.mark.parametrize("change, key, why", MALFORMED)
def test_malformed_files_are_refused_naming_file_and_key(tmp_path, change, key, why):
    path = tmp_path / "system_bad.json"
    path.write_text(json.dumps(broken(change)))
    with pytest.raises(DataFormatError, match=f"system_bad.json: field {key}: .*{why}"):
        read_system_output(path)


def test_not_json_not_an_object_missing_file(tmp_path):
    path = tmp_path / "system_x.json"
    path.write_text("{not json")
    with pytest.raises(DataFormatError, match="system_x.json: field 'json'"):
        read_system_output(path)
    path.write_text("[1, 2]")
    with pytest.raises(DataFormatError, match="system_x.json: field 'root'"):
        read_system_output(path)
    with pytest.raises(FileNotFoundError, match="nothere.json"):
        read_system_output(tmp_path / "nothere.json")


def test_writer_refuses_bad_tracks_naming_the_file_and_leaves_nothing(tmp_path):
    cam = CameraModel(2000.0, 0.2, 0.3, 9.0, SIZE)
    with pytest.raises(DataFormatError, match=r"out.json: field 'cars\[0\].posX\[0\]'.*finite"):
        write_system_output(tmp_path / "out.json", cam, [{"id": 0, "frames": [0], "posX": [float("nan")], "posY": [1.0]}])
    assert not list(tmp_path.iterdir())
    assert validate_system_output(good())["cars"][1]["frames"] == [5]

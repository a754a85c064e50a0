"""Joint session calibration: the safeguard on synthetic sessions, and on a real BrnoCompSpeed video."""
from __future__ import annotations

import numpy as np
import pytest

from centerloc3d.calibration import mark_errors
from centerloc3d.calibration.joint import calibrate_jointly
from centerloc3d.calibration.vwl import line_through
from centerloc3d.geometry import CameraModel
from centerloc3d.io.brnocompspeed import distance_errors, distance_marks, load_gt_data, load_system_result

SIZE = (1920, 1080)
TRUE = CameraModel(2200.0, 0.22, -0.25, 8.5, SIZE, (960.5, 540.5), roll=-0.02)


def synthetic(camera, noise_px, seed):
    rng = np.random.default_rng(seed)
    marks, flags = [], []
    for x in (-1.75, 1.75):
        for y in (25.0, 40.0, 55.0, 70.0):
            a, b = camera.project([[x, y, 0.0], [x, y + 7.0, 0.0]]) + rng.normal(0, noise_px, (2, 2))
            marks.append((a, b, 7.0))
            flags.append(True)
    for y in (30.0, 65.0):
        a, b = camera.project([[-1.75, y, 0.0], [1.75, y, 0.0]]) + rng.normal(0, noise_px, (2, 2))
        marks.append((a, b, 3.5))
        flags.append(False)
    lanes = np.array([line_through(*camera.project([[x, 20.0, 0.0], [x, 90.0, 0.0]])) for x in (-5.25, -1.75, 1.75, 5.25)])
    across = np.array([line_through(*camera.project([[-6.0, y, 0.0], [6.0, y, 0.0]])) for y in (28.0, 68.0)])
    return marks, flags, lanes, across


def held_error(camera, marks, idx):
    return float(np.mean(np.abs(mark_errors(camera, [marks[i] for i in idx]))))


@pytest.mark.parametrize("seed", range(3))
def test_a_bad_start_is_fixed_and_the_written_camera_is_never_worse(seed):
    marks, flags, lanes, across = synthetic(TRUE, 0.5, seed)
    bad = TRUE.replace(focal=2600.0, tilt=0.25, height=7.0, roll=0.0)
    res = calibrate_jointly(bad, marks, flags, seed=seed, lane_lines=lanes, measurement_lines=across)
    assert not res.kept_start and res.chosen is res.refined
    assert held_error(res.chosen, marks, res.held_out) < 0.02 and held_error(bad, marks, res.held_out) > 0.3
    assert "roll" in res.model  # measurement lines given: the roll is free
    # from the truth itself: whatever the noisy refinement does, the written camera is not worse
    res = calibrate_jointly(TRUE, marks, flags, seed=seed, lane_lines=lanes, measurement_lines=across)
    assert held_error(res.chosen, marks, res.held_out) <= held_error(TRUE, marks, res.held_out)
    assert res.chosen is (TRUE if res.kept_start else res.refined)


@pytest.fixture(scope="module")
def session5_right(brno_reference_session):
    return brno_reference_session("session5_right")


def test_real_session_refined_from_its_automatic_start(session5_right):
    # issue 13: seed 0 improves session5_right (3.14 % held-out for the automatic calibration)
    gt = load_gt_data(session5_right / "gt_data.pkl")
    start = load_system_result(session5_right / "system_auto_calib.json").camera(SIZE)
    flags = [m["toVP1"] for m in gt["distanceMeasurement"]]
    res = calibrate_jointly(start, distance_marks(gt), flags, seed=0, lane_lines=gt["laneDivLines"],
                            measurement_lines=gt["measurementLines"])
    e_start = distance_errors(start, gt, res.held_out)["all"]["rel_mean"]  # BrnoCompSpeed's road-plane distances
    e_out = distance_errors(res.chosen, gt, res.held_out)["all"]["rel_mean"]
    assert e_start == pytest.approx(3.14, abs=0.01)
    assert not res.kept_start and e_out < 1.5
    assert res.chosen.principal_point == start.principal_point

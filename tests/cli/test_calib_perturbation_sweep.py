"""scripts/calib_perturbation_sweep.py: the perturbed starts (every one a camera, deterministic) and a short sweep."""
import numpy as np

from centerloc3d.io.brnocompspeed import distance_marks, load_gt_data, load_system_result


def _calibration(brno_reference_session, name: str):
    session = brno_reference_session(name, needs="system_auto_calib.json")
    return session, load_system_result(session / "system_auto_calib.json").calibration


def test_every_perturbed_start_admits_a_focal_and_is_repeatable(brno_reference_session, script):
    sweep = script("calib_perturbation_sweep")
    # session5_left's vp2 is close enough to the image centre that a move of up to 1500 px can leave no focal
    session, cal = _calibration(brno_reference_session, "session5_left")
    marks = distance_marks(load_gt_data(session / "gt_data.pkl"))
    starts = [sweep.perturb(cal, marks, (1920, 1080), 0, k) for k in range(12)]
    pp = np.asarray(cal["pp"], float)
    for start in starts:
        assert -np.dot(start["vp1"] - pp, start["vp2"] - pp) > 0
        moved = np.linalg.norm(start["vp1"] - cal["vp1"])
        assert sweep.VP1_SHIFT_PX[0] - 1e-9 <= moved <= sweep.VP1_SHIFT_PX[1] + 1e-9
        # the drawn target error (10-12 %), or more where the moved vanishing points alone are off by more
        assert sweep.mean_rel_error(start, marks, (1920, 1080)) >= sweep.START_ERROR[0] - 1e-6
    again = sweep.perturb(cal, marks, (1920, 1080), 0, 5)
    assert all(np.array_equal(np.asarray(again[key]), np.asarray(starts[5][key])) for key in again)


def test_a_short_sweep_keeps_the_rule_on_a_development_video(brno_reference_session, script, capsys):
    sweep = script("calib_perturbation_sweep")
    session, _ = _calibration(brno_reference_session, "session5_left")
    rc = sweep.main(["--gt", str(session / "gt_data.pkl"), "--result", str(session / "system_auto_calib.json"),
                     "--perturbations", "2", "--splits", "1"])
    out = capsys.readouterr().out
    assert rc == 0 and "holds in every run" in out and "summary over 2 runs" in out

"""``calib auto`` on the real BrnoCompSpeed development screens (screen.png + video_mask.png, no marks).

Scored against each session's measured distances (gt_data.pkl). Skips, naming the file, when the reference
sessions are absent. The bounds are loose (they guard against regressions, they are not the benchmark:
``make bench-calib`` is).
"""
from __future__ import annotations

import numpy as np
import pytest

from centerloc3d.calibration.from_image import calibrate_image
from centerloc3d.calibration.marks import mark_errors
from centerloc3d.calibration.session import lines_intersection
from centerloc3d.io.brnocompspeed import distance_marks, load_gt_data

SESSIONS = {  # the road standard each road has (Czech lane dividers: 3 + 6 m; motorway D1: 6 + 12 m)
    "session0_left": (3.0, 6.0), "session5_center": (6.0, 12.0), "session5_left": (6.0, 12.0),
    "session5_right": (6.0, 12.0), "session6_center": (3.0, 6.0), "session6_left": (3.0, 6.0),
    "session6_right": (3.0, 6.0),
}


def _screen(folder):
    import cv2

    image = cv2.imread(str(folder / "screen.png"))
    mask = cv2.imread(str(folder / "video_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    return image, mask


@pytest.fixture(scope="module")
def found(brno_reference_session):
    out = {}
    for name in SESSIONS:
        folder = brno_reference_session(name, "screen.png")
        gt = load_gt_data(folder / "gt_data.pkl")
        out[name] = (calibrate_image(*_screen(folder)), gt)
    return out


@pytest.mark.parametrize("name", sorted(SESSIONS))
def test_screen_alone_gives_the_road_standard_the_vanishing_point_and_the_distances(found, name):
    result, gt = found[name]
    assert result.dash == SESSIONS[name]
    vp_gt = lines_intersection(gt["laneDivLines"])  # the annotated lane dividers' intersection
    assert np.linalg.norm(result.vanishing_point - vp_gt) < 40.0
    err = np.abs(mark_errors(result.result.camera, distance_marks(gt)))
    assert np.all(np.isfinite(err)) and np.mean(err) < 0.12
    assert 0.0 < result.result.confidence <= 1.0


def test_screen_alone_mean_error_over_the_development_videos(found):
    # 5.7 % when written (nominal priors); the target is 6 %
    errs = [np.mean(np.abs(mark_errors(r.result.camera, distance_marks(gt)))) for r, gt in found.values()]
    assert np.mean(errs) < 0.065

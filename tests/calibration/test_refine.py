"""Refinement with road marks: it fixes a perturbed camera, never hurts with few marks, validates marks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from centerloc3d.calibration import mark_errors, refine_with_marks
from centerloc3d.geometry import CameraModel

SIZE = (1920, 1080)
F, TILT, PAN, H = 2878.13, 0.17874, 0.26604, 10.11908  # scene A
TRUE = CameraModel(F, TILT, PAN, H, SIZE)
START = CameraModel(F * 1.10, TILT * 0.95, PAN * 1.05, H * 0.90, SIZE)


def synthetic_marks(rng, n, noise_px):
    """``n`` ground segments in view (lane dashes, lane widths, arbitrary ones), seen by TRUE with pixel noise."""
    marks = []
    while len(marks) < n:
        centre = np.array([rng.uniform(-8.0, 8.0), rng.uniform(15.0, 80.0)])
        kind = rng.integers(3)
        if kind == 0:
            direction, length = np.array([0.0, 1.0]), float(rng.choice([3.0, 6.0]))
        elif kind == 1:
            direction, length = np.array([1.0, 0.0]), 3.5
        else:
            a = rng.uniform(0.0, math.pi)
            direction, length = np.array([math.cos(a), math.sin(a)]), rng.uniform(2.0, 10.0)
        ends = np.array([np.append(centre - 0.5 * length * direction, 0.0), np.append(centre + 0.5 * length * direction, 0.0)])
        uv = TRUE.project(ends)
        if np.any(uv < 0) or np.any(uv[:, 0] >= SIZE[0]) or np.any(uv[:, 1] >= SIZE[1]):
            continue
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        marks.append((uv[0], uv[1], float(np.linalg.norm(ends[1] - ends[0]))))
    return marks


def mean_abs_error(camera, marks):
    return float(np.mean(np.abs(mark_errors(camera, marks))))


def test_mark_errors_hand_value():
    # a 5 m segment along the road recorded as 4 m: relative error +25 %
    uv = TRUE.project(np.array([[1.0, 30.0, 0.0], [1.0, 35.0, 0.0]]))
    errors = mark_errors(TRUE, [(uv[0], uv[1], 4.0), (uv[0], uv[1], 5.0)])
    np.testing.assert_allclose(errors, [0.25, 0.0], atol=1e-9)


def test_true_camera_stays_put_on_exact_marks():
    marks = synthetic_marks(np.random.default_rng(10), 8, 0.0)
    cam, residuals = refine_with_marks(TRUE, marks)
    np.testing.assert_allclose(residuals, 0.0, atol=1e-6)
    assert cam.focal == pytest.approx(F, rel=1e-3)
    assert cam.height == pytest.approx(H, rel=1e-3)


@pytest.mark.parametrize("seed", range(4))
def test_refine_many_noisy_marks_fixes_perturbed_start(seed):
    rng = np.random.default_rng(seed)
    train = synthetic_marks(rng, 10, 0.5)
    held_out = synthetic_marks(rng, 20, 0.0)
    assert mean_abs_error(START, held_out) > 0.05  # the perturbed start is really off
    refined, residuals = refine_with_marks(START, train)
    assert mean_abs_error(refined, held_out) < 0.03
    np.testing.assert_allclose(residuals, mark_errors(refined, train), atol=1e-12)


@pytest.mark.parametrize("n_marks", [1, 2])
@pytest.mark.parametrize("seed", range(5))
def test_refine_few_marks_never_worse_than_start(seed, n_marks):
    rng = np.random.default_rng(100 + seed)
    train = synthetic_marks(rng, n_marks, 0.5)
    held_out = synthetic_marks(rng, 20, 0.0)
    refined, _ = refine_with_marks(START, train)
    assert mean_abs_error(refined, held_out) <= mean_abs_error(START, held_out)


def test_refine_report_names_the_model():
    train = synthetic_marks(np.random.default_rng(3), 10, 0.5)
    _, _, report = refine_with_marks(START, train, return_report=True)
    assert report["model"] in report["cv_error"]
    assert report["cv_error"][report["model"]] == min(report["cv_error"].values())


def test_refine_keep_vanishing_point():
    train = synthetic_marks(np.random.default_rng(4), 10, 0.5)
    refined, _ = refine_with_marks(START, train, keep_vanishing_point=True)
    np.testing.assert_allclose(refined.vanishing_point(), START.vanishing_point(), atol=1e-6)


# --------------------------------------------------------------------------- mark validation
P1, P2 = (900.0, 700.0), (1000.0, 800.0)


@pytest.mark.parametrize("marks, match", [
    ([(P1, P1, 3.0)], "zero-length"),
    ([(P1, P2, -3.0)], "> 0"),
    ([(P1, P2, 0.0)], "> 0"),
    ([(P1, P2, math.nan)], "non-finite"),
    ([((math.nan, 700.0), P2, 3.0)], "non-finite"),
    ([(P1, (1000.0, math.inf), 3.0)], "non-finite"),
    ([(P1, P2)], "mark 0"),
    ([], "at least one"),
])
def test_invalid_marks_raise(marks, match):
    with pytest.raises(ValueError, match=match):
        refine_with_marks(START, marks)
    if marks:
        with pytest.raises(ValueError, match=match):
            mark_errors(START, marks)


def test_invalid_mark_is_named_by_index():
    with pytest.raises(ValueError, match="mark 1"):
        refine_with_marks(START, [(P1, P2, 3.0), (P2, P2, 3.0)])


def test_refine_needs_a_paper_form_camera():
    general = CameraModel.from_matrix(np.diag([1.1, 1.0, 1.0]) @ START.P, SIZE)
    with pytest.raises(ValueError, match="paper-form"):
        refine_with_marks(general, [(P1, P2, 3.0)])

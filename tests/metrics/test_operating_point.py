"""The operating-point section of an evaluation: vehicles found by distance and detections on nothing at one score,
on a hand-built pair of images whose every count is worked out by hand."""
import json

import numpy as np
import pytest

from centerloc3d.metrics import evaluate, write_report
from centerloc3d.metrics.operating_point import distance_bands, summary_line

CAR, BUS = (4.4, 1.8, 1.5), (11.3, 2.7, 2.85)
REGIONS = {"A": (120.0, 25.0)}


def box(x, y, dims):
    return [x, y, dims[2] / 2, *dims, 0.0]  # yaw 0: the length along +y


def rect(k):
    return [200.0 * k, 100.0, 80.0, 60.0]  # k-th of disjoint rectangles


@pytest.fixture(scope="module")
def data():
    # image 0: four truths; image 1: none
    truths = [{"boxes3d": np.array([box(0, 30, CAR), box(3, 70, CAR), box(0, 110, CAR), box(8, 50, BUS)]),
               "boxes2d": np.array([rect(0), rect(1), rect(2), rect(3)]), "cls": np.array([0, 0, 0, 2])},
              {"boxes3d": np.zeros((0, 7)), "boxes2d": np.zeros((0, 4)), "cls": np.zeros(0, int)}]
    dets = [{"boxes3d": np.array([box(0, 30, CAR),          # t0 exactly: 2D, 3D 0.5 and 0.7
                                  box(3, 71, CAR),          # t1 1 m along: 3D IoU 3.4 / 5.4 = 0.63
                                  box(0, 111.5, CAR),       # t2 1.5 m along: 3D IoU 2.9 / 5.9 = 0.49, 2D only
                                  box(8, 50, BUS),          # t3 as a Car: its class is not found, not on nothing
                                  box(30, 200, CAR),        # on nothing
                                  box(0, 30, CAR),          # a duplicate of t0
                                  box(8, 50, BUS)]),        # t3 as a Bus, below the operating point
              "boxes2d": np.array([rect(0), rect(1), rect(2), rect(3), rect(9), rect(0), rect(3)]),
              "cls": np.array([0, 0, 0, 0, 0, 0, 2]), "scores": np.array([0.9, 0.8, 0.7, 0.3, 0.5, 0.4, 0.1])},
             {"boxes3d": np.array([box(0, 40, CAR), box(0, 60, CAR)]), "boxes2d": np.array([rect(1), rect(2)]),
              "cls": np.array([0, 0]), "scores": np.array([0.6, 0.15])}]
    return dets, truths


def test_counts_by_hand_at_the_operating_point(data):
    dets, truths = data
    op = evaluate(dets, truths, REGIONS, ["A", "A"], operating_threshold=0.2)["operating_point"]
    assert op["threshold"] == 0.2 and op["n_images"] == 2 and op["band_width"] == 20.0
    assert op["bands"] == [[0, 20], [20, 40], [40, 60], [60, 80], [80, 100], [100, 120]]  # up to 110 m
    assert op["n_det"] == 7  # 6 of image 0 and 1 of image 1 score >= 0.2
    assert op["on_nothing"] == 2 and op["per_image_on_nothing"] == [1, 1]
    assert op["unmatched_3d@0.5"] == 5  # t2's, t3 as a car, the stray, the duplicate; image 1's
    car = op["classes"]["Car"]
    assert [r["n_gt"] for r in car] == [0, 1, 0, 1, 0, 1]
    assert [(r["found_2d@0.5"], r["found_3d@0.5"], r["found_3d@0.7"]) for r in car] == [
        (0, 0, 0), (1, 1, 1), (0, 0, 0), (1, 1, 0), (0, 0, 0), (1, 0, 0)]
    assert (car[-1]["within_n_gt"], car[-1]["within_found_2d@0.5"], car[-1]["within_found_3d@0.5"],
            car[-1]["within_found_3d@0.7"]) == (3, 3, 2, 1)
    bus = op["classes"]["Bus"]
    assert bus[2]["n_gt"] == 1 and bus[2]["found_2d@0.5"] == bus[2]["found_3d@0.5"] == 0
    everything = op["all"][-1]
    assert everything["within_n_gt"] == 4 and everything["within_found_3d@0.5"] == 2
    assert summary_line(op, class_name="Car").startswith(
        "at score >= 0.2: Car truths found at 3D IoU 0.5 2 of 3 (67 %), within 120 m 2 of 3 (67 %) "
        "(3D IoU 0.7 1, 2D IoU 0.5 3); 7 detections of any class, 2 on nothing (at most 1 in one of 2 images)")


def test_a_lower_operating_point_keeps_the_lower_scores(data):
    dets, truths = data
    op = evaluate(dets, truths, REGIONS, ["A", "A"], operating_threshold=0.05)["operating_point"]
    assert op["n_det"] == 9 and op["on_nothing"] == 3 and op["per_image_on_nothing"] == [1, 2]
    bus = op["classes"]["Bus"][2]
    assert bus["found_2d@0.5"] == bus["found_3d@0.5"] == bus["found_3d@0.7"] == 1


def test_without_a_threshold_there_is_no_section(data, tmp_path):
    dets, truths = data
    res = evaluate(dets, truths, REGIONS, ["A", "A"])
    assert res["operating_point"] is None
    write_report(res, tmp_path)
    assert "operating point" not in (tmp_path / "report.md").read_text()
    assert "operating_point" not in json.loads((tmp_path / "metrics.json").read_text())


def test_report_files_carry_the_section(data, tmp_path):
    dets, truths = data
    write_report(evaluate(dets, truths, REGIONS, ["A", "A"], operating_threshold=0.2), tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "## At the operating point (score >= 0.2)" in text
    assert "| Car | 100-120 | 1 | 1 / 1 (100 %) | 0 / 1 (0 %) | 0 / 1 (0 %) | 3 | 2 / 3 (67 %) | 1 / 3 (33 %) |" in text
    saved = json.loads((tmp_path / "metrics.json").read_text())["operating_point"]
    assert saved["classes"]["Car"][-1]["within_found_3d@0.5"] == 2


@pytest.mark.parametrize("distances, n", [([], 1), ([0.0], 1), ([19.9], 1), ([20.0], 2), ([145.6, 3.0], 8)])
def test_distance_bands_cover_every_distance(distances, n):
    bands = distance_bands(np.array(distances))
    assert len(bands) == n and bands[0][0] == 0.0 and all(b - a == 20.0 for a, b in bands)
    assert all(d < bands[-1][1] for d in distances)


def test_a_threshold_that_is_not_a_number_is_refused(data):
    dets, truths = data
    with pytest.raises(ValueError, match="finite score"):
        evaluate(dets, truths, REGIONS, ["A", "A"], operating_threshold=float("nan"))

"""average_precision, match_detections and evaluate_ap against values worked out by hand."""
import math

import numpy as np
import pytest

from centerloc3d.metrics import average_precision, evaluate_ap, iou2d, match_detections


def curves(tp_sorted, n_gt):
    tp = np.asarray(tp_sorted, dtype=bool)
    ctp = np.cumsum(tp)
    return ctp / n_gt, ctp / np.arange(1, len(tp) + 1)


@pytest.mark.parametrize("method", ["11point", "all"])
def test_perfect_predictions_give_one(method):
    assert average_precision(*curves([1, 1, 1, 1], 4), method) == pytest.approx(1.0)


def test_false_positive_ranked_first_with_one_truth():
    # detections [FP, TP] for one truth: recall [0, 1], precision [0, 1/2]
    recall, precision = curves([0, 1], 1)
    np.testing.assert_allclose(recall, [0, 1])
    np.testing.assert_allclose(precision, [0, 0.5])
    # all-point: envelope 0.5 over the single recall step 0 -> 1: AP = 1 * 0.5
    assert average_precision(recall, precision, "all") == pytest.approx(0.5)
    # 11-point: every t in {0, ..., 1} has recall >= t at the 2nd detection (precision 0.5),
    # and at t = 0 the 1st detection only adds precision 0: 11 * 0.5 / 11 = 0.5
    assert average_precision(recall, precision, "11point") == pytest.approx(0.5)


def test_tp_fp_tp_with_two_truths():
    # recall [1/2, 1/2, 1], precision [1, 1/2, 2/3]
    recall, precision = curves([1, 0, 1], 2)
    # all-point: envelope [1, 2/3, 2/3]; steps 0 -> 1/2 at precision 1, 1/2 -> 1 at 2/3: 1/2 + 1/3 = 5/6
    assert average_precision(recall, precision, "all") == pytest.approx(5 / 6)
    # 11-point: t = 0 .. 0.5 (6 thresholds) -> 1; t = 0.6 .. 1 (5 thresholds) -> 2/3: (6 + 10/3) / 11 = 28/33
    assert average_precision(recall, precision, "11point") == pytest.approx(28 / 33)


def test_recall_of_exactly_three_tenths_reaches_the_point_t_0_3():
    # 3 of 10 truths found, no false positive: precision 1 up to recall 0.3
    recall, precision = curves([1, 1, 1], 10)
    assert average_precision(recall, precision, "11point") == pytest.approx(4 / 11)  # t = 0, 0.1, 0.2, 0.3
    assert average_precision(recall, precision, "all") == pytest.approx(0.3)


def test_empty_curve_and_bad_method():
    assert average_precision([], [], "11point") == 0.0
    assert average_precision([], [], "all") == 0.0
    with pytest.raises(ValueError, match="method"):
        average_precision([1.0], [1.0], "coco")
    with pytest.raises(ValueError, match=r"\(2,\)"):
        average_precision([0.5, 1.0], [1.0], "all")


def test_one_to_one_versus_many_to_many():
    # two detections on one truth (IoU 0.9 and 0.8) and one far from it
    scores = np.array([0.2, 0.9, 0.5])
    iou = np.array([[0.8], [0.9], [0.1]])
    tp, matched = match_detections(scores, iou, 0.5, one_to_one=True)
    # by descending score: det 1 takes the truth, det 0 is a duplicate, det 2 misses
    np.testing.assert_array_equal(tp, [False, True, False])
    np.testing.assert_array_equal(matched, [-1, 0, -1])
    tp, matched = match_detections(scores, iou, 0.5, one_to_one=False)
    np.testing.assert_array_equal(tp, [True, True, False])  # the official counting reuses the truth
    np.testing.assert_array_equal(matched, [0, 0, -1])


def test_voc_duplicate_does_not_fall_back_to_second_best_truth():
    scores = np.array([0.9, 0.8])
    iou = np.array([[0.9, 0.6], [0.8, 0.7]])  # det 1's best truth (0) is taken by det 0
    tp, matched = match_detections(scores, iou, 0.5)
    np.testing.assert_array_equal(tp, [True, False])
    np.testing.assert_array_equal(matched, [0, -1])


def test_threshold_is_strict_and_empty_inputs():
    tp, _ = match_detections([1.0], [[0.5]], 0.5)
    assert not tp[0]
    tp, matched = match_detections([1.0, 0.5], np.zeros((2, 0)), 0.5)
    assert not tp.any() and (matched == -1).all()
    tp, matched = match_detections([], np.zeros((0, 3)), 0.5)
    assert tp.shape == (0,) and matched.shape == (0,)
    with pytest.raises(ValueError, match=r"\(3, 1\)"):
        match_detections([1.0, 0.5], np.zeros((3, 1)), 0.5)


def rect(left, top, w=10.0, h=10.0):
    return [left, top, w, h]


def dataset():
    truths = [
        {"boxes": np.array([rect(0, 0)]), "cls": np.array([0])},
        {"boxes": np.array([rect(0, 0), rect(100, 100, 20, 20)]), "cls": np.array([0, 1])},
    ]
    detections = [
        # image 0: a car TP (0.9) and a car FP far away ranked above it (0.95)
        {"boxes": np.array([rect(0, 0), rect(50, 50)]), "scores": np.array([0.9, 0.95]), "cls": np.array([0, 0])},
        # image 1: the car detected with the truck class (0.5, FP for class 1, car missed), the truck TP (0.6)
        {"boxes": np.array([rect(0, 0), rect(100, 100, 20, 20)]), "scores": np.array([0.5, 0.6]), "cls": np.array([1, 1])},
    ]
    return detections, truths


def test_evaluate_ap_per_class_by_hand():
    detections, truths = dataset()
    res = evaluate_ap(detections, truths, iou2d, 0.5, "all")
    car, truck = res[0], res[1]
    # car: sorted [FP 0.95, TP 0.9], 2 truths: recall [0, 1/2], precision [0, 1/2]
    np.testing.assert_allclose(car["recall"], [0, 0.5])
    np.testing.assert_allclose(car["precision"], [0, 0.5])
    np.testing.assert_array_equal(car["tp"], [0, 1])
    np.testing.assert_array_equal(car["fp"], [1, 1])
    # all-point: the envelope 1/2 over the step 0 -> 1/2, nothing beyond: 1/4
    assert car["ap"] == pytest.approx(0.25)
    assert (car["n_gt"], car["n_det"]) == (2, 2)
    np.testing.assert_array_equal(car["det_index"], [[0, 1], [0, 0]])
    np.testing.assert_array_equal(car["matched_gt"], [-1, 0])
    # 11-point: t = 0 .. 0.5 (6 thresholds) at precision 1/2, the 5 above at 0: 3/11
    assert evaluate_ap(detections, truths, iou2d, 0.5, "11point")[0]["ap"] == pytest.approx(3 / 11)
    # truck: [TP 0.6, FP 0.5] with 1 truth: recall [1, 1], precision [1, 1/2] -> 1 both ways
    assert truck["ap"] == pytest.approx(1.0)
    np.testing.assert_array_equal(truck["det_index"], [[1, 1], [1, 0]])
    np.testing.assert_array_equal(truck["matched_gt"], [1, -1])


def test_evaluate_ap_precomputed_ious_classes_and_validation():
    detections, truths = dataset()
    ious = [iou2d(d["boxes"], t["boxes"]) for d, t in zip(detections, truths)]
    a = evaluate_ap(detections, truths, iou2d, 0.5, "all")
    b = evaluate_ap(detections, truths, threshold=0.5, method="all", ious=ious, classes=[0, 1, 2])
    assert a[0]["ap"] == b[0]["ap"] and a[1]["ap"] == b[1]["ap"]
    assert math.isnan(b[2]["ap"]) and b[2]["n_gt"] == 0  # no truth of class 2
    with pytest.raises(ValueError, match="one entry per image"):
        evaluate_ap(detections[:1], truths, iou2d)
    with pytest.raises(KeyError, match="scores"):
        evaluate_ap([{"boxes": np.zeros((0, 4)), "cls": np.zeros(0)}], truths[:1], iou2d)
    # an image without detections and one without truths
    empty = {"boxes": np.zeros((0, 4)), "scores": np.zeros(0), "cls": np.zeros(0, int)}
    res = evaluate_ap([empty, detections[0]], [truths[0], {"boxes": np.zeros((0, 4)), "cls": np.zeros(0, int)}], iou2d, 0.5, "all")
    assert res[0]["ap"] == 0.0 and res[0]["n_gt"] == 1 and res[0]["n_det"] == 2

"""Detections against hand-drawn 2D boxes (centerloc3d.metrics.hand_boxes): hand-worked cases and the repository's file."""
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.metrics.hand_boxes import match_hand_boxes, read_hand_boxes

VEHICLES = [[0, 0, 10, 10], [100, 0, 120, 20]]
IGNORE = [[200, 200, 240, 240]]


def test_a_good_detection_finds_a_vehicle_and_a_shifted_one_does_not():
    # shift 2 px on a 10 px box: intersection 8 x 10 = 80, union 120 -> IoU 0.667 >= 0.5
    m = match_hand_boxes([[2, 0, 12, 10]], [0.9], VEHICLES, IGNORE)
    assert (m["found"], m["false_positives"], m["found_index"]) == (1, 0, [0])
    # shift 5 px: intersection 50, union 150 -> IoU 0.333: not found, and on nothing else: a false positive
    m = match_hand_boxes([[5, 0, 15, 10]], [0.9], VEHICLES, IGNORE)
    assert (m["found"], m["false_positives"]) == (0, 1)


def test_duplicates_and_ignored_detections_count_neither_way():
    dets = [[0, 0, 10, 10], [1, 0, 11, 10], [205, 205, 240, 240], [500, 500, 510, 510]]
    scores = [0.9, 0.8, 0.7, 0.6]
    m = match_hand_boxes(dets, scores, VEHICLES, IGNORE)
    # the first finds vehicle 0, the second is its duplicate (IoU 0.82), the third lies on the ignore box
    # (IoU 35^2 / 40^2 = 0.77), the fourth is on nothing
    assert (m["vehicles"], m["found"], m["false_positives"]) == (2, 1, 1)


def test_higher_scores_match_first():
    # two detections compete for vehicle 0: the higher-scored one (listed second) takes it, the other is a duplicate
    m = match_hand_boxes([[1, 0, 11, 10], [0, 0, 10, 10]], [0.4, 0.9], VEHICLES, [])
    assert (m["found"], m["false_positives"]) == (1, 0)
    assert m["pairs"] == [(0, 1)]  # vehicle 0 found by detection 1


def test_pairs_name_each_vehicle_and_the_detection_that_found_it():
    m = match_hand_boxes([[101, 0, 121, 20], [500, 500, 510, 510], [0, 1, 10, 11]], [0.9, 0.8, 0.7], VEHICLES, IGNORE)
    assert m["pairs"] == [(1, 0), (0, 2)] and m["found_index"] == [0, 1] and m["false_positives"] == 1


def test_bad_rectangles_and_scores_are_refused():
    with pytest.raises(ValueError, match="x2 >= x1"):
        match_hand_boxes([[10, 0, 0, 10]], [0.5], VEHICLES)
    with pytest.raises(ValueError, match="1 scores for 2 detections"):
        match_hand_boxes([[0, 0, 1, 1], [0, 0, 2, 2]], [0.5], VEHICLES)


def test_the_repository_hand_boxes_of_scene_A_read_and_contain_the_official_label():
    path = Path(__file__).resolve().parents[2] / "scenes" / "labels" / "A_real_frames_2d.yaml"
    boxes = read_hand_boxes(path)
    assert sum(len(b["vehicles"]) for b in boxes.values()) == 32  # 28 moving, the parked red car in each of 4 frames
    # the one official label of session0_center_000000 (bbox2d 389, 268, 65 x 51) is one of our boxes (IoU > 0.8)
    official = np.array([[389, 268, 454, 319]])
    m = match_hand_boxes(official, [1.0], boxes["session0_center_000000"]["vehicles"], iou=0.8)
    assert m["found"] == 1
    assert all(t in ("Car", "Truck", "Bus") for b in boxes.values() for t in b["types"])


def test_a_malformed_file_names_the_frame(tmp_path):
    bad = tmp_path / "b.yaml"
    bad.write_text("f1:\n  vehicles: [[0, 0, 10]]\n")
    with pytest.raises(ValueError, match=r"b\.yaml: field 'f1'"):
        read_hand_boxes(bad)

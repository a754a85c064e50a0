"""Pseudo-labels (centerloc3d.engine.pseudo_label, ``centerloc3d pseudo-label``): the checks, and the command on real files."""
import json

import numpy as np
import pytest

from centerloc3d.decode import Detections
from centerloc3d.engine.pseudo_label import CHECKS, PseudoLabelChecks
from centerloc3d.geometry import CameraModel, box_vertices, perspective_from_center

CAM = CameraModel(focal=1000.0, tilt=0.2, pan=0.1, height=9.0, image_size=(960, 540))


def _detections(rows):
    """Detections from ``(class, score, centre (3,), dims (3,), vertex shift px)``: vertices projected from the box."""
    cls = np.array([r[0] for r in rows])
    score = np.array([r[1] for r in rows], dtype=float)
    center = np.array([r[2] for r in rows], dtype=float)
    dims = np.array([r[3] for r in rows], dtype=float)
    vertices = box_vertices(center, dims, 0.0, perspective_from_center(center))
    vertex2d = CAM.project(vertices.reshape(-1, 3)).reshape(-1, 8, 2) + np.array([r[4] for r in rows])[:, None, None]
    box3d = np.concatenate([center, dims, np.zeros((len(rows), 1))], 1)
    return Detections(cls=cls, score=score, centroid2d=vertex2d.mean(1), vertex2d=vertex2d, dims=dims,
                      center3d=center, box3d=box3d)


CAR = (4.4, 1.8, 1.45)


def test_each_check_removes_what_it_is_for():
    det = _detections([
        (0, 0.90, (5.0, 40.0, 0.725), CAR, 0.0),          # a good car
        (0, 0.80, (5.3, 40.5, 0.725), CAR, 0.0),          # the same car again, lower score: overlap (IoU ~0.7)
        (0, 0.85, (9.0, 30.0, 0.725), (9.0, 1.8, 1.45), 0.0),  # a 9 m car: size
        (1, 0.70, (9.0, 60.0, 1.2), (8.0, 2.3, 2.4), 25.0),     # a truck whose vertices miss its 3D box: camera
        (0, 0.75, (40.0, 50.0, 0.725), CAR, 0.0),         # 40 m across: off the road
        (0, 0.20, (2.0, 55.0, 0.725), CAR, 0.0),          # not confident
        (2, 0.60, (12.0, 70.0, 1.45), (12.0, 2.6, 2.9), 0.0),  # a good bus
    ])
    checks = PseudoLabelChecks(score_threshold=0.5, road_x=(0.0, 20.0), road_y=(20.0, 120.0))
    assert checks.failures(det, CAM.P) == [None, "overlap", "size", "camera", "road", "score", None]
    kept = checks(det, CAM, type("F", (), {"image": np.zeros((540, 960, 3), np.uint8), "name": "f"}))
    assert kept.names == ["Car", "Bus"] and np.allclose(kept.score, [0.90, 0.60])
    assert checks.kept == 2 and checks.removed == dict(zip(CHECKS, [1, 1, 1, 1, 1]))


def test_a_shift_of_a_fifth_of_the_box_fails_the_camera_check_and_a_twentieth_passes():
    base = _detections([(0, 0.9, (5.0, 40.0, 0.725), CAR, 0.0)])
    diag = np.linalg.norm(base.vertex2d[0].max(0) - base.vertex2d[0].min(0))
    for shift, verdict in ((0.05 * diag / np.sqrt(2), None), (0.2 * diag / np.sqrt(2), "camera")):
        det = _detections([(0, 0.9, (5.0, 40.0, 0.725), CAR, shift)])  # (shift, shift) px: |d| = shift sqrt(2)
        assert PseudoLabelChecks().failures(det, CAM.P) == [verdict]


def test_road_mask_keeps_base_points_on_white_pixels_only():
    det = _detections([(0, 0.9, (5.0, 40.0, 0.725), CAR, 0.0), (0, 0.9, (-6.0, 45.0, 0.725), CAR, 0.0)])
    u = CAM.project([[5.0, 40.0, 0.0], [-6.0, 45.0, 0.0]])[:, 0]
    mask = np.zeros((540, 960), dtype=bool)
    cut = int(round(u.mean()))
    mask[:, cut:] = True  # road to the right of the midpoint between the two base points
    verdict = PseudoLabelChecks(road_mask=mask).failures(det, CAM.P)
    assert verdict == [None if u[0] > cut else "road", None if u[1] > cut else "road"] and verdict.count(None) == 1


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="score_threshold"):
        PseudoLabelChecks(score_threshold=1.5)
    with pytest.raises(ValueError, match="max_reprojection"):
        PseudoLabelChecks(max_reprojection=-1)


def test_the_command_writes_a_training_root_of_checked_labels(one_step_checkpoint, tmp_path):
    from centerloc3d.cli import main
    from centerloc3d.data.dataset import Source, SVLD3DDataset
    from centerloc3d.io.svld3d import read_annotation, read_calibration

    scene, root, ckpt = one_step_checkpoint("pseudo")
    out, plain = tmp_path / "pseudo", tmp_path / "plain"
    # a one-step network: near-random detections, most of which the checks must drop
    assert main(["predict", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(plain), "--score-threshold", "0.0", "--quiet"]) == 0
    decoded = sum(1 for _ in open(plain / "detections.jsonl"))
    # sizes and vertices unchecked here (an untrained network's are arbitrary; the checks are tested above): what is
    # left is the overlap check (an untrained network's boxes rarely overlap), and the plumbing to a training root
    assert main(["pseudo-label", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"),
                 "--out", str(out), "--score-threshold", "0.0", "--max-reprojection", "1e6", "--size-tolerance", "1e6",
                 "--quiet"]) == 0
    report = json.loads((out / "pseudo_labels.json").read_text())
    assert report["frames"] == 4 and report["kept"] + sum(report["removed"].values()) == decoded > 0
    assert report["kept"] > 0 and report["removed"]["size"] == report["removed"]["camera"] == 0
    for xml in sorted((out / "Annotations").glob("*.xml")):  # every label is one of the frame's detections, in order
        kept = [(o.type, o.extra["score"]) for o in read_annotation(xml).objects]
        decoded_here = [(o.type, o.extra["score"]) for o in read_annotation(plain / "Annotations" / xml.name).objects]
        assert kept == [d for d in decoded_here if d in kept]
    assert sum(len(read_annotation(f).objects) for f in (out / "Annotations").glob("*.xml")) == report["kept"]
    camera = read_calibration(next((out / "Calib").glob("*.xml")), (480, 270))
    assert np.allclose(camera.P / camera.P[2, 3], read_calibration(root / "Calib" / "pseudo.xml", (480, 270)).P / camera.P[2, 3])
    labelled = {f.stem for f in (out / "Annotations").glob("*.xml") if read_annotation(f).objects}
    assert report["labelled_frames"] == len(labelled) > 0, report
    ds = SVLD3DDataset([Source(root=str(out), split="all")], input_size=(128, 96), resize="resize")
    assert len(ds) == len(labelled)  # the trainer reads it like any other source: the frames with a label


# --------------------------------------------------------------------------- the scene's size factors
def _a_real():
    from pathlib import Path

    from centerloc3d.scene import load_scene

    return load_scene(Path(__file__).parents[2] / "scenes" / "A_real.yaml")


def test_the_scene_size_factors_are_each_carriageways_size_scale_times_its_jitter():
    # scenes/A_real.yaml: toward 3 x 3.48 m from 3.24 m at 0.9, away 3 x 2.83 m from 16.57 m at 0.8; jitter 0.15
    scene = _a_real()
    assert scene.traffic.size_jitter == 0.15
    checks = PseudoLabelChecks(road=scene.road, size_jitter=0.15)
    np.testing.assert_allclose(checks.factors_at(np.array([3.24 + 1.5 * 3.48, 16.57 + 1.5 * 2.83])),
                               [(0.9 * 0.85, 0.9 * 1.15), (0.8 * 0.85, 0.8 * 1.15)], rtol=1e-12)


def test_a_car_drawn_small_on_the_far_side_passes_there_and_not_on_the_near_side():
    small, long_ = (3.0, 1.0, 0.80), (6.0, 1.8, 1.45)  # w 1.0 < 1.55 x 0.9 x 0.765 = 1.067 but > 1.55 x 0.9 x 0.68 = 0.949
    det = _detections([(0, 0.9, (8.0, 40.0, 0.4), small, 0.0), (0, 0.9, (20.0, 60.0, 0.4), small, 0.0),
                       (0, 0.9, (8.0, 80.0, 0.725), long_, 0.0), (0, 0.9, (20.0, 100.0, 0.725), long_, 0.0)])
    # without the scene the prior's range: the small car fails on both sides, the 6 m one (< 5.6 x 1.1) passes on both
    assert PseudoLabelChecks().failures(det, CAM.P) == ["size", "size", None, None]
    # with A_real's (near 0.765-1.035, far 0.68-0.92): l 6.0 > 5.6 x 1.1 x 0.92 = 5.67 on the far side only
    checks = PseudoLabelChecks(road=_a_real().road, size_jitter=0.15)
    assert checks.failures(det, CAM.P) == ["size", None, None, "size"]
    # the carriageway whose centre line is nearest (8.46 m and 20.815 m)
    np.testing.assert_allclose(checks.factors_at(np.array([0.0, 14.0, 15.0, 30.0])),
                               [(0.765, 1.035), (0.765, 1.035), (0.68, 0.92), (0.68, 0.92)])
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="size_jitter"):
            PseudoLabelChecks(road=_a_real().road, size_jitter=bad)


# --------------------------------------------------------------------------- ignore regions
def test_removed_detections_above_the_ignore_threshold_become_ignore_regions():
    det = _detections([
        (0, 0.90, (5.0, 40.0, 0.725), CAR, 0.0),          # kept
        (0, 0.80, (5.3, 40.5, 0.725), CAR, 0.0),          # overlap: a duplicate of the kept one, not ignored
        (0, 0.85, (9.0, 30.0, 0.725), (9.0, 1.8, 1.45), 0.0),  # size: ignored
        (1, 0.70, (9.0, 60.0, 1.2), (8.0, 2.3, 2.4), 25.0),     # camera: ignored
        (0, 0.75, (40.0, 50.0, 0.725), CAR, 0.0),         # road: ignored
        (0, 0.20, (2.0, 55.0, 0.725), CAR, 0.0),          # below the score threshold, above the ignore one: ignored
        (0, 0.05, (12.0, 70.0, 0.725), CAR, 0.0),         # below both: nothing
    ])
    frame = type("F", (), {"image": np.zeros((540, 960, 3), np.uint8), "name": "f"})
    checks = PseudoLabelChecks(score_threshold=0.5, road_x=(0.0, 20.0), road_y=(20.0, 120.0), ignore_threshold=0.1)
    kept = checks(det, CAM, frame)
    assert len(kept) == 1 and checks.removed == dict(zip(CHECKS, [2, 1, 1, 1, 1]))
    expected = [(*det.vertex2d[i].min(0), *det.vertex2d[i].max(0)) for i in (2, 3, 4, 5)]
    np.testing.assert_allclose(checks.ignored["f"], expected)
    plain = PseudoLabelChecks(score_threshold=0.5, road_x=(0.0, 20.0), road_y=(20.0, 120.0))
    plain(det, CAM, frame)
    assert plain.ignored == {}  # no ignore_threshold: removed detections are background
    with pytest.raises(ValueError, match="ignore_threshold"):
        PseudoLabelChecks(score_threshold=0.3, ignore_threshold=0.4)


def test_the_command_writes_each_frames_ignore_regions_into_its_annotation(one_step_checkpoint, tmp_path):
    """Every detection under the score threshold (and over the ignore threshold) of a one-step network: one ignore
    region, its vertices' enclosing rectangle, in its frame's XML, the frames without labels included."""
    from centerloc3d.cli import main
    from centerloc3d.io.svld3d import read_annotation

    scene, root, ckpt = one_step_checkpoint("pseudo")
    plain, out = tmp_path / "plain", tmp_path / "pseudo"
    assert main(["predict", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"), "--out",
                 str(plain), "--score-threshold", "0.0", "--quiet"]) == 0
    scores = sorted(float(o.extra["score"]) for f in (plain / "Annotations").glob("*.xml") for o in read_annotation(f).objects)
    cut = scores[len(scores) // 2]  # half the detections under the score threshold
    assert main(["pseudo-label", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"),
                 "--out", str(out), "--score-threshold", str(cut), "--ignore-threshold", "0.0", "--max-reprojection",
                 "1e6", "--size-tolerance", "1e6", "--quiet"]) == 0
    report = json.loads((out / "pseudo_labels.json").read_text())
    assert report["removed"]["overlap"] == 0, report  # (else a duplicate, not ignored, would be among the removed)
    total = 0
    for xml in sorted((plain / "Annotations").glob("*.xml")):
        ann = read_annotation(out / "Annotations" / xml.name)
        kept = {(o.type, o.extra["score"]) for o in ann.objects}
        removed = [o for o in read_annotation(xml).objects if (o.type, o.extra["score"]) not in kept]  # score or road
        want = [(*o.vertex2d.min(0), *o.vertex2d.max(0)) for o in removed]
        np.testing.assert_allclose(ann.ignore, np.array(want).reshape(-1, 4), atol=1e-6)
        total += len(want)
    assert report["ignore_regions"] == report["removed"]["score"] + report["removed"]["road"] == total
    assert report["removed"]["score"] > 0 and report["kept"] > 0
    assert report["settings"]["ignore_threshold"] == 0.0
    assert main(["pseudo-label", "--checkpoint", str(ckpt), "--scene", str(scene), str(root / "JPEGImages"),
                 "--out", str(tmp_path / "none"), "--score-threshold", str(cut), "--no-ignore-regions", "--quiet"]) == 0
    assert all(len(read_annotation(f).ignore) == 0 for f in (tmp_path / "none" / "Annotations").glob("*.xml"))


def test_the_ignore_threshold_defaults_to_0_1_or_the_score_threshold_and_an_explicit_one_above_it_is_refused():
    from argparse import Namespace

    from centerloc3d.cli.pseudo_label import checks_from_args

    def args(score, ignore, off=False):
        return Namespace(road_scene=None, scene=None, road_mask=None, score_threshold=score, size_tolerance=0.1,
                         max_reprojection=0.15, max_overlap=0.3, ignore_threshold=ignore, no_ignore_regions=off,
                         no_scene_sizes=False)

    assert checks_from_args(args(0.5, None)).ignore_threshold == 0.1
    assert checks_from_args(args(0.05, None)).ignore_threshold == 0.05
    assert checks_from_args(args(0.5, 0.3)).ignore_threshold == 0.3
    assert checks_from_args(args(0.5, None, off=True)).ignore_threshold is None
    with pytest.raises(ValueError, match="ignore_threshold"):
        checks_from_args(args(0.5, 0.6))

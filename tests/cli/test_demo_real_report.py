"""scripts/demo_real.py's real-frame report: our hand boxes, in 2D (projected 3D boxes) and in 3D (lifted boxes)."""
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.annotate.lift import lift_frame
from centerloc3d.geometry import box_vertices, project_points
from centerloc3d.io.svld3d import Annotation, ObjectLabel, read_calibration, write_annotation
from centerloc3d.metrics.hand_boxes import read_hand_boxes
from centerloc3d.metrics.iou import iou2d


@pytest.fixture
def demo_real(svld3d_dir, script):
    return script("demo_real")


def _write(folder: Path, frame: str, objects) -> None:
    write_annotation(Annotation(filename=f"JPEGImages/{frame}.jpg", calibfile="Calib/c.xml", size=(1920, 1080, 3),
                                objects=objects), folder / "Annotations" / f"{frame}.xml")


def test_the_lifted_hand_boxes_as_detections_are_all_found_and_a_box_on_empty_road_is_a_false_positive(tmp_path, demo_real,
                                                                                                    capsys):
    camera = read_calibration(demo_real.official_calibration(), (1920, 1080))
    boxes = read_hand_boxes(demo_real.BOXES_2D)
    (tmp_path / "Annotations").mkdir()
    misfit = within = 0  # lifted boxes whose projection misses their own hand box
    for frame, b in boxes.items():
        dets = lift_frame(camera, b["vehicles"], b["types"], fit_scale=True)
        for o, rect in zip(dets, b["vehicles"]):
            uv = camera.project(o.vertex3d)
            fits = iou2d(np.r_[rect[:2], rect[2:] - rect[:2]][None], np.r_[uv.min(0), uv.max(0) - uv.min(0)][None])[0, 0] >= 0.5
            misfit += not fits
            within += fits and o.vertex3d.mean(0)[1] <= 120.0
            o.extra["score"] = "0.9"
            o.vertex2d = o.vertex2d + 40.0  # the regressed vertices may be off: the report uses the 3D box
        if frame.endswith("005826"):  # a car on empty asphalt of the near carriageway, 30 m out (no vehicle there)
            v3 = box_vertices([5.0, 30.0, 0.75], [4.4, 1.8, 1.5], 0.0)
            v2 = project_points(camera.P, v3)
            dets.append(ObjectLabel(type="Car", bbox2d=np.r_[v2.min(0), v2.max(0) - v2.min(0)], vertex2d=v2,
                                    dims=np.array([4.4, 1.8, 1.5]), perspective="right", base_point=v2[1],
                                    vertex3d=v3, centroid2d=v2.mean(0), extra={"score": "0.5"}))
        _write(tmp_path, frame, dets)
    report = demo_real.real_2d_report(tmp_path)
    n = sum(len(b["vehicles"]) for b in boxes.values())
    assert misfit == 0  # with the size fitted, every lifted box's projection fits its rectangle
    assert (report["vehicles"], report["found"], report["false_positives"]) == (n, n - misfit, 1 + misfit)
    assert report["found_3d"] == within > 0
    assert len(report["along_error_m"]) == n - misfit and np.allclose(report["along_error_m"], 0.0, atol=1e-6)
    d = report["by_direction"]
    # the parked car in each of the 4 frames; driving away: 7 in the three frames, the snapshot's silver car
    assert d["parked"]["vehicles"] == 4 and d["away"]["vehicles"] == 8 and d["toward"]["vehicles"] == n - 12
    # above the threshold only: at 0.95 nothing is found and nothing is a false positive
    high = demo_real.real_2d_report(tmp_path, threshold=0.95)
    assert (high["found"], high["false_positives"], high["found_3d"]) == (0, 0, 0)
    # the issue's rule per frame: every vehicle found in 3D and at most the one box on empty road: met in all four;
    # with nothing found, in none (each frame has vehicles within 120 m)
    assert all(demo_real.meets_target(f) for f in report["frames"].values()) and len(report["frames"]) == 4
    assert not any(demo_real.meets_target(f) for f in high["frames"].values())
    demo_real.print_real_2d(report)
    demo_real.print_real_2d(high)
    rule = [line for line in capsys.readouterr().out.splitlines() if "the issue's rule" in line]
    assert len(rule) == 2 and ">= 5/6 of its vehicles" in rule[0]
    assert "met on 4 of 4 frames" in rule[0] and "met on 0 of 4 frames" in rule[1] and "005826 not met" in rule[1]


def test_the_official_car_sizes_per_carriageway_are_the_means_of_the_excerpts_labels(demo_real):
    from centerloc3d.scene import load_scene

    camera = read_calibration(demo_real.official_calibration(), (1920, 1080))
    sizes = demo_real.official_car_sizes(load_scene(demo_real.SCENE).road, camera)
    # by hand from DATA2021_val_excerpt.txt: the parked car is labelled 4.56 x 1.9 x 1.51 in all five frames; the
    # near carriageway's four cars 3.9 / 4.5 / 4.74 / 4.13 m long, the far one's seven 3.3 / 3.7 / 3.68 / 3.03 /
    # 3.23 / 3.5 / 3.44 m
    assert np.allclose(sizes["parked"], [4.56, 1.9, 1.51])
    assert sizes["toward"][0] == pytest.approx((3.9 + 4.5 + 4.74 + 4.13) / 4)
    assert sizes["away"][0] == pytest.approx((3.3 + 3.7 + 3.68 + 3.03 + 3.23 + 3.5 + 3.44) / 7)
    assert demo_real.official_car_sizes(load_scene(demo_real.SCENE).road, camera, Path("/nonexistent.txt")) is None


def test_boxes_lifted_with_the_official_sizes_as_detections_are_all_found_against_that_proxy(tmp_path, demo_real):
    from centerloc3d.geometry import boxes_from_vertices
    from centerloc3d.scene import load_scene

    road = load_scene(demo_real.SCENE).road
    camera = read_calibration(demo_real.official_calibration(), (1920, 1080))
    sizes = demo_real.official_car_sizes(road, camera)
    (tmp_path / "Annotations").mkdir()
    expected = within = 0
    for frame, b in read_hand_boxes(demo_real.BOXES_2D).items():
        fitted = boxes_from_vertices(np.stack([o.vertex3d for o in lift_frame(camera, b["vehicles"], b["types"],
                                                                              fit_scale=True)]))
        dims = [sizes[road.direction_at(x)] if t == "Car" else None for x, t in zip(fitted[:, 0], b["types"])]
        dets = lift_frame(camera, b["vehicles"], b["types"], dims=dims)
        for o, d, rect in zip(dets, dims, b["vehicles"]):
            assert d is None or np.allclose(o.dims, d)  # the given size is kept as it is
            o.extra["score"] = "0.9"
            uv = camera.project(o.vertex3d)
            near = o.vertex3d.mean(0)[1] <= 120.0
            fits = iou2d(np.r_[rect[:2], rect[2:] - rect[:2]][None], np.r_[uv.min(0), uv.max(0) - uv.min(0)][None])[0, 0] >= 0.5
            within += near
            expected += near and fits
        _write(tmp_path, frame, dets)
    report = demo_real.real_2d_report(tmp_path)
    # the detections ARE the second proxy's boxes: each one found in 2D within 120 m overlaps its box exactly
    assert report["within_official"] == within >= 16
    assert report["found_3d_official"] == expected >= 12


def test_the_official_like_proxy_is_the_anchor_checks_chain_and_its_own_boxes_are_all_found(tmp_path, demo_real):
    """The third proxy: each hand box lifted with fit_scale, sized by the excerpt's factors (those of
    centerloc3d.annotate.anchor_check, computed here by hand from its labels) and re-placed from its 2D centroid at
    the new half height; detections that ARE those boxes are found in 3D wherever they are found in 2D."""
    from centerloc3d.annotate.anchor_check import label_boxes
    from centerloc3d.geometry import backproject_points, boxes_from_vertices
    from centerloc3d.io.svld3d import read_flat_list

    camera = read_calibration(demo_real.official_calibration(), (1920, 1080))
    cars = [o for _, _, objs in read_flat_list(demo_real.OFFICIAL_EXCERPT) for o in objs if o.type == "Car"]
    rects = [(x, y, x + w, y + h) for x, y, w, h in (np.asarray(o.bbox2d, float) for o in cars)]
    lifted = boxes_from_vertices(np.stack([o.vertex3d for o in lift_frame(camera, rects, ["Car"] * len(cars),
                                                                          fit_scale=True)]))
    factors = label_boxes(camera, cars)[:, 3:6].mean(0) / lifted[:, 3:6].mean(0)
    (tmp_path / "Annotations").mkdir()
    expected = within = 0
    for frame, b in read_hand_boxes(demo_real.BOXES_2D).items():
        dets = lift_frame(camera, b["vehicles"], b["types"], fit_scale=True)
        for o, rect in zip(dets, b["vehicles"]):
            box = boxes_from_vertices(o.vertex3d[None])[0]
            dims = box[3:6] * factors
            centroid = project_points(camera.P, box[None, :3])
            centre = backproject_points(camera.P, centroid, dims[2] / 2)[0]  # on the same ray, at the new half height
            o.vertex3d = box_vertices(centre, dims, 0.0, o.perspective)
            o.dims, o.extra["score"] = dims, "0.9"
            uv = camera.project(o.vertex3d)
            near = centre[1] <= 120.0
            within += near
            expected += near and iou2d(np.r_[rect[:2], rect[2:] - rect[:2]][None],
                                       np.r_[uv.min(0), uv.max(0) - uv.min(0)][None])[0, 0] >= 0.5
        _write(tmp_path, frame, dets)
    report = demo_real.real_2d_report(tmp_path)
    assert np.allclose(report["official_like_factors"], factors)
    assert report["within_official_like"] == within >= 16
    assert report["found_3d_official_like"] == expected >= 12
    # and they stand nearer than the fit-scale lifts, as the official labels stand nearer than their own rectangles'
    # lifts (+0.45 m median on the excerpt, scripts/size_anchor.py)
    assert np.median(report["along_error_m"]) < -0.1


def test_an_override_is_json_or_a_yaml_file_and_a_bad_one_names_what_is_wrong(tmp_path, demo_real, monkeypatch):
    import argparse

    import yaml

    assert demo_real.mapping_arg('{"traffic": {"style": "shaped"}}') == {"traffic": {"style": "shaped"}}
    occluders = demo_real.mapping_arg(str(Path(demo_real.ROOT) / "scenes" / "overrides" / "A_real_occluders.yaml"))
    assert len(occluders["background"]["occluders"]) == 7
    for bad, message in ((str(tmp_path / "missing.yaml"), "missing.yaml.*file not found"), ("[1, 2]", "not a mapping"),
                         ("{traffic", "Expecting")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            demo_real.mapping_arg(bad)
    # the scene the demo derives with it holds the occluders beside the parked car (tests/simgen/test_A_real.py loads
    # A_real with them over a plate it builds), and without it none
    monkeypatch.setattr(demo_real, "OUT", tmp_path)
    background = yaml.safe_load(demo_real.derived_scene(occluders).read_text())["background"]
    assert background["occluders"] == occluders["background"]["occluders"] and len(background["parked"]) == 1
    assert "occluders" not in yaml.safe_load(demo_real.derived_scene().read_text())["background"]


def test_a_box_found_in_2d_but_misplaced_along_the_road_counts_as_a_3d_false_positive(tmp_path, demo_real):
    """Each hand box of one frame lifted (fit-scale) and given as a detection, one of them moved 1.5 m along the
    road: it still finds its car in 2D (checked here) but no longer at 3D IoU 0.5, so the report counts it among the
    detections a 3D count calls false positives, and only it; the vehicles within 120 m found in 2D are all of them."""
    from centerloc3d.geometry import boxes_from_vertices
    from centerloc3d.metrics.iou import iou3d

    camera = read_calibration(demo_real.official_calibration(), (1920, 1080))
    frame = "session0_center_005826"
    b = read_hand_boxes(demo_real.BOXES_2D)[frame]
    dets = lift_frame(camera, b["vehicles"], b["types"], fit_scale=True)
    truth = boxes_from_vertices(np.stack([o.vertex3d for o in dets]))
    k = int(np.argmin(truth[:, 1]))  # the nearest car: 1.5 m is a small shift in its image
    moved = dets[k].vertex3d + np.array([0.0, 1.5, 0.0])
    uv, rect = camera.project(moved), b["vehicles"][k]
    assert iou2d(np.r_[rect[:2], rect[2:] - rect[:2]][None], np.r_[uv.min(0), uv.max(0) - uv.min(0)][None])[0, 0] >= 0.5
    assert iou3d(boxes_from_vertices(moved[None]), truth[k:k + 1])[0, 0] < 0.5
    dets[k].vertex3d = moved
    for o in dets:
        o.extra["score"] = "0.9"
    (tmp_path / "Annotations").mkdir()
    _write(tmp_path, frame, dets)
    report = demo_real.real_2d_report(tmp_path)
    within = int((truth[:, 1] <= 120).sum())
    assert (report["found"], report["false_positives"], report["misplaced_3d"]) == (len(dets), 0, 1)
    assert report["found_within"] == report["vehicles_within"] == within and report["found_3d"] == within - 1
    assert report["frames"][frame]["misplaced_3d"] == 1
    # 005826 holds 5 vehicles within 120 m: 4 of 5 found in 3D is under the issue's 5/6 (one false positive is allowed)
    assert within == 5 and not demo_real.meets_target(report["frames"][frame])


def test_the_issues_rule_on_a_frame_by_hand(demo_real):
    def frame(found_3d, within, on_nothing, misplaced):
        return {"found_3d": found_3d, "vehicles_within": within, "false_positives": on_nothing, "misplaced_3d": misplaced}

    assert demo_real.meets_target(frame(5, 6, 0, 1))      # the target exactly: 5 of 6, one misplaced box
    assert not demo_real.meets_target(frame(4, 6, 0, 0))  # 0.67 < 5/6
    assert not demo_real.meets_target(frame(6, 6, 1, 1))  # two false positives
    assert demo_real.meets_target(frame(10, 12, 1, 0))    # 10 of 12 is 5/6 too
    assert not demo_real.meets_target(frame(8, 10, 0, 0))  # 0.8
    assert demo_real.meets_target(frame(0, 0, 1, 0)) and not demo_real.meets_target(frame(0, 0, 1, 1))
    assert demo_real.meets_target(frame(4, 6, 0, 0), share=0.6) and not demo_real.meets_target(
        frame(6, 6, 0, 1), max_false_positives=0)


def test_each_draw_trains_with_the_next_seed(demo_real):
    assert demo_real.draw_override(None, 0) is None
    assert demo_real.draw_override(None, 2) == {"seed": 2}  # configs/demo_real.yaml's seed is 0
    given = {"seed": 5, "schedule": {"epochs": 3}}
    assert demo_real.draw_override(given, 0) is given
    assert demo_real.draw_override(given, 1) == {"seed": 6, "schedule": {"epochs": 3}}
    assert given == {"seed": 5, "schedule": {"epochs": 3}}  # unchanged


@pytest.mark.parametrize("args, message", [(["--draws", "0"], "--draws must be at least 1"),
                                           (["--draws", "2", "--no-pseudo"], "runs the pseudo-label recipe"),
                                           (["--draws", "3"], "holds a one-draw run's round 1")])
def test_draws_that_cannot_run_are_refused_before_any_work(demo_real, tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.setattr(demo_real, "OUT", demo_real.OUT)  # main() sets the module's OUT: put it back afterwards
    (tmp_path / "train").mkdir()
    (tmp_path / "train" / "last.pt").write_bytes(b"")  # a one-draw run's round 1 in the way of an ensemble
    assert demo_real.main(["--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["train"]  # nothing generated or trained

"""The far view (``eval.far_view``): the camera's foot read off P, the merge rule by hand, the Predictor with a real
network (a second view that must change nothing, one that must replace everything), the config and CLI errors."""
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.decode import Detections
from centerloc3d.engine.far_view import FarView, inside_window, merge_views, with_projected_boxes
from centerloc3d.geometry import CameraModel, box_vertices, project_points
from centerloc3d.geometry.road_frame import distance_from_foot, projection_centre
from centerloc3d.scene import load_scene

EXE = Path(sys.executable).with_name("centerloc3d")
VIEW = FarView(crop=(0.25, 0.0, 0.75, 0.5), from_m=90.0, margin_m=5.0, overlap_iou=0.1)
WINDOW = (480.0, 0.0, 1440.0, 540.0)  # VIEW.crop of a 1920x1080 image


def test_camera_foot_of_the_papers_camera_and_of_a_shifted_world_frame():
    cam = CameraModel(focal=2878.13, tilt=0.17874, pan=0.26604, height=10.119, image_size=(1920, 1080))
    np.testing.assert_allclose(projection_centre(cam.P)[:2], [0.0, 0.0], atol=1e-9)  # the road frame's origin is the foot
    # a world frame whose origin lies at (-12, 30) m from the foot: X_old = X_new + t, so the foot is at -t
    t = np.array([12.0, -30.0, 0.0])
    shift = np.eye(4)
    shift[:3, 3] = t
    np.testing.assert_allclose(projection_centre(cam.P @ shift)[:2], [-12.0, 30.0], atol=1e-9)
    # distances from that foot, by hand: (-12, 30) itself 0, 3-4-5 and 6-8-10 triangles off it, (N, M) grids too
    points = np.array([[-12.0, 30.0, 1.0], [-9.0, 34.0, 0.0], [-18.0, 22.0, 5.0]])
    np.testing.assert_allclose(distance_from_foot(cam.P @ shift, points), [0.0, 5.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(distance_from_foot(cam.P, points), np.hypot(points[:, 0], points[:, 1]), atol=1e-9)
    assert distance_from_foot(cam.P, np.zeros((2, 3, 2))).shape == (2, 3)


P_HAND = CameraModel(focal=2000.0, tilt=0.2, pan=0.0, height=10.0, image_size=(1920, 1080)).P  # foot at the origin


def dets(rows) -> Detections:
    """Hand-made detections of 4.5x1.8x1.5 m cars: rows of (x, y, score), their vertices projected through P_HAND."""
    n = len(rows)
    dims = np.tile([4.5, 1.8, 1.5], (n, 1))
    center = np.concatenate([np.array([r[:2] for r in rows], float).reshape(n, 2), dims[:, 2:] / 2], 1)
    vertex = project_points(P_HAND, box_vertices(center, dims))
    return Detections(cls=np.zeros(n, np.int64), score=np.array([r[2] for r in rows], float),
                      centroid2d=project_points(P_HAND, center), vertex2d=vertex, dims=dims, center3d=center,
                      box3d=np.concatenate([center, dims, np.zeros((n, 1))], 1))


def test_merge_keeps_each_views_distances_and_resolves_the_pairs_by_hand():
    main = dets([(0, 50, 0.9),     # near: kept
                 (0, 93, 0.5),     # within the margin, the same car as far's at 94 m: mean 93.5 m -> far owns
                 (0, 86, 0.45),    # within the margin, the same car as far's at 86.5 m: mean 86.25 m -> main owns
                 (0, 120, 0.8)])   # beyond from_m + margin: the far view's
    far = dets([(0, 94, 0.3),      # kept (pairs with main's 93 m)
                (0, 86.5, 0.6),    # within the margin, dropped for main's 86 m
                (0, 84, 0.7),      # nearer than from_m - margin: the main view's
                (30, 110, 0.4),    # projects right of the window (u > 1440 px): dropped
                (3.5, 120, 0.2)])  # another lane at 120 m: kept
    assert inside_window(far, WINDOW).tolist() == [True, True, True, False, True]
    main.vertex2d = main.vertex2d + 0.5  # the main view's regressed vertices are kept as they are ...
    far.vertex2d = np.zeros_like(far.vertex2d)  # ... the far view's replaced by its projected 3D boxes
    out = merge_views(main, far, P_HAND, WINDOW, VIEW)
    assert [tuple(c[:2]) for c in out.center3d] == [(0, 50), (0, 86), (0, 94), (3.5, 120)]
    np.testing.assert_allclose(out.score, [0.9, 0.45, 0.3, 0.2])  # sorted by score
    projected = project_points(P_HAND, box_vertices(out.center3d, out.dims))
    np.testing.assert_allclose(out.vertex2d, projected + np.array([0.5, 0.5, 0, 0])[:, None, None], atol=1e-9)
    assert out.vertex2d.shape == (4, 8, 2) and out.box3d.shape == (4, 7) and out.class_names == main.class_names
    # no far detection at all: the main view's nearer than from_m + margin
    none = merge_views(main, far.select(np.zeros(5, bool)), P_HAND, WINDOW, VIEW)
    assert [tuple(c[:2]) for c in none.center3d] == [(0, 50), (0, 93), (0, 86)]


def test_far_view_config_errors_name_the_key():
    assert FarView.from_config(None) is None
    assert FarView.from_config({"crop": [0, 0, 1, 1], "from_m": 80}).to_config() == {
        "crop": [0.0, 0.0, 1.0, 1.0], "from_m": 80.0, "margin_m": 5.0, "overlap_iou": 0.1}
    bad = {"{'crop': [0.5, 0, 0.4, 1], 'from_m': 1}": "crop must be",
           "{'crop': [0, 0, 1, 1]}": "missing key 'from_m'",
           "{'crop': [0, 0, 1, 1], 'from_m': -3}": "from_m must be",
           "{'crop': [0, 0, 1, 1], 'from_m': float('nan')}": "from_m must be",
           "{'crop': [0, 0, 1, 1], 'from_m': 5, 'overlap_iou': 1}": "overlap_iou must be below 1",
           "{'crop': [0, 0, 1, 1], 'from_m': 5, 'zoom': 2}": "unknown key(s) zoom",
           "{'crop': 0.5, 'from_m': 5}": "crop must be a list",
           "[0, 0, 1, 1]": "must be a mapping"}
    for text, message in bad.items():
        with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
            FarView.from_config(eval(text))


def test_train_config_refuses_a_bad_far_view(tmp_path):
    from centerloc3d.config_schema import ConfigError
    from centerloc3d.engine.config import load_train_config

    cfg = Path(__file__).parents[2] / "configs" / "demo_real.yaml"
    with pytest.raises(ConfigError, match="eval.far_view.*missing key 'from_m'"):
        load_train_config(cfg, {"eval": {"far_view": {"crop": [0, 0, 1, 1]}}})
    ok = load_train_config(cfg, {"eval": {"far_view": {"crop": [0, 0, 0.5, 0.5], "from_m": 70}}})
    assert ok.eval.far_view == {"crop": [0, 0, 0.5, 0.5], "from_m": 70}


@pytest.fixture(scope="module")
def trained(one_step_checkpoint):
    scene, root, ckpt = one_step_checkpoint("farview")
    images = [cv2.imread(str(p))[..., ::-1].copy() for p in sorted((root / "JPEGImages").glob("*.jpg"))]
    return ckpt, root, load_scene(scene).camera_model().P, images


def same(a: Detections, b: Detections) -> None:
    assert len(a) == len(b)
    for name in ("cls", "score", "centroid2d", "vertex2d", "dims", "center3d", "box3d"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-9)


def test_predictor_far_view_beyond_every_detection_changes_nothing(trained):
    from centerloc3d.engine.inference import Predictor

    ckpt, _, P, images = trained
    one = Predictor.from_checkpoint(ckpt, K=40, score_threshold=0.0)
    two = Predictor.from_checkpoint(ckpt, K=40, score_threshold=0.0,
                                    far_view=FarView(crop=(0.2, 0.1, 0.7, 0.6), from_m=1e6, margin_m=0.0))
    for image in images[:2]:
        a, b = one([image], [P])[0], two([image], [P])[0]
        assert len(a) == 40
        same(a, b)


def test_predictor_far_view_from_zero_is_the_window_alone(trained):
    """from_m 0: every detection is the far view's, and those are the detections of a Predictor whose own crop is the
    window, decoded with the window's camera, back in the original pixels, less any its window cuts."""
    from centerloc3d.data.transforms import crop_box
    from centerloc3d.engine.inference import Predictor

    ckpt, _, P, images = trained
    crop = (0.2, 0.1, 0.7, 0.6)
    view = FarView(crop=crop, from_m=0.0, margin_m=0.0)
    two = Predictor.from_checkpoint(ckpt, K=40, score_threshold=0.0, far_view=view)
    windowed = Predictor.from_checkpoint(ckpt, K=40, score_threshold=0.0, crop=crop)
    assert two.crop != crop  # the main view is the checkpoint's own
    for image in images[:2]:
        merged = two([image], [P])[0]
        alone = windowed([image], [P])[0]
        window = crop_box((image.shape[1], image.shape[0]), crop)
        # the far view's vertices are its 3D boxes projected (its vertex head regresses absolute input positions of
        # the main view's framing), the rest exactly the windowed Predictor's
        inside = with_projected_boxes(alone, P)
        np.testing.assert_allclose(inside.vertex2d, project_points(P, box_vertices(alone.center3d, alone.dims)))
        inside = inside.select(inside_window(inside, window))
        assert len(inside) > 0  # (the one-step network's boxes are small: few or none are cut; the hand test cuts)
        same(merged, inside)
        uv = project_points(P, box_vertices(merged.center3d, merged.dims)).reshape(-1, 2)
        assert uv[:, 0].min() >= window[0] and uv[:, 0].max() <= window[2] and uv[:, 1].max() <= window[3]


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=180)


def test_eval_cli_far_view_from_the_checkpoint_or_the_flag(trained, tmp_path):
    import torch

    from centerloc3d.engine.checkpoint import save_checkpoint

    ckpt, root, _, _ = trained
    view = {"crop": [0.2, 0.1, 0.7, 0.6], "from_m": 30.0}
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    state["config"]["eval"] = {**state["config"].get("eval", {}), "far_view": view}
    with_view = tmp_path / "with_view.pt"
    save_checkpoint(with_view, state)

    def metrics(checkpoint, name, *flags):
        r = cli("eval", "--checkpoint", checkpoint, "--data", root, "--split", "train", "--out", tmp_path / name,
                "--quiet", *flags)
        assert r.returncode == 0, r.stderr
        return json.loads((tmp_path / name / "metrics.json").read_text())

    own, flag = metrics(with_view, "own"), metrics(ckpt, "flag", "--far-view", json.dumps(view))
    plain, off = metrics(ckpt, "plain"), metrics(with_view, "off", "--far-view", "none")
    assert own["settings"]["far_view"] == flag["settings"]["far_view"] == {**view, "margin_m": 5.0, "overlap_iou": 0.1}
    assert plain["settings"]["far_view"] is None and off["settings"]["far_view"] is None
    assert own["overall"] == flag["overall"] and plain["overall"] == off["overall"]
    assert own["overall"] != plain["overall"]  # the second view changed the detections
    r = cli("eval", "--checkpoint", ckpt, "--data", root, "--far-view", '{"crop": [0, 0, 1, 1]}')
    assert r.returncode == 2 and "--far-view" in r.stderr and "missing key 'from_m'" in r.stderr

"""``centerloc3d predict``: an image (scene camera), a folder and a short video (calibration file), errors."""
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from centerloc3d.geometry import CameraModel, projected_center
from centerloc3d.io.calib_files import read_camera_file
from centerloc3d.io.svld3d import read_annotation, read_calibration
from centerloc3d.scene import load_scene

EXE = Path(sys.executable).with_name("centerloc3d")

# the small test scene (tests/conftest.py), tilted a little more (0.30 rad) so that the horizon (v = cy - f tan(tilt) = -88 px)
# lies above the image: every pixel then back-projects in front of the camera and decoding keeps exactly K peaks
# even from an untrained network.

@pytest.fixture(scope="session")
def trained(one_step_checkpoint):
    """A scene, 4 generated frames and a checkpoint trained one step on them."""
    scene, root, ckpt = one_step_checkpoint("predscene")
    camera = load_scene(scene).camera_model()
    assert camera.vanishing_point()[1] < 0, "the test relies on the horizon lying above the image"
    return SimpleNamespace(scene=scene, root=root, ckpt=ckpt, calib=root / "Calib" / "predscene.xml",
                           images=sorted((root / "JPEGImages").glob("*.jpg")), camera=camera)


def cli(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def check_frame(out: Path, frame: str, records: list[dict], camera: CameraModel, k: int = 5) -> None:
    """Exactly ``k`` detections; centre = back-projection of the 2D centroid at z = h / 2; the XML agrees."""
    assert [r["index"] for r in records] == list(range(k))
    c2d = np.array([r["centroid2d"] for r in records])
    dims = np.array([r["dims"] for r in records])
    c3d = np.array([r["center3d"] for r in records])
    expected = camera.backproject(c2d, dims[:, 2] / 2)
    np.testing.assert_allclose(c3d, expected, atol=1e-6)
    np.testing.assert_allclose(np.array([r["box3d"] for r in records]),
                               np.concatenate([c3d, dims, np.zeros((k, 1))], 1), atol=1e-12)
    scores = [r["score"] for r in records]
    assert scores == sorted(scores, reverse=True) and all(0 <= s <= 1 for s in scores)
    assert all(np.array(r["vertex2d"]).shape == (8, 2) for r in records)
    ann = read_annotation(out / "Annotations" / f"{frame}.xml")
    assert ann.filename == f"JPEGImages/{frame}.jpg" and (out / ann.filename).is_file()
    assert (out / ann.calibfile).is_file() and ann.calibfile.startswith("Calib/")
    assert ann.size == (480, 270, 3) and len(ann.objects) == k
    for obj, r in zip(ann.objects, records):
        assert obj.type == r["type"] and float(obj.extra["score"]) == pytest.approx(r["score"])
        np.testing.assert_allclose(obj.centroid2d, r["centroid2d"], atol=1e-9)
        # veh_loc_2d as in the official labels: the projection of the written box's centre through the image's camera
        np.testing.assert_allclose(obj.centroid2d, projected_center(camera, obj.vertex3d), atol=1e-9)
        np.testing.assert_allclose(obj.dims, r["dims"], atol=1e-9)
        np.testing.assert_allclose(obj.vertex3d[:4].mean(0)[:2], r["center3d"][:2], atol=1e-6)


def test_image_with_scene_through_the_cli(trained, tmp_path):
    image = trained.images[1]
    out = tmp_path / "out"
    r = cli("predict", "--checkpoint", trained.ckpt, "--scene", trained.scene, image, "--out", out,
            "--score-threshold", 0, "--K", 5)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("predicted 1 frame (image), 5 detections; network ") and "FPS" in r.stdout
    frame = image.stem
    assert (out / "JPEGImages" / f"{frame}.jpg").read_bytes() == image.read_bytes()  # copied as it is
    assert cv2.imread(str(out / "vis" / f"{frame}.jpg")).shape == (270, 480, 3)
    assert cv2.imread(str(out / "bev.png")) is not None
    calib = read_calibration(out / "Calib" / "predscene.xml", (480, 270))
    np.testing.assert_allclose(calib.P, trained.camera.P, rtol=1e-9, atol=1e-9)
    records = read_jsonl(out / "detections.jsonl")
    assert {rec["frame"] for rec in records} == {frame}
    check_frame(out, frame, records, trained.camera)


def test_folder_with_calibration(trained, tmp_path):
    from centerloc3d.engine.predict import predict

    out = tmp_path / "out"
    result = predict(trained.ckpt, trained.root / "JPEGImages", out, calib=trained.calib, batch=2, max_frames=3,
                     progress=False, score_threshold=0.0, K=5)
    names = [p.stem for p in trained.images[:3]]
    assert result.kind == "folder" and result.frames == 3 and result.detections == 15 and result.video_path is None
    assert sorted(p.stem for p in (out / "vis").glob("*.jpg")) == names
    assert sorted(p.stem for p in (out / "Annotations").glob("*.xml")) == names
    records = read_jsonl(out / "detections.jsonl")
    camera = read_camera_file(trained.calib, (480, 270))
    for name in names:
        check_frame(out, name, [r for r in records if r["frame"] == name], camera)
    assert [r["frame"] for r in records] == [n for n in names for _ in range(5)]  # frames in order


def make_video(path: Path, images, n: int = 8) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (480, 270))
    assert writer.isOpened()
    for i in range(n):
        writer.write(cv2.imread(str(images[i % len(images)])))
    writer.release()
    return path


def count_frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def test_video_with_calibration(trained, tmp_path):
    from centerloc3d.engine.predict import predict

    video = make_video(tmp_path / "clip.avi", trained.images)
    out = tmp_path / "out"
    result = predict(trained.ckpt, video, out, calib=trained.calib, batch=3, progress=False, score_threshold=0.0, K=5)
    names = [f"clip_{i:06d}" for i in range(8)]
    assert result.kind == "video" and result.frames == 8 and result.detections == 40
    assert result.video_path in (out / "annotated.mp4", out / "annotated.avi") and result.video_path.is_file()
    assert count_frames(result.video_path) == 8
    assert not (out / "vis").exists() and not list(out.glob(".annotated*"))
    assert sorted(p.stem for p in (out / "JPEGImages").glob("*.jpg")) == names
    assert cv2.imread(str(out / "JPEGImages" / "clip_000003.jpg")).shape == (270, 480, 3)
    records = read_jsonl(out / "detections.jsonl")
    camera = read_camera_file(trained.calib, (480, 270))
    for name in names:
        check_frame(out, name, [r for r in records if r["frame"] == name], camera)
    assert "8 frames (video), 40 detections" in result.summary()


def test_video_stride_max_frames_without_video(trained, tmp_path):
    from centerloc3d.engine.predict import predict

    video = make_video(tmp_path / "clip.avi", trained.images)
    out = tmp_path / "out"
    result = predict(trained.ckpt, video, out, scene=trained.scene, stride=2, max_frames=3, video_out=False,
                     progress=False, score_threshold=0.0, K=5)
    names = ["clip_000000", "clip_000002", "clip_000004"]
    assert result.frames == 3 and result.video_path is None and not list(out.glob("annotated.*"))
    assert sorted(p.stem for p in (out / "vis").glob("*.jpg")) == names
    assert sorted({r["frame"] for r in read_jsonl(out / "detections.jsonl")}) == names
    assert read_annotation(out / "Annotations" / "clip_000002.xml").calibfile == "Calib/predscene.xml"


def test_size_mismatch_is_a_one_line_error(trained, tmp_path):
    small = tmp_path / "small.jpg"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(str(trained.images[0])), (240, 135)))
    out = tmp_path / "out"
    r = cli("predict", "--checkpoint", trained.ckpt, "--scene", trained.scene, small, "--out", out)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "240x135" in lines[0] and "480x270" in lines[0] and "predscene" in lines[0]
    assert not out.exists()  # nothing written


def test_bad_inputs_are_one_line_errors(trained, tmp_path):
    garbage = tmp_path / "broken.mp4"
    garbage.write_bytes(b"not a video at all" * 10)
    cases = [
        ((tmp_path / "missing.jpg", "--scene", trained.scene), "missing.jpg"),
        ((garbage, "--calib", trained.calib), "broken.mp4"),
        ((trained.images[0], "--calib", tmp_path / "nocalib.xml"), "nocalib.xml"),
    ]
    for (inp, flag, cam), word in cases:
        r = cli("predict", "--checkpoint", trained.ckpt, flag, cam, inp, "--out", tmp_path / "out")
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert lines and word in lines[-1] and lines[-1].startswith("centerloc3d: error:"), r.stderr
    r = cli("predict", "--checkpoint", tmp_path / "none.pt", "--scene", trained.scene, trained.images[0], "--out", tmp_path / "o")
    assert r.returncode == 2 and "none.pt" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    r = cli("predict", "--checkpoint", bad, "--scene", trained.scene, trained.images[0], "--out", tmp_path / "o")
    assert r.returncode == 2 and "bad.pt" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists()


def test_interrupt_keeps_the_frames_done(trained, tmp_path, monkeypatch):
    """Ctrl-C during a long video: the outputs of the frames done are complete and the video is closed."""
    import centerloc3d.engine.predict as mod

    real = mod.open_input

    def interrupted_input(path, stride, max_frames):
        src = real(path, stride, max_frames)

        def frames():
            for i, f in enumerate(src.frames):
                if i == 3:
                    raise KeyboardInterrupt
                yield f

        return mod._Input(src.kind, frames(), src.total, src.fps)

    monkeypatch.setattr(mod, "open_input", interrupted_input)
    video = make_video(tmp_path / "clip.avi", trained.images)
    out = tmp_path / "out"
    result = mod.predict(trained.ckpt, video, out, calib=trained.calib, progress=False, score_threshold=0.0, K=5)
    assert result.interrupted and result.frames == 3 and "(interrupted)" in result.summary()
    assert count_frames(result.video_path) == 3 and (out / "bev.png").is_file()
    assert sorted({r["frame"] for r in read_jsonl(out / "detections.jsonl")}) == [f"clip_{i:06d}" for i in range(3)]


def test_video_brno_json_untracked_system_output(trained, tmp_path):
    """--brno-json on a video: the camera used and every detection as its own one-frame car, read back by the strict reader."""
    from centerloc3d.engine.predict import predict
    from centerloc3d.io.brno_system import read_system_output

    video = make_video(tmp_path / "clip.avi", trained.images, n=4)
    out, brno = tmp_path / "out", tmp_path / "brno" / "system_centerloc3d.json"
    result = predict(trained.ckpt, video, out, calib=trained.calib, batch=2, progress=False, score_threshold=0.0, K=5,
                     video_out=False, brno_json=brno)
    assert result.files["brno_json"] == brno and result.detections == 20
    system = read_system_output(brno)
    camera = read_camera_file(trained.calib, (480, 270))
    P = system.camera((480, 270)).P
    assert np.abs(P - camera.P).max() <= 1e-9 * np.abs(camera.P).max()
    records = read_jsonl(out / "detections.jsonl")
    assert [c["id"] for c in system.cars] == list(range(len(records))) == list(range(20))
    for car, rec in zip(system.cars, records):
        assert car["frames"] == [int(rec["frame"].rsplit("_", 1)[1])]
        x, y, zc, l, w, h, yaw = rec["box3d"]
        u, v = camera.project([[x, y, zc - h / 2]])[0]  # the bottom centre of the 3D box, on the road
        assert car["posX"] == [pytest.approx(u, abs=1e-6)] and car["posY"] == [pytest.approx(v, abs=1e-6)]
    assert sorted(json.loads(brno.read_text())) == ["camera_calibration", "cars"]
    assert not list(brno.parent.glob(".*tmp*"))


def test_brno_json_needs_a_video_and_a_camera_it_can_hold(trained, tmp_path):
    from centerloc3d.engine.predict import predict

    with pytest.raises(ValueError, match="--brno-json needs a video"):
        predict(trained.ckpt, trained.images[0], tmp_path / "o", calib=trained.calib, progress=False,
                brno_json=tmp_path / "s.json")
    flat = tmp_path / "flat.xml"
    from centerloc3d.io.svld3d import write_calibration

    write_calibration(trained.camera.replace(pan=0.0), flat)
    video = make_video(tmp_path / "clip.avi", trained.images, n=2)
    with pytest.raises(ValueError, match="vp2 is at infinity"):
        predict(trained.ckpt, video, tmp_path / "o", calib=flat, progress=False, brno_json=tmp_path / "s.json")
    assert not (tmp_path / "o").exists() and not (tmp_path / "s.json").exists()


def output_files(root: Path) -> dict:
    """Relative path -> bytes of every file under ``root``."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("batch, video_out", [(1, True), (3, False)])
def test_overlapped_stages_write_the_sequential_files(trained, tmp_path, batch, video_out):
    """Reader and writer threads (the default) against one thread, one stage after the other: the same bytes in every
    file (detections.jsonl, XML, JPEGImages, Calib, vis/ or the annotated video, bev.png), all frames, in order."""
    from centerloc3d.engine.predict import predict

    video = make_video(tmp_path / "clip.avi", trained.images, n=7)
    outs = {}
    for overlap in (False, True):
        out = tmp_path / f"out_{overlap}"
        r = predict(trained.ckpt, video, out, calib=trained.calib, batch=batch, video_out=video_out, progress=False,
                    score_threshold=0.0, K=5, overlap=overlap)
        assert r.frames == 7 and r.detections == 35 and len(r.batch_times) == -(-7 // batch)
        outs[overlap] = output_files(out)
    assert outs[True].keys() == outs[False].keys()
    assert [k for k in outs[True] if outs[True][k] != outs[False][k]] == []
    frames = [json.loads(line)["frame"] for line in outs[True]["detections.jsonl"].decode().splitlines()]
    assert frames == [f"clip_{i:06d}" for i in range(7) for _ in range(5)]


def test_overlapped_writer_error_reaches_the_caller_and_nothing_is_half_done(trained, tmp_path):
    """A writer that fails in the writer thread (here: JPEGImages is a file) raises in the caller, as without threads;
    no annotated video or JSON lines file is left behind."""
    from centerloc3d.engine.predict import predict

    video = make_video(tmp_path / "clip.avi", trained.images, n=6)
    errors = {}
    for overlap in (False, True):
        out = tmp_path / f"out_{overlap}"
        out.mkdir()
        (out / "JPEGImages").write_text("in the way")
        with pytest.raises(OSError) as info:
            predict(trained.ckpt, video, out, calib=trained.calib, progress=False, score_threshold=0.0, K=5,
                    overlap=overlap)
        errors[overlap] = type(info.value)
        assert not (out / "detections.jsonl").exists() and not list(out.glob("annotated.*"))
        assert not list(out.glob(".annotated*"))
    assert errors[True] is errors[False]


def test_cli_sequential_flag_gives_the_same_detections(trained, tmp_path):
    video = make_video(tmp_path / "clip.avi", trained.images, n=3)
    jsonl = []
    for flags in ((), ("--sequential",)):
        out = tmp_path / f"out{len(flags)}"
        r = cli("predict", "--checkpoint", trained.ckpt, "--calib", trained.calib, video, "--out", out, "--quiet",
                "--score-threshold", 0, "--K", 5, *flags)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("predicted 3 frames (video), 15 detections")
        jsonl.append((out / "detections.jsonl").read_bytes())
    assert jsonl[0] == jsonl[1]


def test_predict_keeps_the_checkpoints_operating_point_and_eval_its_score_threshold(trained, tmp_path):
    """A checkpoint whose config has eval.predict_threshold: predict's default threshold is it (every detection at
    least that score), evaluation's stays eval.score_threshold; an explicit --score-threshold wins."""
    import torch

    from centerloc3d.engine.checkpoint import save_checkpoint
    from centerloc3d.engine.inference import Predictor

    state = torch.load(trained.ckpt, map_location="cpu", weights_only=True)
    low = Predictor.from_checkpoint(trained.ckpt, K=64)  # the K of the predict runs below
    scores = np.sort(np.concatenate([d.score for d in (low([cv2.imread(str(p))[..., ::-1]], [trained.camera.P])[0]
                                                         for p in trained.images)]))
    # halfway between a score near the median of the low-threshold detections and the next higher one, so that no
    # detection sits on the threshold (the predict process's float32 scores may differ from these in the last bits)
    below = scores[len(scores) // 2 - 1]
    operating = float((below + scores[scores > below].min()) / 2)
    state["config"]["eval"] = {**state["config"].get("eval", {}), "predict_threshold": operating}
    ckpt = tmp_path / "operating.pt"
    save_checkpoint(ckpt, state)
    assert Predictor.from_checkpoint(ckpt).score_threshold == low.score_threshold < operating
    assert Predictor.from_checkpoint(ckpt, operating_point=True).score_threshold == operating
    out = tmp_path / "out"
    r = cli("predict", "--checkpoint", ckpt, "--calib", trained.calib, trained.root / "JPEGImages", "--out", out, "--K", 64)
    assert r.returncode == 0, r.stderr
    kept = [rec["score"] for rec in read_jsonl(out / "detections.jsonl")]
    assert kept and min(kept) >= operating and len(kept) == int(np.sum(scores >= operating))
    r = cli("predict", "--checkpoint", ckpt, "--calib", trained.calib, trained.root / "JPEGImages", "--out",
            tmp_path / "all", "--K", 64, "--score-threshold", 0)
    assert len(read_jsonl(tmp_path / "all" / "detections.jsonl")) > len(kept)

"""``centerloc3d brno`` through the real console script: calibrate, calib-eval, frames, plate."""
from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.calibration.session import split_marks
from centerloc3d.geometry import CameraModel
from centerloc3d.io.brnocompspeed import distance_errors, load_gt_data
from centerloc3d.io.svld3d import read_calibration, write_calibration

EXE = Path(sys.executable).with_name("centerloc3d")
OPTIMAL = "system_dubska_optimal_calib.json"


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def session_dir(brno_session):
    return brno_session


def perturbed_result(session_dir, tmp_path, dvp1=(30.0, 0.0), scale=1.12):
    """The optimal calibration with vp1 moved and the scale changed: a poor automatic calibration."""
    data = json.loads((session_dir / OPTIMAL).read_text())
    c = data["camera_calibration"]
    c["vp1"] = [c["vp1"][0] + dvp1[0], c["vp1"][1] + dvp1[1]]
    c["scale"] *= scale
    path = tmp_path / "system_perturbed.json"
    path.write_text(json.dumps(data))
    return path


# --------------------------------------------------------------------------- calibration
def test_calibrate_from_a_perturbed_start(session_dir, tmp_path):
    start = perturbed_result(session_dir, tmp_path)
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", session_dir / "gt_data.pkl", "--result", start, "--fit-fraction", 0.5,
            "--seed", 0, "--out", out, "--report", report)
    assert r.returncode == 0, r.stderr
    assert "held-out" in r.stdout and "fit " in r.stdout and "decision:" in r.stdout
    rep = json.loads(report.read_text())
    held = rep["relative_errors"]["held-out"]
    print(f"\nperturbed start: held-out mean relative error {100 * held['start']['mean']:.2f} % -> "
          f"{100 * held['refined']['mean']:.2f} % (model {rep['model']})")
    # check the written file itself on the held-out distances
    gt = load_gt_data(session_dir / "gt_data.pkl")
    fit, held_idx = split_marks([m["toVP1"] for m in gt["distanceMeasurement"]], 0.5, 0)
    assert (fit, held_idx) == (rep["fit"], rep["held_out"]) and len(held_idx) == 7
    written = read_calibration(out, (1920, 1080))  # a rolled camera: written as calib_matrix
    start_cam = CameraModel.from_vanishing_points(**{k: v for k, v in json.loads(start.read_text())["camera_calibration"].items()},
                                                  image_size=(1920, 1080))
    e_out = distance_errors(written, gt, held_idx)["all"]["rel_mean"]
    e_start = distance_errors(start_cam, gt, held_idx)["all"]["rel_mean"]
    assert e_start > 8.0  # the perturbation is a real one (~11 %)
    assert e_out <= e_start and e_out < 3.0
    assert e_out == pytest.approx(100 * (held["start"]["mean"] if rep["kept_start"] else held["refined"]["mean"]), rel=1e-6)


def test_calibrate_keeps_the_start_when_refining_is_worse_on_held_out(session_dir, tmp_path):
    # the optimal calibration was fitted on every mark: refining on half of them only loses on the other half
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", session_dir / "gt_data.pkl", "--result", session_dir / OPTIMAL,
            "--out", out, "--report", report)
    assert r.returncode == 0, r.stderr
    rep = json.loads(report.read_text())
    held = rep["relative_errors"]["held-out"]
    assert held["refined"]["mean"] > held["start"]["mean"] and rep["kept_start"]
    assert "keeping the starting camera" in r.stdout
    written = read_calibration(out, (1920, 1080))
    start = CameraModel.from_vanishing_points(*(json.loads((session_dir / OPTIMAL).read_text())["camera_calibration"][k]
                                                for k in ("vp1", "vp2", "pp", "scale")), (1920, 1080))
    np.testing.assert_allclose(written.P / written.P[2, 3], start.P / start.P[2, 3], rtol=1e-9, atol=1e-12)


def test_calibrate_from_vp1_only(session_dir, tmp_path):
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", session_dir / "gt_data.pkl", "--vp1", -370.809, -37.1511, "--out", out,
            "--report", report, "--seed", 2, "--method", "legacy")
    assert r.returncode == 0, r.stderr
    rep = json.loads(report.read_text())
    held = rep["relative_errors"]["held-out"]
    chosen = held["start"] if rep["kept_start"] else held["refined"]
    assert chosen["mean"] <= held["start"]["mean"] and chosen["mean"] < 0.04
    assert held["written"] == chosen
    cam = read_calibration(out, (1920, 1080))  # legacy: no roll, centred: the paper-form file
    assert abs(cam.roll) < 1e-9 and cam.focal > 0


def test_joint_calibrate_from_vp1_recovers_the_roll_from_the_measurement_lines(session_dir, tmp_path):
    # the vp1-only start has roll 0; the measurement lines (through vp2) give the roll of the optimal calibration (-0.031 rad)
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", session_dir / "gt_data.pkl", "--vp1", -370.809, -37.1511, "--out", out,
            "--report", report, "--seed", 2)
    assert r.returncode == 0, r.stderr
    rep = json.loads(report.read_text())
    assert rep["method"] == "joint" and not rep["kept_start"] and rep["written"] == "refined (joint)"
    cam = read_calibration(out, (1920, 1080))
    optimal = CameraModel.from_vanishing_points(*(json.loads((session_dir / OPTIMAL).read_text())["camera_calibration"][k]
                                                  for k in ("vp1", "vp2", "pp", "scale")), (1920, 1080))
    assert cam.roll == pytest.approx(optimal.roll, abs=0.005) and abs(optimal.roll) > 0.02
    gt = load_gt_data(session_dir / "gt_data.pkl")
    assert distance_errors(cam, gt, rep["held_out"])["all"]["rel_mean"] < 2.5


def test_calib_eval_prints_the_table(session_dir):
    r = run("brno", "calib-eval", "--gt", session_dir / "gt_data.pkl", "--result", session_dir / OPTIMAL)
    assert r.returncode == 0, r.stderr
    row = next(line for line in r.stdout.splitlines() if line.startswith("all "))
    mean_pct = float(row.split()[6])
    print(f"\ncalib-eval optimal: {row}")
    assert mean_pct < 3.0 and "toVP1" in r.stdout and "across" in r.stdout


def test_code_carrying_gt_is_refused_by_the_cli(tmp_path):
    import os

    sentinel = tmp_path / "SENTINEL"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {sentinel}",))

    gt = tmp_path / "gt_data.pkl"
    gt.write_bytes(pickle.dumps({"distanceMeasurement": [Evil()]}, protocol=2))
    r = run("brno", "calib-eval", "--gt", gt, "--calib", tmp_path / "x.xml")
    assert r.returncode == 2 and "refused global" in r.stderr and "Traceback" not in r.stderr
    assert not sentinel.exists()


# --------------------------------------------------------------------------- videos made here
W, H = 160, 120


def background(seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H // 8, W // 8, 3), dtype=np.uint8)
    img = cv2.resize(img, (W, H), interpolation=cv2.INTER_LINEAR)  # smooth texture
    return np.clip(img.astype(int) + rng.integers(-20, 21, img.shape), 0, 255).astype(np.uint8)


def write_video(path, frames, fourcc):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 25.0, (W, H))
    assert writer.isOpened(), f"OpenCV cannot write {fourcc}"
    for f in frames:
        writer.write(f)
    writer.release()


def traffic(bg, n=31):
    """Frames with three rectangles crossing the view at different speeds and rows (each pixel covered < n/2 times)."""
    frames = []
    for t in range(n):
        f = bg.copy()
        for row, speed, colour, size in ((10, 6, (0, 0, 255), (24, 14)), (50, -8, (255, 255, 255), (30, 18)),
                                          (85, 5, (20, 200, 20), (20, 25))):
            x = int((t * speed) % (W + size[0])) - size[0]
            cv2.rectangle(f, (x, row), (x + size[0], row + size[1]), colour, -1)
        frames.append(f)
    return frames


def test_plate_is_the_background(tmp_path):
    bg = background()
    video = tmp_path / "traffic.avi"
    # FFV1 is lossless in OpenCV's FFmpeg: the median must give the background exactly (tolerance 2 kept for other builds)
    write_video(video, traffic(bg), "FFV1")
    out = tmp_path / "plate.png"
    r = run("brno", "plate", "--video", video, "--out", out, "--frames", 31, "--stride", 1)
    assert r.returncode == 0, r.stderr
    assert "plate" in r.stderr  # the tqdm progress bar
    plate = cv2.imread(str(out))
    assert plate.shape == bg.shape
    diff = np.abs(plate.astype(int) - bg.astype(int))
    assert diff.max() <= 2, f"max abs difference {diff.max()}"
    assert not list(tmp_path.glob(".*.tmp*"))  # atomic write left no temporary file
    # a single frame is not a plate: the rectangles stay
    r = run("brno", "plate", "--video", video, "--out", tmp_path / "one.png", "--frames", 1)
    assert r.returncode == 0 and np.abs(cv2.imread(str(tmp_path / "one.png")).astype(int) - bg).max() > 100


def test_frames_writes_an_svld3d_scene_with_the_mask(tmp_path):
    bg = background(1)
    video = tmp_path / "session_test.avi"
    write_video(video, traffic(bg, n=10), "MJPG")
    calib = tmp_path / "calib.xml"
    write_calibration(CameraModel(200.0, 0.2, 0.1, 8.0, (W, H)), calib)
    mask = np.zeros((H, W), np.uint8)
    mask[:, W // 2:] = 255
    cv2.imwrite(str(tmp_path / "video_mask.png"), mask)
    root = tmp_path / "svld"
    r = run("brno", "frames", "--video", video, "--calib", calib, "--out", root, "--stride", 3,
            "--mask", tmp_path / "video_mask.png")
    assert r.returncode == 0, r.stderr
    ids = [f"session_test_{i:06d}" for i in (0, 3, 6, 9)]
    assert sorted(p.stem for p in (root / "JPEGImages").glob("*.jpg")) == ids
    assert (root / "ImageSets" / "Main" / "test.txt").read_text().split() == ids
    assert (root / "Annotations").is_dir() and not any((root / "Annotations").iterdir())
    assert (root / "Calib" / "session_test.xml").read_bytes() == calib.read_bytes()
    img = cv2.imread(str(root / "JPEGImages" / f"{ids[1]}.jpg"))
    assert img.shape == (H, W, 3)
    assert img[:, : W // 2 - 8].max() <= 12  # blacked out (JPEG ringing tolerance near the edge)
    assert img[:, W // 2 + 8:].mean() > 60  # kept
    # --max-frames, and a second scene keeps the first one's ids
    r = run("brno", "frames", "--video", video, "--calib", calib, "--out", root, "--scene", "other", "--max-frames", 2)
    assert r.returncode == 0, r.stderr
    assert (root / "ImageSets" / "Main" / "test.txt").read_text().split() == ids + ["other_000000", "other_000001"]
    # a mask of the wrong size is an error naming the file
    cv2.imwrite(str(tmp_path / "small.png"), mask[:10, :10])
    r = run("brno", "frames", "--video", video, "--calib", calib, "--out", root, "--mask", tmp_path / "small.png")
    assert r.returncode == 2 and "small.png" in r.stderr and "Traceback" not in r.stderr


# --------------------------------------------------------------------------- the report says which camera was written
@pytest.mark.parametrize("name, kept", [("session6_left", True), ("session5_right", False)])
def test_calibrate_report_names_the_written_camera_and_the_rejected_one(brno_reference_session, tmp_path, name, kept):
    s = brno_reference_session(name, "system_auto_calib.json")
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", s / "gt_data.pkl", "--result", s / "system_auto_calib.json", "--seed", 0,
            "--out", out, "--report", report)
    assert r.returncode == 0, r.stderr
    rep = json.loads(report.read_text())
    assert rep["kept_start"] is kept
    written = "start (system_auto_calib.json)" if kept else "refined (joint)"
    assert rep["written"] == written and f"WRITTEN camera = {written}" in r.stdout
    status = {c["name"]: c["status"] for c in rep["candidates"]}
    assert status == {"start (system_auto_calib.json)": "written" if kept else "rejected",
                      "refined (joint)": "rejected" if kept else "written"}
    rejected = next(c for c in rep["candidates"] if c["status"] == "rejected")
    assert "held-out" in rejected["reason"] and "rejected: " in r.stdout
    # the written file itself, measured with BrnoCompSpeed's road-plane distances, has the reported held-out error
    gt = load_gt_data(s / "gt_data.pkl")
    e_file = distance_errors(read_calibration(out, (1920, 1080)), gt, rep["held_out"])["all"]["rel_mean"]
    assert e_file == pytest.approx(100 * rep["relative_errors"]["held-out"]["written"]["mean"], rel=1e-6)
    e_rejected = 100 * rejected["held_out"]["mean"]
    assert e_file < e_rejected  # the rejected candidate was worse on the held-out distances
    start = json.loads((s / "system_auto_calib.json").read_text())["camera_calibration"]
    e_start = distance_errors(CameraModel.from_vanishing_points(start["vp1"], start["vp2"], start["pp"], start["scale"],
                                                                (1920, 1080)), gt, rep["held_out"])["all"]["rel_mean"]
    assert e_file <= e_start


def test_bench_calib_script_on_one_session(brno_reference_session, tmp_path):
    s = brno_reference_session("session6_right", "system_auto_calib.json")
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    (sessions / s.name).symlink_to(s)
    r = subprocess.run([sys.executable, str(Path(__file__).parents[2] / "scripts" / "bench_calib.py"), "--sessions", str(sessions),
                        "--seeds", "0", "1", "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    table = (tmp_path / "out" / "table.txt").read_text()
    assert "session6_right" in table and "worse than the start on 0 run(s)" in table
    res = json.loads((tmp_path / "out" / "results.json").read_text())["session6_right"]
    gt = load_gt_data(s / "gt_data.pkl")
    start = json.loads((s / "system_auto_calib.json").read_text())["camera_calibration"]
    cam = CameraModel.from_vanishing_points(start["vp1"], start["vp2"], start["pp"], start["scale"], (1920, 1080))
    for run_ in res["runs"]:
        _, held = split_marks([m["toVP1"] for m in gt["distanceMeasurement"]], 0.5, run_["seed"])
        assert 100 * run_["start"] == pytest.approx(distance_errors(cam, gt, held)["all"]["rel_mean"], rel=1e-9)
        assert run_["joint"] <= run_["start"] and {"auto", "auto+half", "joint+lw", "joint+pp", "lines+lw"} <= set(run_)
        assert run_["joint+lw"] <= run_["start"] and run_["joint+pp"] <= run_["start"]  # the safeguard holds for both


def test_calibrate_with_a_lane_width_and_a_free_principal_point(brno_reference_session, tmp_path):
    s = brno_reference_session("session6_center", "system_auto_calib.json")
    out, report = tmp_path / "calib.xml", tmp_path / "report.json"
    r = run("brno", "calibrate", "--gt", s / "gt_data.pkl", "--result", s / "system_auto_calib.json", "--lane-width", 3.5,
            "--free-pp", "--out", out, "--report", report)
    assert r.returncode == 0, r.stderr
    rep = json.loads(report.read_text())
    assert "lane width 3.5 m" in rep["model"] and "pp_u, pp_v" in rep["model"] and "principal point free" in rep["model"]
    assert "lane width 3.5 m (+-5 %)" in r.stdout and "of the WRITTEN camera" in r.stdout
    # the start's lane width as printed, recomputed from the start camera and the session's lines
    from centerloc3d.calibration.robust import mean_lane_width
    from centerloc3d.io.brnocompspeed import distance_marks, load_system_result

    gt = load_gt_data(s / "gt_data.pkl")
    marks = distance_marks(gt)
    fit, _ = split_marks([m["toVP1"] for m in gt["distanceMeasurement"]], 0.5, 0)
    row = float(np.mean([[marks[i][0][1], marks[i][1][1]] for i in fit]))  # the fit distances' mean row
    w = mean_lane_width(load_system_result(s / "system_auto_calib.json").camera((1920, 1080)), gt["laneDivLines"], row)
    assert 3.0 < w < 4.0 and f"at the start {w:.3f} m" in r.stdout
    # refused where it cannot work, naming what is missing
    r = run("brno", "calibrate", "--gt", s / "gt_data.pkl", "--result", s / "system_auto_calib.json", "--lane-width", 3.5,
            "--method", "legacy", "--out", out)
    assert r.returncode == 2 and "--method joint" in r.stderr and "Traceback" not in r.stderr
    r = run("brno", "calibrate", "--gt", s / "gt_data.pkl", "--result", s / "system_auto_calib.json", "--lane-width", 3.5,
            "--no-lane-vp", "--out", out)
    assert r.returncode == 2 and "laneDivLines" in r.stderr and "gt_data.pkl" in r.stderr

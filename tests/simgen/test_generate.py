"""The generator end to end with the real renderer: masks, determinism, shards, kill-and-resume, bad input.

The masks against the labelled boxes at the pixel-centre convention: test_render_vs_label.py."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration
from simgen.check import check_dataset
from simgen.dataset import generate

ROOT = Path(__file__).resolve().parents[2]
SIMGEN = Path(sys.executable).with_name("simgen")


def files(root: Path) -> dict:
    """Relative path -> bytes of every file of a dataset except the manifest."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != "manifest.json"}


def test_generate_writes_a_valid_dataset(tmp_path, small_scene):
    out = tmp_path / "ds"
    report = generate(small_scene, 4, out, seed=1, masks=True, progress=False)
    assert report.written == 4
    check = check_dataset(out)
    assert check.ok, check.errors[:5]
    assert check.max_reprojection_px < 1e-3 and check.images == 4  # the XML/Calib round trip (one camera wrote both)
    layout = DatasetLayout(out)
    assert len(layout.read_split("train")) + len(layout.read_split("val")) == 4
    ann = read_annotation(layout.annotation("small_000000"))
    mask = cv2.imread(str(out / "Masks" / "small_000000.png"), cv2.IMREAD_UNCHANGED)
    assert mask.dtype == np.uint16 and mask.max() <= len(ann.objects)
    for obj in ann.objects:
        assert set(obj.extra) >= {"visibility", "truncation"}
    cam = read_calibration(layout.calibration("small"), (480, 270))
    assert cam.focal == pytest.approx(719.5325)


def test_same_seed_same_bytes_and_shards_union_equals_full_run(tmp_path, small_scene):
    full, sharded = tmp_path / "full", tmp_path / "sharded"
    generate(small_scene, 5, full, seed=7, progress=False)
    generate(small_scene, 5, sharded, seed=7, shard=(0, 2), progress=False)
    generate(small_scene, 5, sharded, seed=7, shard=(1, 2), progress=False)
    assert files(full) == files(sharded)
    other = tmp_path / "other"
    generate(small_scene, 5, other, seed=8, progress=False)
    assert files(other) != files(full)


def complete_annotations(root: Path) -> list:
    """The XML files of finished frames (a killed run may leave a temporary ``.NAME.xml.XXXX.tmp.xml``)."""
    return [p for p in (root / "Annotations").glob("*.xml") if not p.name.startswith(".")]


def test_a_killed_run_resumes_to_the_uninterrupted_dataset(tmp_path, small_scene):
    ref = tmp_path / "ref"
    generate(small_scene, 10, ref, seed=2, masks=True, progress=False)
    out = tmp_path / "killed"
    cmd = [str(SIMGEN), "generate", "--scene", str(small_scene), "--num", "10", "--out", str(out), "--seed", "2",
           "--masks", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(complete_annotations(out)) < 3:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(complete_annotations(out))
    assert 3 <= done < 10, "the run should have been killed part-way"
    for xml in complete_annotations(out):  # every complete frame has its image and mask
        assert (out / "JPEGImages" / f"{xml.stem}.jpg").exists() and (out / "Masks" / f"{xml.stem}.png").exists()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"({done} already complete)" in r.stdout or f"({done + 1} already complete)" in r.stdout
    assert files(out) == files(ref)  # the killed run's temporary files are gone too


def test_bad_scene_is_refused_before_anything_is_written(tmp_path, small_scene):
    bad = tmp_path / "bad.yaml"
    bad.write_text(small_scene.read_text().replace("focal: 719.5325", "focal: -1"))
    out = tmp_path / "never"
    r = subprocess.run([str(SIMGEN), "generate", "--scene", str(bad), "--num", "2", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.count("\n") == 1 and "camera.focal" in r.stderr and str(bad) in r.stderr


def test_a_folder_of_another_seed_is_refused_unless_overwrite(tmp_path, small_scene):
    out = tmp_path / "ds"
    generate(small_scene, 1, out, seed=0, progress=False)
    from simgen.dataset import DatasetConflict

    with pytest.raises(DatasetConflict, match="another config or seed"):
        generate(small_scene, 1, out, seed=1, progress=False)
    generate(small_scene, 1, out, seed=1, overwrite=True, progress=False)


def test_pan0_scene_generates_and_checks(tmp_path):
    scene = tmp_path / "pan0.yaml"
    text = (ROOT / "scenes" / "edge_pan0.yaml").read_text()
    scene.write_text(text.replace("focal: 2878.13", "focal: 719.5325").replace("image_size: [1920, 1080]", "image_size: [480, 270]"))
    out = tmp_path / "ds"
    generate(scene, 2, out, seed=0, progress=False)
    report = check_dataset(out)
    assert report.ok and sum(report.objects.values()) > 0, report.errors[:3]


def test_check_finds_a_corrupted_label(tmp_path, small_scene):
    out = tmp_path / "ds"
    generate(small_scene, 1, out, seed=0, progress=False)
    xml = out / "Annotations" / "small_000000.xml"
    text = xml.read_text()
    start = text.index("<base_point>") + len("<base_point>")
    xml.write_text(text[:start] + "1 1" + text[text.index("</base_point>"):])
    report = check_dataset(out)
    assert not report.ok and any("base_point" in e for e in report.errors)


def test_preview_draws_the_ground_truth(tmp_path, small_scene):
    out = tmp_path / "p.png"
    r = subprocess.run([str(SIMGEN), "preview", "--scene", str(small_scene), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(out))
    assert img.shape == (270, 480, 3)


def test_worker_processes_write_the_same_dataset(tmp_path, small_scene):
    one, two = tmp_path / "one", tmp_path / "two"
    generate(small_scene, 4, one, seed=3, masks=True, progress=False)
    r = subprocess.run([str(SIMGEN), "generate", "--scene", str(small_scene), "--num", "4", "--out", str(two),
                        "--seed", "3", "--masks", "--workers", "2", "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert files(one) == files(two)


def test_osmesa_backend_renders_the_same_masks_and_visibility(tmp_path, small_scene):
    egl, osm = tmp_path / "egl", tmp_path / "osmesa"
    for out, backend in ((egl, "egl"), (osm, "osmesa")):
        r = subprocess.run([str(SIMGEN), "generate", "--scene", str(small_scene), "--num", "1", "--out", str(out),
                            "--seed", "0", "--masks", "--backend", backend, "--quiet"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    xml = "Annotations/small_000000.xml"
    a, b = (read_annotation(d / xml) for d in (egl, osm))
    for oa, ob in zip(a.objects, b.objects):
        assert abs(float(oa.extra["visibility"]) - float(ob.extra["visibility"])) < 0.02
    ma, mb = (cv2.imread(str(d / "Masks" / "small_000000.png"), cv2.IMREAD_UNCHANGED) for d in (egl, osm))
    assert (ma != mb).mean() < 0.002  # the two rasterisers agree on all but a few edge pixels


def test_a_failed_write_stops_the_run_and_the_rerun_completes_the_same_dataset(tmp_path, small_scene):
    """Frames are written in a thread beside the rendering: a write that fails (here the mask's name is taken by a
    folder) raises in generate(); the frames before it are complete, it and the later ones are not; once the cause
    is gone the same command resumes to the uninterrupted run's bytes."""
    ref = tmp_path / "ref"
    generate(small_scene, 6, ref, seed=5, masks=True, progress=False)
    out = tmp_path / "out"
    blocker = out / "Masks" / "small_000002.png"
    (blocker / "x").mkdir(parents=True)
    with pytest.raises(OSError):
        generate(small_scene, 6, out, seed=5, masks=True, progress=False)
    assert sorted(p.stem for p in complete_annotations(out)) == ["small_000000", "small_000001"]
    (blocker / "x").rmdir()
    blocker.rmdir()
    report = generate(small_scene, 6, out, seed=5, masks=True, progress=False)
    assert report.skipped == 2 and report.written == 4
    assert files(out) == files(ref)


def test_chunks_cover_the_frames_in_order():
    from simgen.dataset import chunks

    for n, workers in ((0, 2), (1, 2), (7, 2), (100, 2), (1000, 4)):
        todo = list(range(3, 3 + n))
        parts = chunks(todo, workers)
        assert [i for part in parts for i in part] == todo
        assert all(1 <= len(part) <= 8 for part in parts)


def test_noise_bank_built_in_a_thread_is_the_one_built_in_place():
    from simgen import frame as fr

    size = 3 * 7 * 11
    fr._NOISE_BANK.clear()
    in_place = fr.noise_bank(size).copy()
    fr._NOISE_BANK.clear()
    fr.prepare_noise_bank(size).join()
    assert fr._NOISE_BANK[size].tobytes() == in_place.tobytes()
    assert fr.noise_bank(size) is fr._NOISE_BANK[size]  # built once

"""``export_official``: whole pixels, veh_angle, split lists, paper-form calibrations, refusal / nearest camera."""
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel
from centerloc3d.io.official_export import CameraNotPaperForm, export_official
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration, write_calibration

TWO_D = ("bbox2d", "base_point", "veh_loc_2d")


def _rounded(x):
    x = np.asarray(x, dtype=np.float64)
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def generated(tmp_path_factory, small_scene_yaml, name, frames=3, **camera_changes):
    """A small simgen dataset; ``camera_changes``: text replacements in the scene's camera line."""
    from simgen.dataset import generate

    text = small_scene_yaml(name, width=320)
    for old, new in camera_changes.values():
        assert old in text
        text = text.replace(old, new)
    folder = tmp_path_factory.mktemp(name)
    (folder / f"{name}.yaml").write_text(text)
    generate(folder / f"{name}.yaml", frames, folder / "data", seed=1, progress=False)
    return folder / "data"


@pytest.fixture(scope="module")
def sim(tmp_path_factory, small_scene_yaml):
    return generated(tmp_path_factory, small_scene_yaml, "exp")


@pytest.fixture(scope="module")
def sim_pan0(tmp_path_factory, small_scene_yaml):
    return generated(tmp_path_factory, small_scene_yaml, "exppan0", frames=1, pan=("pan: 0.26604", "pan: 0.0"))


@pytest.fixture(scope="module")
def sim_roll(tmp_path_factory, small_scene_yaml):
    return generated(tmp_path_factory, small_scene_yaml, "exproll", frames=2, roll=("image_size: [320, 180]}",
                                                                                     "image_size: [320, 180], roll: 0.03}"))


def _official_ints(xml_path: Path) -> dict:
    """Parse an exported annotation the way the official scripts do (``int()`` of every 2D value)."""
    root = ET.parse(xml_path).getroot()
    objs = []
    for obj in root.findall("object"):
        o = {tag: [int(t) for t in obj.find(tag).text.split(" ")] for tag in TWO_D}
        o["vertex2d"] = [int(i) for x in re.findall(r"[(](.*?)[)]", obj.find("vertex2d").text) for i in x.split(", ")]
        o["veh_angle"] = float(obj.find("veh_angle").text)
        [float(s) for s in obj.find("veh_size").text.split(" ")]
        objs.append(o)
    return {"calibfile": root.find("calibfile").text, "filename": root.find("filename").text, "objects": objs}


def _check_export_matches(src_root: Path, out: Path):
    src, dst = DatasetLayout(src_root), DatasetLayout(out)
    assert dst.annotation_ids() == src.annotation_ids()
    n = 0
    for iid in src.annotation_ids():
        a, b = read_annotation(src.annotation(iid)), read_annotation(dst.annotation(iid))
        ints = _official_ints(dst.annotation(iid))
        assert Path(ints["filename"]).is_file() and Path(ints["filename"]).parent == out / "JPEGImages"
        assert ints["calibfile"].split("/")[-1] == Path(ints["calibfile"]).name  # data2script.py keeps the name after '/'
        assert (out / "Calib" / ints["calibfile"].split("/")[-1]).is_file()
        assert dst.resolve_image(b).read_bytes() == src.resolve_image(a).read_bytes()
        assert len(a.objects) == len(b.objects) == len(ints["objects"])
        for oa, ob, oi in zip(a.objects, b.objects, ints["objects"]):
            for tag, value in (("bbox2d", oa.bbox2d), ("base_point", oa.base_point), ("veh_loc_2d", oa.centroid2d),
                               ("vertex2d", oa.vertex2d)):
                assert np.array_equal(oi[tag], _rounded(value).ravel()), tag
            for name in ("bbox2d", "vertex2d", "base_point", "centroid2d"):
                assert np.abs(getattr(ob, name) - getattr(oa, name)).max() <= 0.5
            assert ob.type == oa.type and ob.perspective == oa.perspective
            assert np.array_equal(ob.dims, oa.dims)
            assert np.allclose(ob.vertex3d, oa.vertex3d, rtol=0, atol=1e-9)
            assert ob.angle is not None and oi["veh_angle"] == ob.angle
            if oa.angle is not None:
                assert ob.angle == oa.angle
            n += 1
    return n


def test_a_generated_dataset_exports_whole_pixels_that_read_back(sim, tmp_path):
    out = tmp_path / "DATA2021"
    report = export_official(sim, out)
    assert report.images == 3 and report.objects == _check_export_matches(sim, out) > 0
    for name in ("train", "val", "trainval", "test"):
        assert (out / "ImageSets" / "Main" / f"{name}.txt").is_file()
        src = sim / "ImageSets" / "Main" / f"{name}.txt"
        if src.is_file():
            assert (out / "ImageSets" / "Main" / f"{name}.txt").read_text().split() == src.read_text().split()
    # axis-aligned synthetic vehicles get the real labels' 180.0
    text = next((out / "Annotations").glob("*.xml")).read_text()
    assert "<veh_angle>" in text and re.search(r"<(bbox2d|base_point|veh_loc_2d)>[^<]*\.", text) is None
    # idempotent: a second run writes nothing and changes nothing
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    again = export_official(sim, out)
    assert again.written == 0 and again.unchanged == len(before)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_the_real_reference_dataset_exports_unchanged_values(svld3d_dir, tmp_path):
    out = tmp_path / "DATA2021"
    report = export_official(svld3d_dir, out)
    assert _check_export_matches(svld3d_dir, out) == report.objects == 1
    assert (out / "ImageSets" / "Main" / "test.txt").read_text() == ""
    obj = read_annotation(out / "Annotations" / "session0_center_000000.xml").objects[0]
    assert obj.angle == 180.0 and "<veh_angle>180.0</veh_angle>" in (out / "Annotations" / "session0_center_000000.xml").read_text()
    src_cam = read_calibration(svld3d_dir / "Calib" / "session0_centre_calibParams.xml", (1920, 1080))
    cam = read_calibration(out / "Calib" / "session0_centre_calibParams.xml", (1920, 1080))
    assert (cam.focal, cam.tilt, cam.pan, cam.height) == (src_cam.focal, src_cam.tilt, src_cam.pan, src_cam.height)


def test_labelimg3d_layout_puts_image_xml_and_calib_side_by_side(svld3d_dir, tmp_path):
    out = tmp_path / "labelimg"
    export_official(svld3d_dir, out, layout="labelimg3d")
    folder = out / "session0_centre_calibParams"
    image = folder / "session0_center_000000.jpg"
    assert image.is_file()
    assert Path(str(image).split(".")[0] + ".xml").is_file()  # how LabelImg-3D finds an image's XML
    assert [p.name for p in (folder / "calib").iterdir()] == ["session0_centre_calibParams.xml"]  # it reads the one file
    ints = _official_ints(folder / "session0_center_000000.xml")
    assert ints["calibfile"] == (folder / "calib" / "session0_centre_calibParams.xml").as_posix()


def _horizon_from_matrix(P):
    """Image of the road plane's line at infinity: l = H^-T (0, 0, 1) with H the plane z = 0 homography."""
    H = np.asarray(P)[:, [0, 1, 3]]
    line = np.linalg.solve(H.T, [0.0, 0.0, 1.0])
    return line / np.linalg.norm(line[:2])


def _vanish_points(path):
    return np.array([float(t) for t in ET.parse(path).getroot().find("vanishPoints").text.split()]).reshape(2, 2)


def test_pan_zero_calibration_gets_a_finite_second_vanishing_point_on_the_horizon(sim_pan0, tmp_path):
    out = tmp_path / "DATA2021"
    export_official(sim_pan0, out)
    (calib,) = (out / "Calib").glob("*.xml")
    src = read_calibration(sim_pan0 / "Calib" / calib.name, (320, 180))
    assert src.pan == 0.0
    vp = _vanish_points(calib)
    assert np.all(np.isfinite(vp)) and np.abs(vp).max() < 1e7
    assert np.linalg.norm(vp[1] - vp[0]) > 1e5  # far along the horizon, not a second copy of vp1
    line = _horizon_from_matrix(src.P)
    for p in vp:
        assert abs(line @ [p[0], p[1], 1.0]) < 1e-6
    # LabelImg-3D: float32, int(), slope of the line through the two points
    v = np.array(vp.ravel(), dtype=np.float32)
    rd_x, rd_y, prd_x, prd_y = (int(t) for t in v)
    assert (prd_y - rd_y) / (prd_x - rd_x) == pytest.approx(-line[0] / line[1], abs=1e-5)
    back = read_calibration(calib, (320, 180))
    assert np.allclose(back.P, src.P, rtol=1e-12, atol=1e-9)


def test_a_nonzero_pan_keeps_its_true_second_vanishing_point(scene_camera, tmp_path):
    from centerloc3d.io.svld3d import calibration_to_xml

    cam = scene_camera("A")
    path = tmp_path / "c.xml"
    path.write_text(calibration_to_xml(cam))
    vp = _vanish_points(path)
    assert np.allclose(vp[0], cam.vanishing_point((0, 1, 0)), atol=1e-9)
    assert np.allclose(vp[1], cam.vanishing_point((1, 0, 0)), atol=1e-7)


def test_a_roll_camera_is_refused_naming_the_file_and_the_field(sim_roll, tmp_path):
    with pytest.raises(CameraNotPaperForm) as exc:
        export_official(sim_roll, tmp_path / "out")
    (calib,) = (sim_roll / "Calib").glob("*.xml")
    assert str(calib) in str(exc.value) and "field 'roll'" in str(exc.value)
    assert exc.value.field == "roll"


def test_an_off_centre_principal_point_is_refused(sim, tmp_path):
    root = tmp_path / "src"
    shutil.copytree(sim, root)
    (calib,) = (root / "Calib").glob("*.xml")
    cam = read_calibration(calib, (320, 180))
    write_calibration(cam.replace(principal_point=(165.0, 88.0)), calib)
    with pytest.raises(CameraNotPaperForm, match="field 'principal_point'") as exc:
        export_official(root, tmp_path / "out")
    assert calib.name in str(exc.value)


def test_a_roll_camera_gets_the_nearest_paper_camera_with_its_stated_error(sim_roll, tmp_path):
    out = tmp_path / "DATA2021"
    report = export_official(sim_roll, out, approximate_cameras=True)
    (fit,) = report.fits
    (calib,) = (out / "Calib").glob("*.xml")
    root = ET.parse(calib).getroot()
    assert root.find("calib_matrix") is None and root.find("f") is not None
    exported = read_calibration(calib, (320, 180))
    assert exported.roll == pytest.approx(0.0, abs=1e-12) and exported.principal_point == (160.0, 90.0)
    source = read_calibration(sim_roll / "Calib" / calib.name, (320, 180))
    assert source.roll == pytest.approx(0.03)
    # independent recomputation: project every labelled vertex with both cameras
    layout = DatasetLayout(sim_roll)
    pts = np.concatenate([o.vertex3d for i in layout.annotation_ids() for o in read_annotation(layout.annotation(i)).objects])
    P0, P1 = source.P, exported.P
    h = np.c_[pts, np.ones(len(pts))]
    a, b = h @ P0.T, h @ P1.T
    err = np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)
    assert fit.vertices == len(pts) > 0
    assert fit.mean_px == pytest.approx(err.mean(), rel=1e-6) and fit.max_px == pytest.approx(err.max(), rel=1e-6)
    assert 0 < fit.mean_px <= fit.max_px < 20
    # the fitted camera is the best one: a nudged one is worse
    worse = CameraModel(exported.focal * 1.01, exported.tilt, exported.pan, exported.height, (320, 180))
    c = h @ worse.P.T
    assert np.linalg.norm(a[:, :2] / a[:, 2:] - c[:, :2] / c[:, 2:], axis=1).mean() > err.mean()

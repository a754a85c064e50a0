"""SVLD-3D formats: the real annotation, calibration and flat list; round trips; malformed files; layout."""
from __future__ import annotations

import math
import re
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel, box_2d, box_vertices, projected_center
from centerloc3d.io import (
    Annotation,
    DataFormatError,
    DatasetLayout,
    ObjectLabel,
    read_annotation,
    read_calibration,
    read_flat_list,
    resolve_in_root,
    write_annotation,
    write_calibration,
)

ANNOTATION = "Annotations/session0_center_000000.xml"
CALIB = "Calib/session0_centre_calibParams.xml"
FLAT = "DATA2021_val_excerpt.txt"
OBJECT_TAGS = ["type", "bbox2d", "vertex2d", "veh_size", "perspective", "base_point", "vertex3d", "veh_loc_2d"]


def numbers(text):
    return [float(t) for t in re.findall(r"[-+]?\d+\.?\d*(?:[eE][-+]?\d+)?", text)]


# --------------------------------------------------------------------------- the real annotation
def test_read_reference_annotation(svld3d_dir):
    ann = read_annotation(svld3d_dir / ANNOTATION)
    assert ann.filename == "E:/PythonCodes/labelimg3d_v3/Labelimg3D/dataset_demo/session0_center_000000.jpg"
    assert ann.calibfile.endswith("calib/session0_centre_calibParams.xml")
    assert ann.size == (1920, 1080, 3)
    assert ann.image_id == "session0_center_000000"
    assert len(ann.objects) == 1
    obj = ann.objects[0]
    assert obj.type == "Car"
    np.testing.assert_array_equal(obj.bbox2d, [389, 268, 65, 51])
    np.testing.assert_array_equal(obj.base_point, [453, 319])
    np.testing.assert_array_equal(obj.vertex2d[0], [400, 320])
    np.testing.assert_array_equal(obj.vertex2d[7], [388, 265])
    np.testing.assert_array_equal(obj.base_point, obj.vertex2d[1])  # base point = vertex 1
    np.testing.assert_array_equal(obj.dims, [4.5, 1.8, 1.5])
    assert obj.perspective == "right"
    assert obj.vertex3d.shape == (8, 3)
    assert obj.vertex3d[0, 0] == pytest.approx(7.375115639226818, abs=1e-12)  # millimetres on disk, metres here
    assert obj.vertex3d[1, 1] == pytest.approx(99.8569779959265, abs=1e-12)
    assert obj.vertex3d[4, 2] == pytest.approx(1.5)
    np.testing.assert_array_equal(obj.centroid2d, [420, 292])
    assert obj.angle == 180.0


def test_reference_annotation_values_match_the_file_text(svld3d_dir):
    node = ET.parse(svld3d_dir / ANNOTATION).getroot().find("object")
    obj = read_annotation(svld3d_dir / ANNOTATION).objects[0]
    np.testing.assert_allclose(obj.vertex3d.ravel() * 1000.0, numbers(node.findtext("vertex3d")), rtol=1e-15)
    np.testing.assert_array_equal(obj.vertex2d.ravel(), numbers(node.findtext("vertex2d")))


# --------------------------------------------------------------------------- annotation round trip
def assert_labels_equal(a: ObjectLabel, b: ObjectLabel):
    assert a.type == b.type and a.perspective == b.perspective and a.angle == b.angle and a.extra == b.extra
    for name in ("bbox2d", "vertex2d", "dims", "base_point", "centroid2d"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    if a.vertex3d is None:
        assert b.vertex3d is None
    else:
        np.testing.assert_allclose(a.vertex3d, b.vertex3d, rtol=1e-15, atol=1e-15)


def test_annotation_write_read_round_trip(svld3d_dir, tmp_path):
    ann = read_annotation(svld3d_dir / ANNOTATION)
    out = tmp_path / "Annotations" / "x.xml"
    write_annotation(ann, out)
    back = read_annotation(out)
    assert (back.filename, back.calibfile, back.size) == (ann.filename, ann.calibfile, ann.size)
    assert len(back.objects) == 1
    assert_labels_equal(back.objects[0], ann.objects[0])


def synthetic_annotation():
    cam = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080))
    objs = []
    for center, dims, kind in [((5.3, 41.7, 0.73), (4.41, 1.79, 1.46), "Car"), ((-3.9, 60.2, 1.42), (11.3, 2.7, 2.85), "Bus")]:
        v3 = box_vertices(center, dims, 0.0)
        v2 = cam.project(v3)
        objs.append(ObjectLabel(type=kind, bbox2d=box_2d(v2), vertex2d=v2, dims=np.array(dims),
                                perspective="right" if center[0] >= 0 else "left", base_point=v2[1], vertex3d=v3,
                                centroid2d=projected_center(cam, v3), angle=None,
                                extra={"visibility": "0.85", "truncation": "0", "occlusion": "1"}))
    return Annotation(filename="/tmp/gen/JPEGImages/s_000001.jpg", calibfile="/tmp/gen/Calib/s.xml",
                      size=(1920, 1080, 3), objects=objs)


def test_synthetic_annotation_round_trip_exact(tmp_path):
    ann = synthetic_annotation()
    write_annotation(ann, tmp_path / "s.xml")
    back = read_annotation(tmp_path / "s.xml")
    for a, b in zip(ann.objects, back.objects):
        assert_labels_equal(a, b)


def test_written_xml_has_official_tags(tmp_path):
    ann = synthetic_annotation()
    write_annotation(ann, tmp_path / "s.xml")
    root = ET.parse(tmp_path / "s.xml").getroot()  # a plain, independent parser
    assert root.tag == "annotation"
    assert root.findtext("filename") == ann.filename and root.findtext("calibfile") == ann.calibfile
    assert [root.findtext(f"size/{t}") for t in ("width", "height", "depth")] == ["1920", "1080", "3"]
    objects = root.findall("object")
    assert len(objects) == 2
    for node, obj in zip(objects, ann.objects):
        tags = [c.tag for c in node]
        assert tags[:len(OBJECT_TAGS)] == OBJECT_TAGS
        assert node.findtext("type") == obj.type
        assert len(re.findall(r"\(([^()]*)\)", node.findtext("vertex2d"))) == 8
        np.testing.assert_allclose(numbers(node.findtext("vertex2d")), obj.vertex2d.ravel(), rtol=1e-15)
        np.testing.assert_allclose(numbers(node.findtext("vertex3d")), obj.vertex3d.ravel() * 1000.0, rtol=1e-12)  # mm
        np.testing.assert_allclose(numbers(node.findtext("veh_size")), obj.dims)
        np.testing.assert_allclose(numbers(node.findtext("bbox2d")), obj.bbox2d, rtol=1e-15)
        np.testing.assert_allclose(numbers(node.findtext("base_point")), obj.vertex2d[1], rtol=1e-15)
        np.testing.assert_allclose(numbers(node.findtext("veh_loc_2d")), obj.centroid2d, rtol=1e-15)
        assert node.findtext("perspective") == obj.perspective
        assert node.findtext("visibility") == "0.85"


def test_written_reference_matches_original_with_plain_parser(svld3d_dir, tmp_path):
    write_annotation(read_annotation(svld3d_dir / ANNOTATION), tmp_path / "r.xml")
    a = ET.parse(svld3d_dir / ANNOTATION).getroot().find("object")
    b = ET.parse(tmp_path / "r.xml").getroot().find("object")
    for tag in OBJECT_TAGS + ["veh_angle"]:
        if tag in ("type", "perspective"):
            assert a.findtext(tag) == b.findtext(tag)
        else:
            np.testing.assert_allclose(numbers(b.findtext(tag)), numbers(a.findtext(tag)), rtol=1e-15, err_msg=tag)


def test_write_annotation_refuses_non_finite(tmp_path):
    ann = synthetic_annotation()
    ann.objects[0].bbox2d = np.array([1.0, math.nan, 3.0, 4.0])
    with pytest.raises(ValueError, match="bbox2d"):
        write_annotation(ann, tmp_path / "bad.xml")
    assert not (tmp_path / "bad.xml").exists()


# --------------------------------------------------------------------------- malformed annotations
def _mutated(svld3d_dir, tmp_path, old, new, count=1):
    text = (svld3d_dir / ANNOTATION).read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "bad.xml"
    path.write_text(text.replace(old, new, count), encoding="utf-8")
    return path


def _assert_format_error(path, field_part):
    with pytest.raises(DataFormatError) as info:
        read_annotation(path)
    assert info.value.path == str(path)
    assert field_part in info.value.field
    assert str(path) in str(info.value) and field_part in str(info.value)


def test_truncated_annotation(svld3d_dir, tmp_path):
    text = (svld3d_dir / ANNOTATION).read_text(encoding="utf-8")
    path = tmp_path / "bad.xml"
    path.write_text(text[: len(text) // 2], encoding="utf-8")
    _assert_format_error(path, "xml")


def test_wrong_vertex_count(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, " (388, 265)</vertex2d>", "</vertex2d>"), "vertex2d")


def test_wrong_vertex3d_count(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<vertex3d>(7375.115639226818, 99837.42776576914, 0.0) ", "<vertex3d>"), "vertex3d")


def test_non_number(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<bbox2d>389 268", "<bbox2d>389 abc"), "bbox2d")


def test_nan_value(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<base_point>453 319", "<base_point>nan 319"), "base_point")


def test_inf_in_vertex3d(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "(7375.115639226818,", "(inf,"), "vertex3d")


def test_unknown_type(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<type>Car</type>", "<type>Tractor</type>"), "type")


def test_bad_perspective(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<perspective>right", "<perspective>up"), "perspective")


def test_missing_tag(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<veh_size>4.5 1.8 1.5</veh_size>", ""), "veh_size")


def test_non_positive_size(svld3d_dir, tmp_path):
    _assert_format_error(_mutated(svld3d_dir, tmp_path, "<veh_size>4.5 1.8 1.5", "<veh_size>4.5 0 1.5"), "veh_size")


def test_entity_expansion_bomb(svld3d_dir, tmp_path):
    bomb = ('<?xml version="1.0" encoding="utf-8"?>\n<!DOCTYPE annotation [\n <!ENTITY a "aaaaaaaaaa">\n'
            ' <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">\n <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">\n'
            ' <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">\n]>\n<annotation>')
    _assert_format_error(_mutated(svld3d_dir, tmp_path, '<?xml version="1.0" encoding="utf-8"?>\n<annotation>', bomb), "xml")


def test_extra_tags_do_not_break_reader(svld3d_dir, tmp_path):
    path = _mutated(svld3d_dir, tmp_path, "<veh_angle>", "<visibility>0.5</visibility><truncation>0.1</truncation><veh_angle>")
    obj = read_annotation(path).objects[0]
    assert obj.extra == {"visibility": "0.5", "truncation": "0.1"}
    assert obj.type == "Car" and obj.angle == 180.0


# --------------------------------------------------------------------------- ignore regions (our extension)
def test_the_official_file_has_no_ignore_region(svld3d_dir):
    assert read_annotation(svld3d_dir / ANNOTATION).ignore.shape == (0, 4)


def test_ignore_regions_round_trip_after_the_objects_and_an_official_reader_skips_them(svld3d_dir, tmp_path):
    from dataclasses import replace

    ann = read_annotation(svld3d_dir / ANNOTATION)
    rects = np.array([[10.5, 20.0, 60.25, 45.0], [1000.0, 300.0, 1100.0, 380.0]])
    write_annotation(replace(ann, ignore=rects), tmp_path / "i.xml")
    back = read_annotation(tmp_path / "i.xml")
    np.testing.assert_array_equal(back.ignore, rects)
    assert len(back.objects) == 1
    assert_labels_equal(ann.objects[0], back.objects[0])
    root = ET.parse(tmp_path / "i.xml").getroot()  # a plain parser: the objects as before, the regions after them
    assert [c.tag for c in root][-3:] == ["object", "ignore_region", "ignore_region"]
    assert root.findtext("ignore_region") == "10.5 20 60.25 45"
    assert len(root.findall("object")) == 1


@pytest.mark.parametrize("text", ["10 20 5 45", "10 20 60", "10 nan 60 45"])
def test_a_bad_ignore_region_names_the_file_and_the_field(svld3d_dir, tmp_path, text):
    path = _mutated(svld3d_dir, tmp_path, "</annotation>", f"<ignore_region>{text}</ignore_region></annotation>")
    _assert_format_error(path, "ignore_region[0]")


def test_write_annotation_refuses_an_empty_ignore_region(tmp_path):
    from dataclasses import replace

    with pytest.raises(ValueError, match="ignore regions"):
        write_annotation(replace(synthetic_annotation(), ignore=np.array([[5.0, 5.0, 5.0, 9.0]])), tmp_path / "bad.xml")
    assert not (tmp_path / "bad.xml").exists()


# --------------------------------------------------------------------------- calibration
def test_read_reference_calibration(svld3d_dir):
    cam = read_calibration(svld3d_dir / CALIB, (1920, 1080))
    assert cam.focal == pytest.approx(2878.13134765625, rel=1e-12)
    assert cam.tilt == pytest.approx(0.17874455451965332, abs=1e-15)
    assert cam.pan == pytest.approx(0.266044020652771, abs=1e-15)
    assert cam.height == pytest.approx(10.11908203125, rel=1e-12)  # 10119.08 mm on disk
    assert cam.principal_point == (960.0, 540.0)


def test_calibration_write_read_round_trip(tmp_path):
    cam = CameraModel(3384.25, 0.26295, -0.24869, 8.12649, (1920, 1080))
    write_calibration(cam, tmp_path / "c.xml")
    root = ET.parse(tmp_path / "c.xml").getroot()
    assert root.tag == "opencv_storage"
    assert float(root.findtext("h")) == pytest.approx(8126.49)  # millimetres
    assert len(numbers(root.findtext("vanishPoints"))) == 4
    back = read_calibration(tmp_path / "c.xml", (1920, 1080))
    assert (back.focal, back.tilt, back.pan) == (cam.focal, cam.tilt, cam.pan)
    assert back.height == pytest.approx(cam.height, rel=1e-15)


def test_calibration_round_trip_pan_zero(tmp_path):
    cam = CameraModel(2500.0, 0.2, 0.0, 9.0, (1920, 1080))
    write_calibration(cam, tmp_path / "c.xml")
    back = read_calibration(tmp_path / "c.xml", (1920, 1080))
    np.testing.assert_allclose(back.P, cam.P, rtol=1e-15)


def test_calibration_with_roll_writes_matrix(tmp_path):
    cam = CameraModel(2200.0, 0.22, 0.15, 9.5, (1920, 1080), roll=0.05)
    write_calibration(cam, tmp_path / "c.xml")
    root = ET.parse(tmp_path / "c.xml").getroot()
    assert root.find("calib_matrix") is not None and root.find("f") is None
    assert len(root.find("calib_matrix").findtext("data").split()) == 12
    back = read_calibration(tmp_path / "c.xml", (1920, 1080))
    np.testing.assert_allclose(back.P, cam.P, rtol=1e-15)
    assert back.roll == pytest.approx(0.05, abs=1e-9)


def test_calibration_general_matrix_round_trip(tmp_path):
    P = np.diag([1.1, 1.0, 1.0]) @ CameraModel(2200.0, 0.22, 0.15, 9.5, (1920, 1080)).P
    write_calibration(CameraModel.from_matrix(P, (1920, 1080)), tmp_path / "c.xml")
    back = read_calibration(tmp_path / "c.xml", (1920, 1080))
    assert back.focal is None
    np.testing.assert_allclose(back.P, P, rtol=1e-15)


@pytest.mark.parametrize("old, new, field", [
    ("<f>2.8781313476562500e+03</f>", "<f>abc</f>", "f"),
    ("<h>1.0119082031250000e+04</h>", "", "h"),
    ("<f>2.8781313476562500e+03</f>", "<f>nan</f>", "f"),
    ("<f>2.8781313476562500e+03</f>", "<f>-5</f>", "camera"),
    ("<fi>1.7874455451965332e-01</fi>", "<fi>2.0</fi>", "camera"),
])
def test_malformed_calibration(svld3d_dir, tmp_path, old, new, field):
    path = tmp_path / "calib.xml"
    path.write_text((svld3d_dir / CALIB).read_text().replace(old, new))
    with pytest.raises(DataFormatError) as info:
        read_calibration(path, (1920, 1080))
    assert info.value.path == str(path) and info.value.field == field


def test_malformed_calibration_matrix(tmp_path):
    path = tmp_path / "calib.xml"
    path.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<calib_matrix type_id="opencv-matrix"><rows>3</rows>'
                    "<cols>4</cols><dt>d</dt><data>1 0 0 0 0 1 0 0 0 0 1</data></calib_matrix>\n</opencv_storage>\n")
    with pytest.raises(DataFormatError) as info:
        read_calibration(path, (1920, 1080))
    assert info.value.field == "calib_matrix"


# --------------------------------------------------------------------------- flat lists
def test_flat_list_excerpt(svld3d_dir):
    path = svld3d_dir / FLAT
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    counts = [len(parts) - 2 for parts in lines]  # counted independently from the file
    assert counts == [6, 4, 2, 2, 2]
    rows = list(read_flat_list(path))
    assert [len(objs) for _, _, objs in rows] == counts
    image, calib, objs = rows[0]
    assert image == "../DATAdevkit/DATA2021/JPEGImages/session0_center_000234.jpg"
    assert calib == r"../DATAdevkit/DATA2021/Calib\session0_centre_calibParams.xml"
    first = objs[0]
    assert first.type == "Car" and first.perspective == "right" and first.vertex3d is None
    np.testing.assert_array_equal(first.bbox2d, [975, 581, 198, 174])
    np.testing.assert_array_equal(first.centroid2d, [1064, 666])
    np.testing.assert_array_equal(first.vertex2d[0], [1058, 763])
    np.testing.assert_array_equal(first.vertex2d[7], [964, 586])
    np.testing.assert_allclose(first.dims, [4.74, 1.69, 1.6])
    np.testing.assert_array_equal(first.base_point, [1174, 755])


def test_flat_list_values_match_tokens(svld3d_dir):
    path = svld3d_dir / FLAT
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    for parts, (_, _, objs) in zip(lines, read_flat_list(path)):
        for token, obj in zip(parts[2:], objs):
            v = [float(x) for x in token.split(",")]
            assert len(v) == 29
            np.testing.assert_array_equal(obj.vertex2d.ravel(), v[7:23])
            np.testing.assert_array_equal(obj.base_point, obj.vertex2d[1])  # base point = vertex 1 in every row
            assert obj.type == {0: "Car", 1: "Truck", 2: "Bus"}[int(v[4])]


def test_flat_list_paths_resolve_by_file_name(svld3d_dir):
    # the official lists record '../DATAdevkit/...' paths: resolved by file name inside the root
    image, calib, _ = next(read_flat_list(svld3d_dir / FLAT))
    assert resolve_in_root(image, svld3d_dir, "JPEGImages", by_name=True) == (svld3d_dir / "JPEGImages" / "session0_center_000234.jpg").resolve()
    assert resolve_in_root(calib, svld3d_dir, "Calib", by_name=True) == (svld3d_dir / "Calib" / "session0_centre_calibParams.xml").resolve()
    with pytest.raises(DataFormatError):  # without by_name the climb out of the root is refused
        resolve_in_root(image, svld3d_dir, "JPEGImages")


OBJ = ",".join(["1"] * 4 + ["0"] + ["2"] * 18 + ["4.5", "1.8", "1.5", "1", "2", "2"])


@pytest.mark.parametrize("token, field", [
    (OBJ.rsplit(",", 1)[0], "line 1 object 0"),  # 28 numbers
    (OBJ.replace("4.5", "x"), "line 1 object 0"),
    (OBJ.replace("4.5", "nan"), "line 1 object 0"),
    ("1,1,1,1,3" + OBJ[9:], "class"),
])
def test_flat_list_malformed(tmp_path, token, field):
    assert len(OBJ.split(",")) == 29
    path = tmp_path / "list.txt"
    path.write_text(f"img.jpg calib.xml {token}\n")
    with pytest.raises(DataFormatError) as info:
        list(read_flat_list(path))
    assert info.value.path == str(path) and field in info.value.field


def test_flat_list_line_without_calib(tmp_path):
    path = tmp_path / "list.txt"
    path.write_text("img.jpg calib.xml\nonly_image.jpg\n")
    with pytest.raises(DataFormatError, match="line 2"):
        list(read_flat_list(path))


# --------------------------------------------------------------------------- layout
def test_layout_paths(tmp_path):
    layout = DatasetLayout(tmp_path)
    assert layout.image("a") == tmp_path / "JPEGImages" / "a.jpg"
    assert layout.annotation("a") == tmp_path / "Annotations" / "a.xml"
    assert layout.calibration("s") == tmp_path / "Calib" / "s.xml"
    assert layout.split("train") == tmp_path / "ImageSets" / "Main" / "train.txt"


def test_layout_split_round_trip(tmp_path):
    layout = DatasetLayout(tmp_path)
    layout.write_split("val", ["a_000001", "a_000002"])
    assert (tmp_path / "ImageSets" / "Main" / "val.txt").read_text() == "a_000001\na_000002\n"
    assert layout.read_split("val") == ["a_000001", "a_000002"]
    with pytest.raises(FileNotFoundError, match="test"):
        layout.read_split("test")


def test_layout_resolves_reference_annotation(svld3d_dir):
    layout = DatasetLayout(svld3d_dir)
    assert layout.annotation_ids() == ["session0_center_000000"]
    ann = read_annotation(layout.annotation("session0_center_000000"))
    assert layout.resolve_image(ann) == (svld3d_dir / "JPEGImages" / "session0_center_000000.jpg").resolve()
    assert layout.resolve_calibration(ann) == (svld3d_dir / "Calib" / "session0_centre_calibParams.xml").resolve()
    assert layout.resolve_image(ann).exists() and layout.resolve_calibration(ann).exists()


def test_layout_refuses_climbing_calibfile(svld3d_dir, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(svld3d_dir / "Annotations", root / "Annotations")
    path = root / ANNOTATION
    path.write_text(path.read_text().replace(
        "E:/PythonCodes/labelimg3d_v3/Labelimg3D/dataset_demo/calib/session0_centre_calibParams.xml", "../../etc/passwd"))
    ann = read_annotation(path)
    with pytest.raises(DataFormatError) as info:
        DatasetLayout(root).resolve_calibration(ann)
    assert info.value.field == "calibfile" and info.value.path == str(path)


def test_annotation_cameras_reads_each_calibration_once_per_image_size(svld3d_dir):
    from dataclasses import replace

    from centerloc3d.io.svld3d import annotation_cameras

    ann = read_annotation(svld3d_dir / "Annotations" / "session0_center_000000.xml")  # records an E:/... path
    camera_of = annotation_cameras(svld3d_dir)
    cam = camera_of(ann)
    assert np.allclose(cam.P, read_calibration(svld3d_dir / CALIB, (1920, 1080)).P, atol=0, rtol=0)
    assert camera_of(read_annotation(ann.path)) is cam  # the same file and size: not read again
    half = camera_of(replace(ann, size=(960, 540, 3)))
    assert half is not cam and half.image_size == (960, 540)

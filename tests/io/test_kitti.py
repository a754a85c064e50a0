"""KITTI / Rope3D text files: label lines, calib, denorm; errors name the file, line and field."""
import numpy as np
import pytest

from centerloc3d.io.files import DataFormatError
from centerloc3d.io.kitti import (
    KittiObject, calib_text, label_line, read_calib, read_denorm, read_labels, write_denorm, write_labels,
)
from centerloc3d.io.kitti_camera import read_kitti_camera

KITTI_LINE = "Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70 -1.59"
KITTI_CALIB = """P0: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P1: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
P2: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
P3: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
R0_rect: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01
Tr_velo_to_cam: 7.533745e-03 -9.999714e-01 -6.166020e-04 -4.069766e-03 1.480249e-02 7.280733e-04 -9.998902e-01 -7.631618e-02 9.998621e-01 7.523790e-03 1.480755e-02 -2.717806e-01
Tr_imu_to_velo: 9.999976e-01 7.553071e-04 -2.035826e-03 -8.086759e-01 -7.854027e-04 9.998898e-01 -1.482298e-02 3.195559e-01 2.024406e-03 1.482454e-02 9.998881e-01 -7.997231e-01
"""


def test_a_kitti_label_line_reads_field_by_field(tmp_path):
    p = tmp_path / "000000.txt"
    p.write_text(KITTI_LINE + "\n\nDontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10\n")
    car, dc = read_labels(p)
    assert car.type == "Car" and car.truncated == 0.0 and car.occluded == 0 and car.alpha == -1.58
    assert car.bbox.tolist() == [587.01, 173.33, 614.12, 200.12]
    assert car.dims.tolist() == [1.65, 1.67, 3.64] and car.location.tolist() == [-0.65, 1.71, 46.70]
    assert car.rotation_y == -1.59 and car.score is None and car.line == 1
    assert dc.type == "DontCare" and dc.line == 3


def test_label_lines_round_trip_through_the_writer(tmp_path):
    obj = KittiObject("Van", 0.25, 1, 0.123456, np.array([1.0, 2.5, 300.25, 400.0]), np.array([2.1, 1.9, 5.2]),
                      np.array([-3.5, 1.6, 25.125]), -2.5, score=0.875)
    write_labels(tmp_path / "l.txt", [obj, obj])
    back = read_labels(tmp_path / "l.txt")
    assert len(back) == 2 and back[1].line == 2
    b = back[0]
    assert (b.type, b.truncated, b.occluded, b.alpha, b.rotation_y, b.score) == ("Van", 0.25, 1, 0.123456, -2.5, 0.875)
    assert np.array_equal(b.bbox, obj.bbox) and np.array_equal(b.dims, obj.dims) and np.array_equal(b.location, obj.location)
    assert label_line(obj).split()[:4] == ["Van", "0.25", "1", "0.123456"]
    assert "-0.00" not in label_line(KittiObject("Car", -0.0, 0, -1e-9, np.zeros(4), np.ones(3), np.zeros(3), 0.0))


@pytest.mark.parametrize("text, field", [
    ("Car 0 0 0 1 2 3 4 1 1 1 0 0 10", "line 2"),                 # 14 fields
    ("Car 0 0 0 1 2 3 4 1 1 x 0 0 10 0", "line 2 l"),              # not a number
    ("Car 0 0.5 0 1 2 3 4 1 1 1 0 0 10 0", "line 2 occluded"),     # not an integer
    ("Car 0 0 0 1 2 3 4 1 1 1 0 nan 10 0", "line 2 y"),            # not finite
])
def test_malformed_label_lines_name_file_line_and_field(tmp_path, text, field):
    p = tmp_path / "000007.txt"
    p.write_text(KITTI_LINE + "\n" + text + "\n")
    with pytest.raises(DataFormatError) as info:
        read_labels(p)
    assert str(p) in str(info.value) and f"'{field}'" in str(info.value)


def test_kitti_and_rope3d_calib_files_give_p2(tmp_path):
    (tmp_path / "k.txt").write_text(KITTI_CALIB)
    calib = read_calib(tmp_path / "k.txt")
    assert calib["P2"].shape == (3, 4) and calib["P2"][0, 3] == 44.85728 and calib["R0_rect"].shape == (9,)
    (tmp_path / "r.txt").write_text("P2: 2173.0 0.0 989.0 0.0 0.0 2329.0 560.0 0.0 0.0 0.0 1.0 0.0\n")
    assert read_calib(tmp_path / "r.txt")["P2"][1, 1] == 2329.0
    (tmp_path / "w.txt").write_text(calib_text(calib["P2"]))
    written = read_calib(tmp_path / "w.txt")
    assert np.array_equal(written["P2"], calib["P2"]) and np.array_equal(written["P0"], calib["P2"].ravel())
    assert set(written) == {"P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"}


@pytest.mark.parametrize("text, field", [
    ("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n", "P2"),
    ("P2: 1 0 0 0 0 1 0 0 0 0 1\n", "line 1 P2"),
    ("P2: 1 0 0 0 0 1 0 0 0 0 0 0\n", "line 1 P2"),
    ("this is not a calib\n", "line 1"),
])
def test_malformed_calib_files_name_the_field(tmp_path, text, field):
    p = tmp_path / "c.txt"
    p.write_text(text)
    with pytest.raises(DataFormatError, match=f"field '{field}'"):
        read_calib(p)


def test_denorm_reads_one_plane_and_refuses_others(tmp_path):
    p = tmp_path / "d.txt"
    p.write_text("0.0013 -0.9755 -0.2197 6.02\n")
    assert read_denorm(p).tolist() == [0.0013, -0.9755, -0.2197, 6.02]
    write_denorm(tmp_path / "e.txt", [0.1, -0.9, -0.3, 5.5])
    assert np.allclose(read_denorm(tmp_path / "e.txt"), [0.1, -0.9, -0.3, 5.5], rtol=1e-12)
    p.write_text("0 -1 0\n")
    with pytest.raises(DataFormatError, match="'line 1 denorm'"):
        read_denorm(p)
    p.write_text("0 0 0 4\n")
    with pytest.raises(DataFormatError, match="normal"):
        read_denorm(p)


def test_read_kitti_camera_needs_exactly_one_ground(tmp_path):
    (tmp_path / "k.txt").write_text(KITTI_CALIB)
    (tmp_path / "d.txt").write_text("0 -1 0 1.65\n")
    a, _ = read_kitti_camera(tmp_path / "k.txt", (1242, 375), camera_height=1.65)
    b, _ = read_kitti_camera(tmp_path / "k.txt", (1242, 375), denorm=tmp_path / "d.txt")
    assert np.allclose(a.P, b.P)
    # KITTI's camera 2: level, square pixels -> a paper-form camera 1.65 m minus its centre's y above the road
    C = -np.linalg.solve(read_calib(tmp_path / "k.txt")["P2"][:, :3], read_calib(tmp_path / "k.txt")["P2"][:, 3])
    assert a.has_parameters and a.height == pytest.approx(1.65 - C[1], abs=1e-9)
    assert (a.tilt, a.pan, a.roll) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert a.principal_point == pytest.approx((609.5593, 172.854))
    with pytest.raises(ValueError, match="ground plane"):
        read_kitti_camera(tmp_path / "k.txt", (1242, 375))
    (tmp_path / "bad.txt").write_text("0 1 0 1.65\n")
    with pytest.raises(DataFormatError, match="bad.txt: field 'denorm'.*upside down"):
        read_kitti_camera(tmp_path / "k.txt", (1242, 375), denorm=tmp_path / "bad.txt")

"""decode's ``size_scale`` (a camera's size calibration, ``eval.size_scale``): each class's sizes scaled about the
centre of the bottom face, on exact head maps of scene A's camera (those of test_base_placement.py)."""
import numpy as np
import pytest
from test_base_placement import BOXES, CAMERA, _decode, _outputs

from centerloc3d.decode import size_scale_matrix


def test_decode_scales_each_class_about_the_bottom_face_centre():
    out, dec, camera = _outputs(BOXES), _decode, CAMERA
    out["heatmap"][:, [0, 1]] = out["heatmap"][:, [1, 0]]  # the three peaks as trucks (class 1)
    raw = dec(out)
    factors = np.ones((3, 3))
    factors[1] = (1.1, 1.25, 0.8)
    scaled = dec(out, size_scale=factors)
    assert scaled.names == raw.names == ["Truck"] * 3
    np.testing.assert_allclose(scaled.dims, raw.dims * (1.1, 1.25, 0.8), rtol=1e-12)
    np.testing.assert_allclose(scaled.center3d[:, :2], raw.center3d[:, :2], atol=1e-9)  # where it stands: the same
    np.testing.assert_allclose(scaled.center3d[:, 2], 0.8 * raw.dims[:, 2] / 2, rtol=1e-12)  # on the road, h' / 2 up
    np.testing.assert_allclose(scaled.box3d[:, 3:6], scaled.dims)
    np.testing.assert_allclose(scaled.centroid2d, camera.project(scaled.center3d), atol=1e-6)
    np.testing.assert_allclose(scaled.vertex2d, raw.vertex2d)  # the regressed vertices are the network's
    # another class's factors leave the cars alone; a matrix of the wrong shape is refused
    other = np.ones((3, 3))
    other[0] = 2.0
    np.testing.assert_allclose(dec(out, size_scale=other).dims, raw.dims)
    with pytest.raises(ValueError, match=r"size_scale must be \(3, 3\)"):
        dec(out, size_scale=np.ones((2, 3)))


def test_size_scale_matrix_from_the_config_mapping():
    assert size_scale_matrix(None) is None
    m = size_scale_matrix({"Bus": [1.0, 1.1, 1.2]})
    np.testing.assert_allclose(m, [[1, 1, 1], [1, 1, 1], [1.0, 1.1, 1.2]])
    with pytest.raises(ValueError, match="unknown class 'Van'"):
        size_scale_matrix({"Van": [1, 1, 1]})
    for bad in ([1.0, 0.0, 1.0], [1.0, float("nan"), 1.0], [1.0, 1.0]):
        with pytest.raises(ValueError, match="three finite factors"):
            size_scale_matrix({"Car": bad})

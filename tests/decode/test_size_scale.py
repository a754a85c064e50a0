"""decode's ``size_scale`` (a camera's size calibration, ``eval.size_scale``): each class's sizes scaled about the
centre of the bottom face (``size_anchor='bottom'``) or re-placed from the 2D centroid at the calibrated height
(``'centroid'``), on exact head maps of scene A's camera (those of test_base_placement.py)."""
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
    scaled = dec(out, size_scale=factors, size_anchor="bottom")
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
    np.testing.assert_allclose(dec(out, size_scale=other, size_anchor="bottom").dims, raw.dims)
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


def test_centroid_anchor_recovers_the_boxes_of_a_network_whose_heights_are_short():
    """Exact centroids, every height 0.8 of the truth: eq. 6 at the calibrated height (factor 1 / 0.8) gives the true
    boxes back; the bottom anchor keeps the short-height placement, (dh / 2) y / (H - h / 2) farther along the ray."""
    out, dec, camera = _outputs(BOXES), _decode, CAMERA
    out["size"][:, 2] *= 0.8
    factors = np.ones((3, 3))
    factors[0, 2] = 1.0 / 0.8
    truth_centre = np.array([[*xy, dims[2] / 2] for xy, dims in BOXES])
    truth_dims = np.array([dims for _, dims in BOXES])
    # the decoder sorts by score: 0.9, 0.8, 0.7 in the order of BOXES
    fixed = dec(out, size_scale=factors, size_anchor="centroid")
    np.testing.assert_allclose(fixed.dims, truth_dims, rtol=1e-6)
    np.testing.assert_allclose(fixed.center3d, truth_centre, atol=1e-4)
    np.testing.assert_allclose(fixed.centroid2d, [camera.project(c[None])[0] for c in truth_centre], atol=1e-4)
    for (xy, dims), c in zip(BOXES, fixed.center3d):  # its 2D centroid is the network's (the truth's here)
        np.testing.assert_allclose(camera.project(c[None])[0], camera.project(np.array([[*xy, dims[2] / 2]]))[0],
                                   atol=1e-4)
    kept = dec(out, size_scale=factors, size_anchor="bottom")
    np.testing.assert_allclose(kept.dims, truth_dims, rtol=1e-6)
    centre = camera.center  # (x, y, H) m
    H, cam_xy = centre[2], centre[:2]
    for (xy, dims), c in zip(BOXES, kept.center3d):
        h = dims[2]
        ground = np.hypot(*(np.asarray(xy) - cam_xy))
        # the short box's centre at 0.4 h, on the ray through the true one at 0.5 h: (H - 0.4 h) / (H - 0.5 h) as far
        expected = ground * (H - 0.4 * h) / (H - 0.5 * h)
        assert np.hypot(*(c[:2] - cam_xy)) == pytest.approx(expected, rel=1e-5)
        assert c[2] == pytest.approx(h / 2, rel=1e-6)
    with pytest.raises(ValueError, match="size_anchor must be one of bottom, centroid"):
        dec(out, size_scale=factors, size_anchor="top")
    # without a calibration the anchor changes nothing
    np.testing.assert_allclose(dec(out, size_anchor="centroid").center3d, dec(out).center3d)

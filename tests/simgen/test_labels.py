"""Label helpers: the row-by-row pixel count equals the per-pixel rasterisation."""
import numpy as np
import pytest

from simgen.labels import pixel_count, rasterize, silhouette

SIZE = (320, 240)


def random_boxes(n: int, seed: int) -> np.ndarray:
    """``(n, 8, 2)`` projected vertices of random boxes: anywhere from fully inside to mostly outside the image."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform([-60, -60], [380, 300], size=(n, 1, 2))
    spread = rng.uniform(0.3, 90, size=(n, 1, 2))
    return centre + spread * rng.standard_normal((n, 8, 2))


@pytest.mark.parametrize("seed", range(4))
def test_pixel_count_equals_the_rasterised_pixels(seed):
    for vertices in random_boxes(100, seed):
        hull = silhouette(vertices)
        own, _ = rasterize(hull, SIZE)
        assert pixel_count(hull, SIZE) == own.sum()


def test_pixel_count_of_hand_worked_polygons():
    # the square [0.5, 3.5]^2 holds the pixel centres 1, 2, 3 on each axis
    square = np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5], [0.5, 3.5]])
    assert pixel_count(square, SIZE) == 9
    assert pixel_count(square[::-1], SIZE) == 9  # either orientation
    # the triangle (0, 0), (4, 0), (0, 4) with its edges included: x + y <= 4 over x, y >= 0
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    assert pixel_count(tri, SIZE) == 15
    # a polygon half outside the image: only the columns 0..2 of [-5, 2] count
    left = np.array([[-5.0, 10.0], [2.0, 10.0], [2.0, 12.0], [-5.0, 12.0]])
    assert pixel_count(left, SIZE) == 3 * 3
    # nothing inside the image
    assert pixel_count(square + 1000, SIZE) == 0


def test_veh_loc_2d_is_the_projected_box_centre():
    # the official veh_loc_2d: the 3D box centre (z = h / 2) projected, not the mean of the 8 projected vertices
    from types import SimpleNamespace

    from centerloc3d.geometry import CameraModel

    from simgen.labels import label_vehicles

    cam = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080))  # paper scene A
    vehicles = [SimpleNamespace(type="Truck", center=np.array([3.5, 22.0, 1.6]), dims=np.array([9.0, 2.5, 3.2]), yaw=0.05),
                SimpleNamespace(type="Car", center=np.array([-3.9, 60.2, 0.73]), dims=np.array([4.41, 1.79, 1.46]), yaw=3.1)]
    labels = label_vehicles(cam, vehicles, None)
    centres = np.array([v.center for v in vehicles])
    got = np.array([o.centroid2d for o in labels])
    np.testing.assert_allclose(got, cam.project(centres), atol=5e-5)  # the file's 4 decimals
    back = cam.backproject(got, np.array([v.dims[2] for v in vehicles]) / 2)
    np.testing.assert_allclose(back, centres, atol=1e-4)
    assert np.linalg.norm(labels[0].vertex2d.mean(0) - got[0]) > 2.0  # the vertex mean would be pixels off

"""Every augmentation keeps the projection matrix consistent with the labels."""
import numpy as np
import pytest

from centerloc3d.data import AugmentConfig, augment, hflip, sample_from_labels, to_input_size
from centerloc3d.data.transforms import letterbox_matrix, random_perspective_matrix, warp_sample
from centerloc3d.geometry import box_from_base_point, boxes_from_vertices, project_points
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration


def load(root, iid):
    import cv2

    layout = DatasetLayout(root)
    ann = read_annotation(layout.annotation(iid))
    image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
    cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
    return sample_from_labels(image, cam.P, ann.objects, iid)


def reprojection_error(s):
    return np.abs(project_points(s.P, s.vertex3d) - s.vertex2d).max()


@pytest.mark.parametrize("seed", range(8))
def test_random_chains_keep_labels_on_the_projection(tiny_dataset, seed):
    s = load(tiny_dataset, f"tiny_{seed % 6:06d}")
    assert len(s) > 0 and reprojection_error(s) < 1e-3
    cfg = AugmentConfig(flip=0.5, perspective=1.0, perspective_strength=0.08)
    out = to_input_size(augment(s, cfg, np.random.default_rng(seed)), (512, 512))
    assert out.image.shape == (512, 512, 3)
    assert reprojection_error(out) < 0.5  # the acceptance bound; in fact ~1e-9
    assert np.abs(project_points(out.P, out.center3d) - out.centroid2d).max() < 0.5
    # the pixel map A composes every step: labels of the original map onto the result
    from centerloc3d.data.transforms import apply_homography

    np.testing.assert_allclose(apply_homography(out.A, s.vertex2d), out.vertex2d, atol=1e-6)


def test_flip_swaps_perspective_keeps_order_and_mirrors_the_world(tiny_dataset):
    s = load(tiny_dataset, "tiny_000001")
    f = hflip(s)
    np.testing.assert_array_equal(f.perspective, -s.perspective)
    np.testing.assert_allclose(f.vertex2d[..., 0], s.size[0] - 1 - s.vertex2d[..., 0])
    np.testing.assert_allclose(f.vertex3d[..., 0], -s.vertex3d[..., 0])
    assert np.linalg.det(f.P[:, :3]) > 0  # still a proper camera
    # the official order holds in the flipped frame: the box rebuilt from its base point is the label
    yaw = boxes_from_vertices(f.vertex3d)[:, 6]
    rebuilt = box_from_base_point(f.P, f.base_point, f.dims, f.perspective, yaw)
    np.testing.assert_allclose(rebuilt, f.vertex3d, atol=2e-4)  # labels keep 1e-4 px
    # and the image content moved with it: flipping twice is the identity
    ff = hflip(f)
    np.testing.assert_array_equal(ff.image, s.image)
    np.testing.assert_allclose(ff.P, s.P, atol=1e-9)


def test_letterbox_keeps_aspect_and_pads_evenly():
    A = letterbox_matrix((1920, 1080), (512, 512))
    s = 512 / 1920
    corners = np.array([[-0.5, -0.5, 1], [1919.5, 1079.5, 1]]) @ A.T
    np.testing.assert_allclose(corners[:, :2], [[-0.5, 112 - 0.5], [511.5, 112 + 1080 * s - 0.5]])


def test_perspective_warp_moves_image_content_like_the_labels():
    rng = np.random.default_rng(0)
    image = np.zeros((200, 300, 3), np.uint8)
    image[95:106, 145:156] = 255  # a white square around (150, 100)
    from centerloc3d.data.sample import Sample

    s = Sample(image, np.eye(3, 4), np.eye(3), np.zeros(1, int), np.full((1, 8, 2), [150.0, 100.0]),
               np.array([[150.0, 100.0]]), np.ones((1, 3)), np.ones(1), None, None)
    A = random_perspective_matrix((300, 200), 0.1, rng)
    w = warp_sample(s, A, (300, 200))
    ys, xs = np.nonzero(w.image[..., 0] > 127)
    np.testing.assert_allclose([xs.mean(), ys.mean()], w.centroid2d[0], atol=0.6)


def test_color_jitter_changes_colours_only(tiny_dataset):
    s = load(tiny_dataset, "tiny_000002")
    out = augment(s, AugmentConfig(color_jitter=0.4, hue=10, flip=0.0, perspective=0.0), np.random.default_rng(3))
    assert not np.array_equal(out.image, s.image)
    np.testing.assert_array_equal(out.P, s.P)
    np.testing.assert_array_equal(out.vertex2d, s.vertex2d)


def test_crop_keeps_the_pixels_and_labels_of_the_part_it_keeps():
    """A crop of rows 48-224 of a 384x224 image resized to 384x160: the kept part's edges land on the input's
    edges, a bright square moves like its label, and cutting nothing is the plain resize."""
    from centerloc3d.data.sample import Sample
    from centerloc3d.data.transforms import apply_homography, crop_box, input_matrix, resize_matrix

    A = input_matrix((384, 224), (384, 160), "resize", crop=(0.0, 48 / 224, 1.0, 1.0))
    edges = apply_homography(A, np.array([[-0.5, 47.5], [383.5, 223.5]]))  # pixel edges of the kept part
    np.testing.assert_allclose(edges, [[-0.5, -0.5], [383.5, 159.5]], atol=1e-9)
    np.testing.assert_allclose(input_matrix((384, 224), (384, 160), "resize", crop=(0, 0, 1, 1)),
                               resize_matrix((384, 224), (384, 160)))
    assert crop_box((1920, 1080), (0.25, 0.5, 0.75, 1.0)) == (480.0, 540.0, 1440.0, 1080.0)
    image = np.zeros((224, 384, 3), np.uint8)
    image[150:161, 195:206] = 255  # a white square centred on (200, 155)
    s = Sample(image, np.eye(3, 4), np.eye(3), np.zeros(1, int), np.full((1, 8, 2), [200.0, 155.0]),
               np.array([[200.0, 155.0]]), np.ones((1, 3)), np.ones(1), None, None)
    out = to_input_size(s, (384, 160), "resize", crop=(0.0, 48 / 224, 1.0, 1.0))
    assert out.image.shape == (160, 384, 3)
    np.testing.assert_allclose(out.centroid2d[0], [200.0, (155.0 + 0.5 - 48) * 160 / 176 - 0.5], atol=1e-9)
    ys, xs = np.nonzero(out.image[..., 0] > 127)
    np.testing.assert_allclose([xs.mean(), ys.mean()], out.centroid2d[0], atol=0.6)
    np.testing.assert_allclose(out.A, A)
    for bad in ((0.0, 0.5, 1.0, 0.5), (-0.1, 0.0, 1.0, 1.0), (0.0, 0.0, 1.2, 1.0)):
        with pytest.raises(ValueError, match="crop"):
            to_input_size(s, (384, 160), "resize", crop=bad)


def test_zoom_window_by_hand_and_the_dataset_zoom_keeps_labels_on_the_projection(tiny_dataset):
    """augment.zoom: the window is 1 / scale of the crop, at the rng's two uniform draws inside it; a zoomed sample's
    labels project through its P, its pixel map is the window's, and zoom 0 draws nothing (the same samples)."""
    from centerloc3d.data.augment import zoom_window
    from centerloc3d.data.dataset import SVLD3DDataset, Source
    from centerloc3d.data.transforms import apply_homography, input_matrix

    u = np.random.default_rng(7).random(2)
    window = zoom_window((0.0, 0.2, 1.0, 1.0), 2.0, np.random.default_rng(7))
    np.testing.assert_allclose(window, [0.5 * u[0], 0.2 + 0.4 * u[1], 0.5 * u[0] + 0.5, 0.2 + 0.4 * u[1] + 0.4])
    assert zoom_window((0.1, 0.1, 0.9, 0.5), 1.0, np.random.default_rng(0)) == (0.1, 0.1, 0.9, 0.5)

    crop = (0.0, 0.25, 1.0, 1.0)
    make = lambda **zoom: SVLD3DDataset([Source(str(tiny_dataset), split=None)], input_size=(384, 160), resize="resize",
                                       crop=crop, augment=AugmentConfig(flip=0.0, perspective=0.0, **zoom))
    zoomed, plain, off = make(zoom=1.0, zoom_scale=1.5), make(), make(zoom=0.0, zoom_scale=3.0)
    for i in range(3):
        s = zoomed.load_sample(i)
        out = zoomed.prepare(s, i)
        # the window the dataset drew: the same stream (seed, epoch, index), after the colour jitter's draws
        rng = np.random.default_rng(np.random.SeedSequence([zoomed.seed, zoomed.epoch, i]))
        augment(s, zoomed.augment_cfg, rng)
        assert rng.random() < 1.0
        expected = input_matrix(s.size, (384, 160), "resize", zoom_window(crop, 1.5, rng))
        np.testing.assert_allclose(out.A, expected, atol=1e-9)
        assert expected[0, 0] == pytest.approx(1.5 * 384 / s.size[0])  # 1.5x the plain crop's scale
        if len(out):
            assert reprojection_error(out) < 1e-3  # the files' rounding (1e-4 px), scaled 1.5x
            np.testing.assert_allclose(apply_homography(out.A, s.vertex2d), out.vertex2d, atol=1e-6)
        a, b = plain.prepare(plain.load_sample(i), i), off.prepare(off.load_sample(i), i)
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_allclose(a.A, b.A)
    for bad, field in (({"zoom": 1.5}, "zoom"), ({"zoom_scale": 0.5}, "zoom_scale")):
        with pytest.raises(ValueError, match=f"augment.{field} must be"):
            AugmentConfig(**bad)

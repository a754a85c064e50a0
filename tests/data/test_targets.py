"""Training targets: Gaussian radius, splats, and the encode -> read back round trip."""
import math

import numpy as np
import pytest

from centerloc3d.data import encode_targets, gaussian_radius, sample_from_labels, to_input_size
from centerloc3d.data.targets import STRIDE, draw_gaussian
from centerloc3d.geometry import backproject_points


def iou_shifted(h, w, r, case):
    """IoU of CornerNet's three cases at corner displacement r (independent formulas)."""
    if case == 1:  # one corner inside, one outside: same size box shifted by r in x and y
        inter = max(h - r, 0) * max(w - r, 0)
        return inter / (2 * h * w - inter)
    if case == 2:  # both corners inside: box shrunk by r on every side
        return max(h - 2 * r, 0) * max(w - 2 * r, 0) / (h * w)
    return h * w / ((h + 2 * r) * (w + 2 * r))  # both outside: grown by r


@pytest.mark.parametrize("h,w", [(10, 10), (4, 30), (50, 12), (2.5, 3.5)])
def test_gaussian_radius_is_the_largest_safe_displacement(h, w):
    r = gaussian_radius(h, w, 0.7)
    ious = [iou_shifted(h, w, r, c) for c in (1, 2, 3)]
    assert min(ious) == pytest.approx(0.7, abs=1e-9)  # one case is exactly at the bound
    assert all(iou >= 0.7 - 1e-9 for iou in ious)
    assert min(iou_shifted(h, w, r * 1.01, c) for c in (1, 2, 3)) < 0.7


def test_draw_gaussian_peak_and_clipping():
    hm = np.zeros((10, 12), np.float32)
    draw_gaussian(hm, (0, 9), 3)  # a corner: clipped
    assert hm[9, 0] == 1.0 and hm.max() == 1.0
    sigma = 7 / 6
    assert hm[9, 1] == pytest.approx(math.exp(-1 / (2 * sigma ** 2)), rel=1e-6)
    draw_gaussian(hm, (5, 5), 0)
    assert hm[5, 5] == 1.0 and hm[5, 6] < 0.5


def test_targets_read_back_to_the_labels(tiny_dataset):
    import cv2

    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(tiny_dataset)
    checked = 0
    for iid in layout.annotation_ids():
        ann = read_annotation(layout.annotation(iid))
        image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
        cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
        s = to_input_size(sample_from_labels(image, cam.P, ann.objects, iid), (512, 512))
        t = encode_targets(s, max_objects=64)
        n = int(t["mask"].sum())
        h, w = t["heatmap"].shape[1:]
        ind = t["ind"][:n]
        cells = np.stack([ind % w, ind // w], -1)
        # peaks of the heatmap are exactly the object cells
        assert np.all(t["heatmap"][t["cls"][:n], cells[:, 1], cells[:, 0]] == 1.0)
        centroid = (cells + t["offset"][:n]) * STRIDE
        verts = t["vertex"][:n].reshape(n, 8, 2) * np.array(s.size)
        # match objects kept by their centroid (all are inside the map here)
        assert n == len(s)
        np.testing.assert_allclose(verts, s.vertex2d, atol=0.5)
        xyz = backproject_points(s.P, centroid[:, None, :], (t["size"][:n, 2] / 2)[:, None])[:, 0]
        np.testing.assert_allclose(xyz, s.center3d, atol=0.01)  # 1 cm
        np.testing.assert_allclose(t["base_point"][:n], s.vertex2d[:, 1], atol=1e-3)
        checked += n
    assert checked > 20


def test_objects_beyond_the_map_or_the_limit_are_left_out(tiny_dataset):
    import cv2

    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(tiny_dataset)
    ann = read_annotation(layout.annotation("tiny_000000"))
    image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
    cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
    s = to_input_size(sample_from_labels(image, cam.P, ann.objects), (512, 512))
    assert encode_targets(s, max_objects=2)["mask"].sum() == 2
    s.centroid2d[0] = (-50.0, 10.0)
    assert encode_targets(s)["mask"].sum() == len(s) - 1


def test_input_size_must_divide_by_the_stride(tiny_dataset):
    from centerloc3d.data.sample import Sample

    s = Sample(np.zeros((10, 10, 3), np.uint8), np.eye(3, 4), np.eye(3), np.zeros(0, int), np.zeros((0, 8, 2)),
               np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0), None, None)
    with pytest.raises(ValueError, match="divisible"):
        encode_targets(s)


def test_encode_then_decode_recovers_every_object(tiny_dataset):
    """Targets scattered into output maps and decoded as predictions give back the labels (original pixels)."""
    import cv2
    import torch

    from centerloc3d.decode import decode
    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(tiny_dataset)
    for iid in layout.annotation_ids()[:3]:
        ann = read_annotation(layout.annotation(iid))
        image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
        cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
        original = sample_from_labels(image, cam.P, ann.objects, iid)
        s = to_input_size(original, (512, 288), "letterbox")
        t = encode_targets(s, max_objects=64)
        n = int(t["mask"].sum())
        h, w = t["heatmap"].shape[1:]
        maps = {"heatmap": torch.from_numpy(t["heatmap"])[None]}
        for key, ch in (("offset", 2), ("vertex", 16), ("size", 3)):
            m = torch.zeros(1, ch, h * w)
            m[0, :, torch.from_numpy(t["ind"][:n])] = torch.from_numpy(t[key][:n]).T
            maps[key] = m.reshape(1, ch, h, w)
        det = decode(maps, torch.from_numpy(s.P)[None], torch.from_numpy(s.A)[None], K=100, score_threshold=0.99)[0]
        assert len(det) == n == len(original)
        # match decoded objects to labels by their centroid cell
        order = [int(np.argmin(np.linalg.norm(original.center3d - c, axis=1))) for c in det.center3d]
        assert sorted(order) == list(range(n))
        np.testing.assert_allclose(det.vertex2d, original.vertex2d[order], atol=0.5)   # original image pixels
        np.testing.assert_allclose(det.center3d, original.center3d[order], atol=0.01)  # 1 cm
        np.testing.assert_allclose(det.dims, original.dims[order], atol=1e-5)
        np.testing.assert_array_equal(det.cls, original.cls[order])


def test_encoded_base_targets_decode_back_to_the_labels(tiny_dataset):
    """Targets of generated frames scattered into maps and decoded with placement 'base' give the label boxes."""
    import cv2
    import torch

    from centerloc3d.decode import decode
    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(tiny_dataset)
    checked = 0
    for iid in layout.annotation_ids()[:3]:
        ann = read_annotation(layout.annotation(iid))
        image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
        cam = read_calibration(layout.resolve_calibration(ann), ann.size[:2])
        s = to_input_size(sample_from_labels(image, cam.P, ann.objects, iid), (512, 288), "letterbox")
        t = encode_targets(s, max_objects=64)
        n = int(t["mask"].sum())
        h, w = t["heatmap"].shape[1:]
        # the base target by itself: centroid + base, back-projected onto the road, is the box's foot
        centroid = (np.stack([t["ind"][:n] % w, t["ind"][:n] // w], -1) + t["offset"][:n]) * STRIDE
        foot = backproject_points(s.P, (centroid + t["base"][:n] * STRIDE)[:, None], 0.0)[:, 0]
        order = [int(np.argmin(np.linalg.norm(s.center3d[:, :2] - f[:2], axis=1))) for f in foot]
        np.testing.assert_allclose(foot[:, :2], s.center3d[order, :2], atol=0.02)
        maps = {"heatmap": torch.from_numpy(t["heatmap"])[None]}
        for key, ch in (("offset", 2), ("vertex", 16), ("size", 3), ("base", 2)):
            m = torch.zeros(1, ch, h * w)
            m[0, :, torch.from_numpy(t["ind"][:n])] = torch.from_numpy(t[key][:n]).T
            maps[key] = m.reshape(1, ch, h, w)
        det = decode(maps, torch.from_numpy(s.P)[None], torch.from_numpy(s.A)[None], K=100, score_threshold=0.99,
                     placement="base")[0]
        assert len(det) == n
        match = [int(np.argmin(np.linalg.norm(s.center3d - c, axis=1))) for c in det.center3d]
        np.testing.assert_allclose(det.center3d, s.center3d[match], atol=0.02)  # 2 cm (float32 targets)
        checked += n
    assert checked > 10


def most_hidden_frame(root):
    """``(image id, annotation, RGB image, camera P)`` of the frame whose most hidden vehicle has the lowest
    ``visibility``."""
    import cv2

    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(root)
    anns = {iid: read_annotation(layout.annotation(iid)) for iid in layout.annotation_ids()}
    iid = min(anns, key=lambda i: min((float(o.extra["visibility"]) for o in anns[i].objects), default=1.0))
    ann = anns[iid]
    image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
    return iid, ann, image, read_calibration(layout.resolve_calibration(ann), ann.size[:2]).P


def test_visibility_reaches_the_targets(tiny_dataset):
    """The generator's visibility tags: read into the sample, kept by a flip and by ``select``, one per object in
    the targets (1 for labels without the tag); a bad tag is refused naming the field."""
    import dataclasses

    from centerloc3d.data.augment import hflip

    iid, ann, image, P = most_hidden_frame(tiny_dataset)
    tags = np.array([float(o.extra["visibility"]) for o in ann.objects])
    assert len(tags) >= 2 and tags.min() < 0.9  # a vehicle is partly hidden in this frame
    s = sample_from_labels(image, P, ann.objects, iid)
    np.testing.assert_array_equal(s.visibility, tags)
    np.testing.assert_array_equal(hflip(s).visibility, tags)
    keep = np.arange(len(tags)) % 2 == 0
    np.testing.assert_array_equal(s.select(keep).visibility, tags[keep])
    s = to_input_size(s, (512, 512))
    t = encode_targets(s, max_objects=64)
    n = int(t["mask"].sum())
    assert n == len(tags)  # every object inside: the targets keep the label order
    np.testing.assert_allclose(t["visibility"][:n], tags, rtol=1e-6)
    assert np.all(t["visibility"][n:] == 1.0)
    bare = [dataclasses.replace(o, extra={}) for o in ann.objects]
    assert sample_from_labels(image, P, bare, iid).visibility is None
    assert np.all(encode_targets(to_input_size(sample_from_labels(image, P, bare, iid), (512, 512)))["visibility"] == 1.0)
    bad = [dataclasses.replace(o, extra={"visibility": "1.7"}) for o in ann.objects]
    with pytest.raises(ValueError, match=f"{iid}.*'visibility'"):
        sample_from_labels(image, P, bad, iid)


def test_a_generated_batch_feeds_the_occlusion_weight(tiny_dataset):
    """The dataset's own tensors (``to_tensors`` + ``collate`` of a generated frame) carry the visibility the
    loss reads: with ``occlusion_weight`` the heatmap term is the focal loss with the peaks of the hidden
    vehicles weighted 1 + g (1 - v), built here by hand from the labels."""
    import torch

    from centerloc3d.data.dataset import collate, to_tensors
    from centerloc3d.losses import CenterLoc3DLoss, focal_loss

    iid, ann, image, P = most_hidden_frame(tiny_dataset)
    s = to_input_size(sample_from_labels(image, P, ann.objects, iid), (512, 512))
    _, t, _ = collate([to_tensors(s, 3, 64)])
    h = w = 512 // STRIDE
    g = torch.Generator().manual_seed(0)
    out = {"heatmap": torch.rand(1, 3, h, w, generator=g).clamp(0.01, 0.99), "offset": torch.rand(1, 2, h, w, generator=g),
           "vertex": torch.rand(1, 16, h, w, generator=g), "size": torch.rand(1, 3, h, w, generator=g) + 1.0}
    weights = torch.ones(1, 3, h, w)
    for k in range(len(ann.objects)):
        y, x = divmod(int(t["ind"][0, k]), w)
        v = float(ann.objects[k].extra["visibility"])
        c = int(t["cls"][0, k])
        weights[0, c, y, x] = max(float(weights[0, c, y, x]), 1 + 3.0 * (1 - v))  # two in one cell: the larger
    expected = focal_loss(out["heatmap"], t["heatmap"], peak_weights=weights)
    got = CenterLoc3DLoss(occlusion_weight=3.0)(out, t)[1]["heatmap"]
    assert got.item() == pytest.approx(expected.item(), rel=1e-5)
    assert got > CenterLoc3DLoss()(out, t)[1]["heatmap"]

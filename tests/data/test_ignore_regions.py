"""Ignore regions (``Annotation.ignore`` -> ``Sample.ignore2d`` -> ``targets["ignore"]`` -> the focal loss): the cells
they cover through the input maps, by hand, and the loss counting no negative there."""
import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
import torch

from centerloc3d.data import encode_targets, sample_from_labels, to_input_size
from centerloc3d.data.augment import hflip
from centerloc3d.data.targets import STRIDE
from centerloc3d.losses import CenterLoc3DLoss, focal_loss


def _frame(root):
    import cv2

    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

    layout = DatasetLayout(root)
    iid = layout.annotation_ids()[0]
    ann = read_annotation(layout.annotation(iid))
    image = cv2.cvtColor(cv2.imread(str(layout.resolve_image(ann))), cv2.COLOR_BGR2RGB)
    return iid, ann, image, read_calibration(layout.resolve_calibration(ann), ann.size[:2]).P


def _cells(x0, y0, x1, y1, w, h):
    """The expected mask: cells floor(x0 / 4) .. ceil(x1 / 4) - 1 (input px), clipped."""
    out = np.zeros((h, w), dtype=np.float32)
    out[max(math.floor(y0 / STRIDE), 0):min(math.ceil(y1 / STRIDE), h),
        max(math.floor(x0 / STRIDE), 0):min(math.ceil(x1 / STRIDE), w)] = 1.0
    return out


def test_a_region_marks_the_cells_it_covers_after_a_crop_a_resize_and_a_flip(tiny_dataset):
    iid, ann, image, P = _frame(tiny_dataset)
    W0, H0 = image.shape[1], image.shape[0]
    rect = (0.30 * W0, 0.40 * H0, 0.45 * W0, 0.52 * H0)  # original pixels
    s = sample_from_labels(image, P, ann.objects, iid, ignore2d=np.array([rect]))
    assert encode_targets(to_input_size(sample_from_labels(image, P, ann.objects, iid), (256, 128)))["ignore"].sum() == 0

    # crop rows from 0.25 H0 down, resize to 256 x 128 (pixel centres: u' + 0.5 = s (u - crop + 0.5))
    t = encode_targets(to_input_size(s, (256, 128), "resize", crop=(0.0, 0.25, 1.0, 1.0)))
    sx, sy = 256 / W0, 128 / (0.75 * H0)
    X = lambda u: sx * (u + 0.5) - 0.5  # noqa: E731
    Y = lambda v: sy * (v - 0.25 * H0 + 0.5) - 0.5  # noqa: E731
    expected = _cells(X(rect[0]), Y(rect[1]), X(rect[2]), Y(rect[3]), 64, 32)
    np.testing.assert_array_equal(t["ignore"], expected)
    assert t["ignore"].shape == (32, 64) and 0 < expected.sum() < expected.size

    # a flip first: the region mirrored, u -> W0 - 1 - u
    t = encode_targets(to_input_size(hflip(s), (256, 128), "resize", crop=(0.0, 0.25, 1.0, 1.0)))
    expected = _cells(X(W0 - 1 - rect[2]), Y(rect[1]), X(W0 - 1 - rect[0]), Y(rect[3]), 64, 32)
    np.testing.assert_array_equal(t["ignore"], expected)

    # a region half outside the crop is clipped to the map; one wholly above it marks nothing
    s = replace(s, ignore2d=np.array([[-50.0, 0.9 * H0, 0.1 * W0, 1.2 * H0], [0.0, 0.0, 0.5 * W0, 0.2 * H0]]))
    t = encode_targets(to_input_size(s, (256, 128), "resize", crop=(0.0, 0.25, 1.0, 1.0)))
    np.testing.assert_array_equal(t["ignore"], _cells(X(-50.0), Y(0.9 * H0), X(0.1 * W0), 1e9, 64, 32))


def test_the_focal_loss_counts_no_negative_in_an_ignored_cell():
    p = torch.tensor([[[[0.9, 0.4], [0.3, 0.2]]]])          # (1, 1, 2, 2)
    gt = torch.tensor([[[[1.0, 0.5], [0.0, 0.0]]]])
    ignore = torch.tensor([[[0.0, 1.0], [0.0, 0.0]]])       # (1, 2, 2): the cell of p = 0.4
    neg = lambda p, y: -((1 - y) ** 4) * p ** 2 * math.log(1 - p)  # noqa: E731
    pos = -((1 - 0.9) ** 2) * math.log(0.9)
    assert focal_loss(p, gt).item() == pytest.approx(pos + neg(0.4, 0.5) + neg(0.3, 0) + neg(0.2, 0), rel=1e-6)
    assert focal_loss(p, gt, ignore=ignore).item() == pytest.approx(pos + neg(0.3, 0) + neg(0.2, 0), rel=1e-6)
    # a positive inside an ignore region still counts (and still normalises)
    assert focal_loss(p, gt, ignore=torch.ones(1, 2, 2)).item() == pytest.approx(pos, rel=1e-6)
    x = p.clone().requires_grad_(True)
    focal_loss(x, gt, ignore=ignore).backward()
    assert x.grad[0, 0, 0, 1] == 0 and x.grad[0, 0, 1, 0] != 0
    with pytest.raises(ValueError, match="ignore must have shape"):
        focal_loss(p, gt, ignore=torch.zeros(1, 1, 2, 2))


def test_an_annotations_regions_reach_the_loss_through_the_dataset(tiny_dataset, tmp_path):
    """Written into a frame's XML, the regions come out of SVLD3DDataset as ``targets["ignore"]``, and the criterion's
    heatmap term is the focal loss with those cells' negatives left out."""
    from centerloc3d.data.dataset import Source, SVLD3DDataset, collate
    from centerloc3d.io.svld3d import DatasetLayout, read_annotation, write_annotation

    root = tmp_path / "root"
    shutil.copytree(tiny_dataset, root)
    layout = DatasetLayout(root)
    iid = layout.annotation_ids()[0]
    ann = read_annotation(layout.annotation(iid))
    W0, H0 = ann.size[:2]
    rect = (0.6 * W0, 0.5 * H0, 0.8 * W0, 0.7 * H0)
    write_annotation(replace(ann, ignore=np.array([rect])), layout.annotation(iid))
    ds = SVLD3DDataset([Source(str(root))], input_size=(256, 128), resize="resize")
    k = [e.image_id for e in ds.entries].index(iid)
    _, t, _ = collate([ds[k]])
    X = lambda u: 256 / W0 * (u + 0.5) - 0.5  # noqa: E731
    Y = lambda v: 128 / H0 * (v + 0.5) - 0.5  # noqa: E731
    expected = _cells(X(rect[0]), Y(rect[1]), X(rect[2]), Y(rect[3]), 64, 32)
    np.testing.assert_array_equal(t["ignore"][0].numpy(), expected)
    other = collate([ds[(k + 1) % len(ds)]])[1]
    assert other["ignore"].sum() == 0  # frames without regions: an all-zero map

    g = torch.Generator().manual_seed(0)
    out = {"heatmap": torch.rand(1, 3, 32, 64, generator=g).clamp(0.01, 0.99), "offset": torch.rand(1, 2, 32, 64, generator=g),
           "vertex": torch.rand(1, 16, 32, 64, generator=g), "size": torch.rand(1, 3, 32, 64, generator=g) + 1.0}
    got = CenterLoc3DLoss()(out, t)[1]["heatmap"]
    assert got.item() == pytest.approx(focal_loss(out["heatmap"], t["heatmap"], ignore=t["ignore"]).item(), rel=1e-6)
    assert got < focal_loss(out["heatmap"], t["heatmap"]).item()
    # a frame without regions: every term of the loss bit for bit the loss of targets without the key (as before it)
    with_key = CenterLoc3DLoss()(out, other)[1]
    without = CenterLoc3DLoss()(out, {k: v for k, v in other.items() if k != "ignore"})[1]
    assert all(torch.equal(with_key[k], without[k]) for k in without)

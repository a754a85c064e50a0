"""Focal loss: a hand-computed case, an independent NumPy reference, no positives."""
import math

import numpy as np
import pytest
import torch

from centerloc3d.losses import focal_loss


def reference_focal(pred, gt, alpha=2.0, beta=4.0):
    pred, gt = np.asarray(pred, np.float64).ravel(), np.asarray(gt, np.float64).ravel()
    total, npos = 0.0, 0
    for p, y in zip(pred, gt):
        if y == 1.0:
            total -= (1 - p) ** alpha * math.log(p)
            npos += 1
        else:
            total -= (1 - y) ** beta * p ** alpha * math.log(1 - p)
    return total / max(npos, 1)


def test_hand_computed_2x2():
    pred = torch.tensor([[[[0.9, 0.2], [0.1, 0.3]]]], dtype=torch.float64)
    gt = torch.tensor([[[[1.0, 0.5], [0.0, 0.8]]]], dtype=torch.float64)
    expected = -(0.1 ** 2 * math.log(0.9) + 0.5 ** 4 * 0.2 ** 2 * math.log(0.8)
                 + 1.0 * 0.1 ** 2 * math.log(0.9) + 0.2 ** 4 * 0.3 ** 2 * math.log(0.7))
    assert focal_loss(pred, gt).item() == pytest.approx(expected, rel=1e-12)


def test_matches_numpy_reference():
    g = torch.Generator().manual_seed(0)
    pred = torch.rand(2, 3, 6, 5, generator=g, dtype=torch.float64) * 0.98 + 0.01
    gt = torch.rand(2, 3, 6, 5, generator=g, dtype=torch.float64) * 0.9
    gt[0, 1, 2, 3] = gt[1, 0, 0, 0] = gt[1, 2, 5, 4] = 1.0
    for alpha, beta in ((2, 4), (1.5, 3)):
        ours = focal_loss(pred, gt, alpha=alpha, beta=beta).item()
        assert ours == pytest.approx(reference_focal(pred.numpy(), gt.numpy(), alpha, beta), rel=1e-10)


def test_no_positive_is_finite_negative_part():
    pred = torch.full((1, 3, 4, 4), 0.3, requires_grad=True)
    gt = torch.zeros(1, 3, 4, 4)
    loss = focal_loss(pred, gt)
    assert torch.isfinite(loss) and loss.item() == pytest.approx(-48 * 0.09 * math.log(0.7), rel=1e-5)
    loss.backward()
    assert torch.isfinite(pred.grad).all()


def test_extreme_probabilities_are_finite():
    pred = torch.tensor([[[[0.0, 1.0]]]], requires_grad=True)
    gt = torch.tensor([[[[1.0, 0.0]]]])
    loss = focal_loss(pred, gt)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(pred.grad).all()


def test_shape_mismatch_raises():
    with pytest.raises(ValueError, match=r"\(1, 3, 4, 4\)"):
        focal_loss(torch.rand(1, 3, 4, 4), torch.rand(1, 2, 4, 4))


def test_class_weights_scale_the_peaks_of_their_class_only():
    """Weights (1, 3): the loss is the reference's negative part plus 1x class 0's and 3x class 1's peak terms."""
    g = torch.Generator().manual_seed(1)
    pred = torch.rand(1, 2, 4, 4, generator=g, dtype=torch.float64) * 0.98 + 0.01
    gt = torch.rand(1, 2, 4, 4, generator=g, dtype=torch.float64) * 0.9
    gt[0, 0, 1, 1] = gt[0, 1, 2, 3] = 1.0
    p0, p1 = pred[0, 0, 1, 1].item(), pred[0, 1, 2, 3].item()
    peak = lambda p: -(1 - p) ** 2 * math.log(p)
    plain = reference_focal(pred.numpy(), gt.numpy())
    expected = plain + (3.0 - 1.0) * peak(p1) / 2  # two peaks normalise the sum
    assert focal_loss(pred, gt, class_weights=[1.0, 3.0]).item() == pytest.approx(expected, rel=1e-12)
    assert focal_loss(pred, gt, class_weights=[1.0, 1.0]).item() == pytest.approx(plain, rel=1e-12)
    assert p0 > 0  # both peaks really exist
    with pytest.raises(ValueError, match="one weight per class"):
        focal_loss(pred, gt, class_weights=[1.0, 2.0, 3.0])


def test_peak_weights_scale_single_peaks():
    """A weight map 2.5 at one of two peaks of one class: the loss gains 1.5x that peak's term alone; the map is
    read at the peaks only (a weight on a negative cell changes nothing)."""
    g = torch.Generator().manual_seed(2)
    pred = torch.rand(1, 2, 4, 4, generator=g, dtype=torch.float64) * 0.98 + 0.01
    gt = torch.rand(1, 2, 4, 4, generator=g, dtype=torch.float64) * 0.9
    gt[0, 0, 1, 1] = gt[0, 0, 3, 2] = 1.0
    peak = lambda p: -(1 - p) ** 2 * math.log(p)
    weights = torch.ones_like(pred)
    weights[0, 0, 3, 2] = 2.5
    weights[0, 1, 0, 0] = 7.0  # not a peak
    expected = reference_focal(pred.numpy(), gt.numpy()) + 1.5 * peak(pred[0, 0, 3, 2].item()) / 2
    assert focal_loss(pred, gt, peak_weights=weights).item() == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="peak_weights"):
        focal_loss(pred, gt, peak_weights=torch.ones(1, 2, 4))

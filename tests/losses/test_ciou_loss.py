"""CIoU loss: hand values, an independent NumPy formula, gradients."""
import math

import numpy as np
import pytest
import torch

from centerloc3d.losses import ciou_loss, vertices_to_rect


def reference_ciou(bp, bg, alpha=None):
    """Textbook CIoU loss of two (x1, y1, x2, y2) boxes; ``alpha`` fixed when given."""
    (a1, b1, a2, b2), (c1, d1, c2, d2) = bp, bg
    wp, hp, wg, hg = a2 - a1, b2 - b1, c2 - c1, d2 - d1
    inter = max(0.0, min(a2, c2) - max(a1, c1)) * max(0.0, min(b2, d2) - max(b1, d1))
    iou = inter / (wp * hp + wg * hg - inter)
    diag2 = (max(a2, c2) - min(a1, c1)) ** 2 + (max(b2, d2) - min(b1, d1)) ** 2
    rho2 = ((a1 + a2) / 2 - (c1 + c2) / 2) ** 2 + ((b1 + b2) / 2 - (d1 + d2) / 2) ** 2
    v = 4 / math.pi ** 2 * (math.atan(wg / hg) - math.atan(wp / hp)) ** 2
    if alpha is None:
        alpha = v / (1 - iou + v) if v > 0 else 0.0
    return 1 - iou + rho2 / diag2 + alpha * v, alpha


def random_boxes(n, seed):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 50, (n, 2))
    wh = rng.uniform(5, 30, (n, 2))
    return np.concatenate([xy, xy + wh], 1)


def t(x):
    return torch.tensor(np.asarray(x, dtype=np.float64))


def test_identical_boxes_zero():
    b = t([[0, 0, 10, 5], [3, 4, 30, 40]])
    assert torch.allclose(ciou_loss(b, b), torch.zeros(2, dtype=torch.float64), atol=1e-6)


def test_disjoint_and_containment_hand_values():
    pred = t([[0, 0, 1, 1], [0, 0, 4, 4], [0, 0, 2, 1]])
    gt = t([[2, 0, 3, 1], [1, 1, 3, 3], [0, 0, 1, 1]])
    v = 4 / math.pi ** 2 * (math.atan(1.0) - math.atan(2.0)) ** 2
    expected = [1 + 4 / 10, 1 - 0.25, 1 - 0.5 + 0.25 / 5 + v / (0.5 + v) * v]
    np.testing.assert_allclose(ciou_loss(pred, gt).numpy(), expected, atol=1e-6)


def test_matches_numpy_reference():
    bp, bg = random_boxes(64, 1), random_boxes(64, 2)
    bg[:8] = bp[:8] + 2.0  # some overlapping pairs
    ours = ciou_loss(t(bp), t(bg)).numpy()
    ref = [reference_ciou(p, g)[0] for p, g in zip(bp, bg)]
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-7)


def test_gradcheck_full_formula():
    bp = t(random_boxes(6, 3)).requires_grad_(True)
    bg = t(random_boxes(6, 3) + [3, -2, 5, 1])
    assert torch.autograd.gradcheck(lambda p: ciou_loss(p, bg, detach_alpha=False), (bp,))


def test_gradcheck_alpha_constant_on_equal_aspect():
    # with equal aspect ratios v = 0: alpha v is second order, so the constant-alpha gradient is the full one
    bp = t([[0, 0, 10, 5], [2, 3, 12, 8]]).requires_grad_(True)
    bg = t([[4, 1, 24, 11], [0, 0, 4, 2]])
    assert torch.autograd.gradcheck(lambda p: ciou_loss(p, bg), (bp,))


def test_gradient_with_constant_alpha_matches_finite_differences_of_reference():
    bp, bg = random_boxes(4, 5), random_boxes(4, 5) + [4.0, 2.0, 1.0, 9.0]
    x = t(bp).requires_grad_(True)
    ciou_loss(x, t(bg)).sum().backward()
    h = 1e-6
    for i in range(4):
        alpha = reference_ciou(bp[i], bg[i])[1]
        for j in range(4):
            up, dn = bp[i].copy(), bp[i].copy()
            up[j] += h
            dn[j] -= h
            fd = (reference_ciou(up, bg[i], alpha)[0] - reference_ciou(dn, bg[i], alpha)[0]) / (2 * h)
            assert x.grad[i, j].item() == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_degenerate_boxes_finite():
    pred = t([[1, 1, 1, 1], [0, 0, 0, 5]]).requires_grad_(True)
    gt = t([[1, 1, 1, 1], [0, 0, 3, 0]])
    loss = ciou_loss(pred, gt)
    loss.sum().backward()
    assert torch.isfinite(loss).all() and torch.isfinite(pred.grad).all()


def test_vertices_to_rect_and_gradient():
    v = torch.tensor([[[3.0, 4.0], [1.0, 7.0], [5.0, 2.0], [2.0, 2.5], [4.0, 6.0], [2.0, 3.0], [3.0, 3.0], [4.5, 5.0]]],
                     requires_grad=True)
    rect = vertices_to_rect(v)
    assert rect.tolist() == [[1.0, 2.0, 5.0, 7.0]]
    rect.sum().backward()
    assert v.grad[0, 1, 0] == 1 and v.grad[0, 2, 0] == 1 and v.grad[0, 2, 1] == 1 and v.grad[0, 1, 1] == 1
    assert v.grad.abs().sum() == 4

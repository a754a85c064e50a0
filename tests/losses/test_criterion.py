"""CenterLoc3DLoss: finite terms, exact zero on perfect heads, the official flag's gradients, empty batches, config."""
import numpy as np
import pytest
import torch

from centerloc3d.geometry import CameraModel, box_vertices, project_points
from centerloc3d.losses import LOSS_NAMES, CenterLoc3DLoss

IN = 128            # input 128 x 128, output 32 x 32
H = W = IN // 4
K = 4
OBJECTS = [  # (image, class, centre, dims)
    (0, 0, (5.0, 60.0, 0.75), (4.5, 1.8, 1.5)),
    (0, 2, (-2.0, 110.0, 1.4), (11.0, 2.6, 2.8)),
    (1, 1, (8.0, 80.0, 1.2), (8.0, 2.3, 2.4)),
]


def letterbox(src=(1920, 1080), dst=IN):
    s = dst / max(src)
    return np.array([[s, 0, (dst - s * src[0]) / 2], [0, s, (dst - s * src[1]) / 2], [0, 0, 1.0]])


def make_batch(objects=OBJECTS, seed=0):
    """Targets of the data contract, and the 'perfect' dense head values at the object cells."""
    P = letterbox() @ CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080)).P
    t = dict(heatmap=torch.zeros(2, 3, H, W), ind=torch.zeros(2, K, dtype=torch.long), mask=torch.zeros(2, K),
             cls=torch.zeros(2, K, dtype=torch.long), offset=torch.zeros(2, K, 2), vertex=torch.zeros(2, K, 16),
             size=torch.zeros(2, K, 3), base_point=torch.zeros(2, K, 2), perspective=torch.zeros(2, K),
             P=torch.tensor(P, dtype=torch.float32).expand(2, 3, 4).clone(), input_size=(IN, IN))
    perfect = dict(offset=torch.zeros(2, 2, H, W), vertex=torch.zeros(2, 16, H, W), size=torch.ones(2, 3, H, W))
    slot = [0, 0]
    for b, c, centre, dims in objects:
        persp = "right" if centre[0] >= 0 else "left"
        uv = project_points(P, box_vertices(centre, dims, 0.0, persp))
        assert (uv >= 0).all() and (uv < IN).all(), 'test objects must lie inside the input image'
        centroid = uv.mean(0) / 4
        x, y = (int(np.floor(c)) for c in centroid)
        k = slot[b]
        slot[b] += 1
        t["heatmap"][b, c, y, x] = 1.0
        t["ind"][b, k] = y * W + x
        t["mask"][b, k] = 1
        t["cls"][b, k] = c
        t["offset"][b, k] = torch.tensor(centroid - (x, y))
        t["vertex"][b, k] = torch.tensor(uv.reshape(-1) / IN)
        t["size"][b, k] = torch.tensor(dims)
        t["base_point"][b, k] = torch.tensor(uv[1])
        t["perspective"][b, k] = 1.0 if persp == "right" else -1.0
        perfect["offset"][b, :, y, x] = t["offset"][b, k]
        perfect["vertex"][b, :, y, x] = t["vertex"][b, k]
        perfect["size"][b, :, y, x] = t["size"][b, k]
    return t, perfect


def make_outputs(perfect, noise=0.05, seed=0):
    g = torch.Generator().manual_seed(seed)
    out = {name: (v + noise * torch.randn(v.shape, generator=g)).requires_grad_(True) for name, v in perfect.items()}
    out["heatmap"] = torch.rand(2, 3, H, W, generator=g).clamp(1e-4, 1 - 1e-4).requires_grad_(True)
    return out


def test_all_components_finite():
    targets, perfect = make_batch()
    total, log = CenterLoc3DLoss()(make_outputs(perfect), targets)
    assert set(log) == set(LOSS_NAMES) | {"total"}
    assert all(torch.isfinite(v) and not v.requires_grad for v in log.values())
    assert all(log[name] > 0 for name in LOSS_NAMES)
    assert total.requires_grad and torch.isclose(total.detach(), log["total"])
    total.backward()


def test_perfect_heads_give_zero_regression():
    targets, perfect = make_batch()
    _, log = CenterLoc3DLoss()(make_outputs(perfect, noise=0.0), targets)
    for name in ("offset", "vertex", "size"):
        assert log[name].item() == 0.0
    assert log["reprojection"].item() < 2e-3   # input pixels, float32
    assert log["ciou"].item() < 1e-5


def _grads(official, only):
    targets, perfect = make_batch()
    out = make_outputs(perfect)
    weights = {name: (1.0 if name == only else 0.0) for name in LOSS_NAMES}
    total, _ = CenterLoc3DLoss(weights=weights, official=official)(out, targets)
    total.backward()
    return {name: v.grad for name, v in out.items()}


def test_official_flag_reprojection_gradient():
    ours, official = _grads(False, "reprojection"), _grads(True, "reprojection")
    assert ours["size"].abs().sum() > 0 and ours["vertex"].abs().sum() > 0
    assert official["size"].abs().sum() == 0 and official["vertex"].abs().sum() > 0


def test_official_flag_ciou_gradient():
    ours, official = _grads(False, "ciou"), _grads(True, "ciou")
    assert ours["vertex"].abs().sum() > 0
    assert official["vertex"].abs().sum() == 0


def test_official_flag_same_values():
    targets, perfect = make_batch()
    _, a = CenterLoc3DLoss()(make_outputs(perfect), targets)
    _, b = CenterLoc3DLoss(official=True)(make_outputs(perfect), targets)
    assert all(torch.isclose(a[name], b[name]) for name in a)


def test_empty_batch_finite():
    targets, perfect = make_batch(objects=[])
    out = make_outputs(perfect)
    total, log = CenterLoc3DLoss()(out, targets)
    for name in ("offset", "vertex", "size", "reprojection", "ciou"):
        assert log[name].item() == 0.0
    assert torch.isfinite(total) and log["heatmap"] > 0
    total.backward()
    assert all(torch.isfinite(v.grad).all() for v in out.values())


def test_input_size_forms_agree():
    targets, perfect = make_batch()
    out = make_outputs(perfect)
    _, a = CenterLoc3DLoss()(out, targets)
    for form in (torch.tensor([IN, IN]), torch.tensor([[IN, IN]] * 2), [torch.tensor([IN] * 2), torch.tensor([IN] * 2)]):
        _, b = CenterLoc3DLoss()(out, {**targets, "input_size": form})
        assert torch.isclose(a["reprojection"], b["reprojection"])


def test_l1_normalization_element():
    targets, perfect = make_batch()
    out = make_outputs(perfect)
    _, a = CenterLoc3DLoss()(out, targets)
    _, b = CenterLoc3DLoss(l1_normalization="element")(out, targets)
    assert torch.isclose(a["vertex"], 16 * b["vertex"]) and torch.isclose(a["size"], 3 * b["size"])


def test_from_config():
    loss = CenterLoc3DLoss.from_config({"weights": {"ciou": 0.5}, "official": True})
    assert loss.weights["ciou"] == 0.5 and loss.weights["vertex"] == 0.1 and loss.official
    assert CenterLoc3DLoss.from_config(None).weights == CenterLoc3DLoss().weights
    with pytest.raises(ValueError, match="'reproj_weight'"):
        CenterLoc3DLoss.from_config({"reproj_weight": 1.0})
    with pytest.raises(ValueError, match="'depth'"):
        CenterLoc3DLoss.from_config({"weights": {"depth": 1.0}})


def test_class_weights_reach_the_heatmap_term_only():
    """``class_weights`` from the config: the heatmap term is the focal loss with those weights, the other
    terms are unchanged; bad weights are refused naming the key."""
    from centerloc3d.losses import focal_loss

    t, perfect = make_batch()
    out = make_outputs(perfect)
    plain = CenterLoc3DLoss()(out, t)[1]
    weighted = CenterLoc3DLoss.from_config({"class_weights": [1.0, 4.0, 2.0]})(out, t)[1]
    expected = focal_loss(out["heatmap"], t["heatmap"], class_weights=[1.0, 4.0, 2.0])
    assert weighted["heatmap"].item() == pytest.approx(expected.item(), rel=1e-6)
    assert weighted["heatmap"] > plain["heatmap"]  # a truck and a bus peak weigh more
    for name in LOSS_NAMES[1:]:
        assert weighted[name].item() == pytest.approx(plain[name].item(), rel=1e-6)
    for bad in ([1.0, 0.0, 2.0], "heavy", []):
        with pytest.raises(ValueError, match="class_weights"):
            CenterLoc3DLoss.from_config({"class_weights": bad})


def test_occlusion_weight_weighs_the_hidden_peaks():
    """``occlusion_weight`` g: a peak of visibility v weighs 1 + g (1 - v) in the heatmap term (hand-built map),
    the other terms are unchanged; g = 0 or every object fully visible gives the plain loss; bad values and
    targets without visibility are refused naming the key."""
    from centerloc3d.losses import focal_loss

    t, perfect = make_batch()
    out = make_outputs(perfect)
    plain = CenterLoc3DLoss()(out, t)[1]
    t["visibility"] = torch.ones(2, K)
    assert CenterLoc3DLoss(occlusion_weight=2.5)(out, t)[1]["heatmap"].item() == pytest.approx(plain["heatmap"].item(), rel=1e-6)
    t["visibility"][1, 0] = 0.4  # the truck of image 1 is 60 % hidden: its peak weighs 1 + 2.5 x 0.6 = 2.5
    weights = torch.ones(2, 3, H, W)
    y, x = divmod(int(t["ind"][1, 0]), W)
    weights[1, int(t["cls"][1, 0]), y, x] = 2.5
    expected = focal_loss(out["heatmap"], t["heatmap"], peak_weights=weights)
    weighted = CenterLoc3DLoss.from_config({"occlusion_weight": 2.5})(out, t)[1]
    assert weighted["heatmap"].item() == pytest.approx(expected.item(), rel=1e-6)
    assert weighted["heatmap"] > plain["heatmap"]
    for name in LOSS_NAMES[1:]:
        assert weighted[name].item() == pytest.approx(plain[name].item(), rel=1e-6)
    assert CenterLoc3DLoss(occlusion_weight=0.0)(out, t)[1]["heatmap"].item() == pytest.approx(plain["heatmap"].item(), rel=1e-6)
    for bad in (-1.0, "heavy", float("inf")):
        with pytest.raises(ValueError, match="occlusion_weight"):
            CenterLoc3DLoss.from_config({"occlusion_weight": bad})
    del t["visibility"]
    with pytest.raises(ValueError, match="visibility"):
        CenterLoc3DLoss(occlusion_weight=1.0)(out, t)

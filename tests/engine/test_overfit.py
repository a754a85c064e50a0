"""The network, targets and criterion learn: a few images are overfit in a few dozen CPU steps."""
import torch

from centerloc3d.data.dataset import Source, SVLD3DDataset, collate
from centerloc3d.losses import CenterLoc3DLoss
from centerloc3d.model import CenterLoc3D


def test_loss_falls_by_more_than_90_percent(engine_data):
    torch.manual_seed(0)
    ds = SVLD3DDataset([Source(str(engine_data))], input_size=(128, 96), resize="resize", max_objects=16)
    images, targets, _ = collate([ds[0], ds[1]])
    targets["input_size"] = torch.tensor([128.0, 96.0])
    targets["P"] = targets["P"].float()
    model = CenterLoc3D(backbone="resnet18")
    criterion = CenterLoc3DLoss()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(100):  # 60 steps left it at 0.103 of the start on an AVX2-only CPU: a margin
        loss, _ = criterion(model(images), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.1 * losses[0], losses[::10]

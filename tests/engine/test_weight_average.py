"""The running average of the weights (``schedule.ema_decay``): the formula, what the trainer saves, resuming."""
import json

import pytest
import torch
from torch import nn

from centerloc3d.engine.checkpoint import load_checkpoint
from centerloc3d.engine.config import load_train_config
from centerloc3d.engine.train import Trainer, train
from centerloc3d.engine.weight_average import WeightAverage


def test_the_average_follows_the_warm_up_then_the_decay_by_hand():
    model = nn.Sequential(nn.Linear(1, 1, bias=False), nn.BatchNorm1d(1))
    avg = WeightAverage(model, decay=0.2)
    assert avg.factor() == 0.0 and avg.updates == 0  # the first update copies
    for value in (3.0, -1.0, 5.0):
        with torch.no_grad():
            model[0].weight.fill_(value)
            model[1].running_mean.fill_(2 * value)
            model[1].num_batches_tracked.fill_(int(value) + 7)
        avg.update(model)
        assert avg.module[1].num_batches_tracked.item() == int(value) + 7  # integer buffers copied
        if avg.updates == 1:
            assert avg.module[0].weight.item() == 3.0 and avg.factor() == pytest.approx(2 / 11)
    # by hand: 3 (copied) -> d = min(0.2, 2/11) = 2/11: (2/11) 3 - 9/11 = -3/11 -> d = min(0.2, 3/12) = 0.2:
    # 0.2 (-3/11) + 0.8 x 5
    assert avg.updates == 3
    assert avg.module[0].weight.item() == pytest.approx(0.2 * (-3 / 11) + 4.0, rel=1e-6)
    assert avg.module[1].running_mean.item() == pytest.approx(2 * (0.2 * (-3 / 11) + 4.0), rel=1e-6)  # averaged too
    assert not any(p.requires_grad for p in avg.module.parameters())
    avg.updates = 7  # as resume sets it
    assert avg.updates == 7 and avg.factor() == pytest.approx(0.2)


def test_bad_decay_is_refused():
    with pytest.raises(ValueError, match="ema_decay"):
        WeightAverage(nn.Linear(1, 1), decay=1.0)


def test_the_trainer_saves_the_average_and_trains_exactly_as_without_it(make_config, tmp_path):
    plain = load_train_config(make_config(epochs=2, name="plain.yaml"))
    averaged = load_train_config(make_config(epochs=2, name="ema.yaml", schedule=", ema_decay: 0.9"))
    train(plain, tmp_path / "plain", progress=False)
    train(averaged, tmp_path / "ema", progress=False)
    a, b = load_checkpoint(tmp_path / "plain" / "last.pt"), load_checkpoint(tmp_path / "ema" / "last.pt")
    assert "model_trained" not in a and b["ema_updates"] == 4  # 2 epochs x 2 steps
    for k, v in a["model"].items():  # the averaging does not touch the training
        assert torch.equal(v, b["model_trained"][k]), k
    floats = [k for k, v in b["model"].items() if v.dtype.is_floating_point]
    assert any(not torch.equal(b["model"][k], b["model_trained"][k]) for k in floats)
    # what evaluation and prediction load ("model") is the average, and it is what was validated
    t = Trainer(averaged, tmp_path / "check", init_from=tmp_path / "ema" / "last.pt", progress=False)
    t.average = None
    val = [line for line in (tmp_path / "ema" / "train_log.jsonl").read_text().splitlines() if '"val_loss"' in line]
    assert t.validate() == pytest.approx(json.loads(val[-1])["val_loss"], rel=1e-6)


def test_resuming_with_another_averaging_setting_is_refused(make_config, tmp_path):
    cfg = load_train_config(make_config(epochs=1))
    train(cfg, tmp_path / "run", progress=False)
    t = Trainer(load_train_config(make_config(epochs=2, name="ema.yaml", schedule=", ema_decay: 0.9")), tmp_path / "run",
                progress=False)
    with pytest.raises(ValueError, match="ema_decay"):
        t.resume()

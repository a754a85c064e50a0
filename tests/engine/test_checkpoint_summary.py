"""``centerloc3d info --checkpoint``: what a checkpoint holds, on the files a real training run writes."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from centerloc3d.engine.checkpoint import load_checkpoint
from centerloc3d.engine.checkpoint_summary import format_summary, summarise_checkpoint
from centerloc3d.engine.config import load_train_config
from centerloc3d.engine.ensemble import write_ensemble
from centerloc3d.engine.train import train

EXE = Path(sys.executable).with_name("centerloc3d")


@pytest.fixture(scope="module")
def run(engine_data, train_config_text, tmp_path_factory) -> Path:
    """A run folder of two real epochs of one step each: ``last.pt`` and ``best.pt`` as the trainer writes them."""
    tmp = tmp_path_factory.mktemp("summary")
    cfg = tmp / "cfg.yaml"
    cfg.write_text(train_config_text(engine_data, epochs=2, frozen=0, steps=1))
    train(load_train_config(cfg), tmp / "run", progress=False)
    return tmp / "run"


def test_last_pt_is_a_resumable_training_state_and_best_pt_the_weights(run, engine_data):
    last, best = summarise_checkpoint(run / "last.pt"), summarise_checkpoint(run / "best.pt")
    assert last["kind"] == "training state" and best["kind"] == "weights"
    assert last["epochs_trained"] == 2 and last["steps"] == 2  # 2 epochs x 1 step
    raw = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
    assert best["weights"] == sum(t.numel() for t in raw["model"].values())
    assert best["epochs_trained"] == raw["epoch"] + 1 and best["best_val_loss"] == raw["best"]
    assert best["bytes"] == (run / "best.pt").stat().st_size < last["bytes"]
    assert best["model"] == {k: v for k, v in raw["config"]["model"].items() if k != "pretrained"}
    assert best["trained_on"] == [str(engine_data)] and best["size_calibration"] is None
    text = format_summary(best)
    assert "no optimiser state" in text and "no size calibration" in text and str(run / "best.pt") in text
    assert "--resume continues from it" in format_summary(last)


def test_an_ensemble_lists_its_members(run, tmp_path):
    out = tmp_path / "ens.pt"
    write_ensemble([run / "best.pt", run / "last.pt"], out)
    s = summarise_checkpoint(out)
    assert s["kind"] == "ensemble" and s["ensemble"]["members"] == 2 and s["epochs_trained"] is None
    assert [m["path"] for m in s["ensemble"]["sources"]] == [str(run / "best.pt"), str(run / "last.pt")]
    assert s["weights"] == 2 * summarise_checkpoint(run / "best.pt")["weights"]
    text = format_summary(s)
    assert "an ensemble of 2 networks" in text and f"member 1: {run / 'last.pt'}" in text


def test_the_command_prints_json_and_refuses_what_is_not_a_checkpoint(run, tmp_path):
    done = subprocess.run([str(EXE), "info", "--checkpoint", str(run / "best.pt"), "--json"], capture_output=True,
                          text=True, check=True)
    assert json.loads(done.stdout) == json.loads(json.dumps(summarise_checkpoint(run / "best.pt")))
    bad = tmp_path / "notes.pt"
    bad.write_text("not a checkpoint")
    done = subprocess.run([str(EXE), "info", "--checkpoint", str(bad)], capture_output=True, text=True)
    assert done.returncode != 0 and str(bad) in done.stderr and "not a readable checkpoint" in done.stderr
    done = subprocess.run([str(EXE), "info", "--checkpoint", str(run / "best.pt"), "--config", "configs/demo.yaml"],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "give one" in done.stderr
    state = load_checkpoint(run / "best.pt")
    assert "optimizer" not in state  # what the summary calls "weights" is what the trainer writes as best.pt

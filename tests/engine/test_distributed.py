"""Two CPU processes under the real ``torchrun`` (gloo): unequal training and validation shards, one writer,
identical replicas, and the validation loss of one process over the whole validation set."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from centerloc3d.engine.checkpoint import load_checkpoint
from centerloc3d.engine.config import load_train_config
from centerloc3d.engine.train import Trainer, weights_sha256

TORCHRUN = Path(sys.executable).with_name("torchrun")


def test_two_cpu_ranks_under_torchrun_train_as_one(engine_data, train_config_text, tmp_path):
    # 6 images, val_fraction 0.5: 3 training and 3 validation images; batch 1 and 2 steps an epoch cap the
    # epoch at 4 samples, so the 3 training samples are cut to 2 (one step each) and the validation
    # batches split 2 + 1 over the ranks. TensorBoard on: rank 0 alone draws validation images.
    text = train_config_text(engine_data, epochs=2, tb="true", frozen=1, steps=2)
    text = text.replace("batch_size_frozen: 2, batch_size: 2", "batch_size_frozen: 1, batch_size: 1")
    text = text.replace("  input_size:", "  val_fraction: 0.5\n  input_size:")
    config = tmp_path / "cfg.yaml"
    config.write_text(text)
    cfg = load_train_config(config)
    assert cfg.schedule.batch_size == 1 and cfg.data.val_fraction == 0.5

    out = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")}
    env["OMP_NUM_THREADS"] = "1"
    cmd = [str(TORCHRUN), "--standalone", "--nproc_per_node", "2", "-m", "centerloc3d.cli", "train",
           "--config", str(config), "--out", str(out), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-12000:]
    assert r.stdout.count("trained 2 epochs") == 2, r.stdout  # both ranks finished

    # one writer: one set of checkpoints, one record per step and per epoch
    assert sorted(p.name for p in out.iterdir()) == ["best.pt", "config.json", "last.pt", "tensorboard", "train_log.jsonl"]
    assert len(list((out / "tensorboard").iterdir())) == 1
    records = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    steps = [(r["epoch"], r["step"]) for r in records if "loss" in r]
    assert steps == [(0, 0), (1, 1)]  # every rank: 2 samples // 2 ranks = 1 step an epoch
    epochs = [r for r in records if "val_loss" in r]
    assert [r["epoch"] for r in epochs] == [0, 1]

    # identical replicas, and rank 0 saved them
    digests = [r["final_weights_sha256"] for r in records if "final_weights_sha256" in r]
    assert len(digests) == 1 and len(digests[0]) == 2
    assert digests[0][0] == digests[0][1], "the two ranks ended with different weights"
    last = load_checkpoint(out / "last.pt")
    assert last["epoch"] == 1 and weights_sha256(last["model"]) == digests[0][0]

    # the logged validation loss is the image-weighted mean over both shards: one process over all 3 images
    single = Trainer(cfg, tmp_path / "single", progress=False)
    assert single.world == 1 and len(single.val_ds) == 3
    single.model.load_state_dict(last["model"])
    assert epochs[-1]["val_loss"] == pytest.approx(single.validate(), rel=1e-4)

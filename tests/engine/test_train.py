"""Training: config validation, a short run, exact resume after a kill, divergence handling."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from centerloc3d.config_schema import ConfigError
from centerloc3d.engine.checkpoint import load_checkpoint
from centerloc3d.engine.config import load_train_config
from centerloc3d.engine.train import TrainingDiverged, train

EXE = Path(sys.executable).with_name("centerloc3d")
ROOT = Path(__file__).resolve().parents[2]


def step_losses(run: Path) -> dict:
    """(epoch, step) -> loss of every optimisation step logged (the last value wins for replays)."""
    out = {}
    for line in (run / "train_log.jsonl").read_text().splitlines():
        r = json.loads(line)
        if "step" in r and "loss" in r:
            out[(r["epoch"], r["step"])] = r["loss"]
    return out


@pytest.mark.parametrize("name", ["demo", "paper", "finetune", "bench_reference"])
def test_shipped_configs_validate(name):
    cfg = load_train_config(ROOT / "configs" / f"{name}.yaml")
    assert cfg.schedule.epochs >= 1
    if name == "paper":
        s = cfg.schedule
        assert (s.lr, s.frozen_epochs, s.batch_size_frozen, s.batch_size, s.epochs, s.early_stop_patience,
                s.plateau_patience, s.plateau_factor) == (1e-3, 60, 16, 8, 100, 7, 3, 0.1)


@pytest.mark.parametrize("patch,key", [
    ("seed: 3", "seeed"),
    ("model: {backbone: resnet18}", "model.depth"),
    ("input_size: [128, 96]", "data.input_size"),
    ("lr: 0.001", "schedule.lr"),
])
def test_bad_configs_name_the_key(make_config, patch, key):
    path = make_config()
    text = path.read_text()
    bad = {"seeed": text.replace("seed: 3", "seeed: 3"),
           "model.depth": text.replace("{backbone: resnet18}", "{backbone: resnet18, depth: 3}"),
           "data.input_size": text.replace("[128, 96]", "[100, 96]"),
           "schedule.lr": text.replace("lr: 0.001", "lr: -1")}[key]
    path.write_text(bad)
    with pytest.raises(ConfigError) as info:
        load_train_config(path)
    assert f"'{key}'" in str(info.value) or (key == "data.input_size" and "'data'" in str(info.value))


def test_validation_on_training_frames_is_refused(make_config, engine_data, small_dataset, tmp_path):
    from centerloc3d.engine.train import build_datasets

    other = small_dataset("engval", 2, along=60, traffic="{vehicles: [4, 6]}")[1]
    text = make_config().read_text()
    cases = ((f"{{root: {engine_data}, split: trainval}}", f"{{root: {engine_data}, split: train}}", 6),  # train is in trainval
             (f"{{root: {engine_data}}}", f"{{root: {engine_data}, split: train}}", 6),  # every annotation holds it
             (f"{{root: {engine_data}, split: train}}", f"{{root: {other}}}", 0))  # another dataset: accepted
    for k, (train_source, val_source, shared) in enumerate(cases):
        path = tmp_path / f"cfg_{k}.yaml"
        path.write_text(text.replace(f"train: [{{root: {engine_data}}}]", f"train: [{train_source}]\n  val: [{val_source}]"))
        cfg = load_train_config(path)
        if shared:
            with pytest.raises(ValueError, match=f"data.val shares {shared} of its 6 images with data.train"):
                build_datasets(cfg)
        else:
            train_ds, val_ds = build_datasets(cfg)
            assert (len(train_ds), len(val_ds)) == (6, 2)


def test_two_epochs_write_checkpoints_logs_and_tensorboard(make_config, tmp_path):
    cfg = load_train_config(make_config(epochs=2, tb="true"))
    out = tmp_path / "run"
    result = train(cfg, out, progress=False)
    assert result.epochs_run == 2
    for name in ("last.pt", "best.pt", "train_log.jsonl", "config.json"):
        assert (out / name).exists(), name
    assert any((out / "tensorboard").iterdir())
    state = load_checkpoint(out / "last.pt")
    assert state["epoch"] == 1 and set(state) >= {"model", "optimizer", "scheduler", "rng", "config"}
    best = load_checkpoint(out / "best.pt")  # the weights of the best epoch, without what only resuming needs
    assert set(best) == {"model", "config", "epoch", "step", "best"}
    assert (out / "best.pt").stat().st_size < 0.4 * (out / "last.pt").stat().st_size  # Adam's two moments left out
    if best["epoch"] == state["epoch"]:
        assert all(torch.equal(v, state["model"][k]) for k, v in best["model"].items())
    losses = step_losses(out)
    assert len(losses) == 4 and all(v == v for v in losses.values())  # 2 epochs x 2 steps, finite


@pytest.mark.parametrize("schedule", ["", ", lr_schedule: cosine, warmup_steps: 3",
                                      ", lr_schedule: step, step_epochs: [2], cpu_bf16: true",
                                      ", lr_schedule: step, step_epochs: [2], ema_decay: 0.9"],
                         ids=["plateau", "cosine", "step-bf16", "step-ema"])
def test_a_killed_run_resumes_with_the_uninterrupted_losses(make_config, tmp_path, schedule):
    epochs = 6
    config = make_config(epochs=epochs, lr=1e-3, schedule=schedule)
    ref = tmp_path / "ref"
    train(load_train_config(config), ref, progress=False)
    out = tmp_path / "killed"
    cmd = [str(EXE), "train", "--config", str(config), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def epochs_logged() -> int:  # cheap to poll; epoch e + 1's record is written after epoch e's checkpoint
        log = out / "train_log.jsonl"
        return sum('"val_loss"' in line for line in log.read_text().splitlines()) if log.exists() else 0

    deadline = time.time() + 300
    while time.time() < deadline and epochs_logged() < 3:  # so last.pt holds epoch >= 1
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = load_checkpoint(out / "last.pt")["epoch"]
    assert 1 <= done < epochs - 1, "the run should be killed part-way"
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    a, b = step_losses(ref), step_losses(out)
    assert set(a) == set(b)
    after = [k for k in a if k[0] > done]
    # the logged loss is a float32 sum whose last bit a CPU kernel's reduction order can move (seen once in ~15 runs:
    # one step 1 ulp off, every later step equal), so the losses match to 1e-6 and the weights exactly
    assert after and all(a[k] == pytest.approx(b[k], rel=1e-6) for k in after), \
        [(k, a[k], b[k]) for k in after if a[k] != b[k]][:3]
    ref_state, out_state = load_checkpoint(ref / "last.pt"), load_checkpoint(out / "last.pt")
    assert ref_state["epoch"] == out_state["epoch"] == epochs - 1
    for name, value in ref_state["model"].items():
        assert torch.equal(value, out_state["model"][name]), name


def step_lrs(run: Path) -> list[float]:
    return [r["lr"] for r in map(json.loads, (run / "train_log.jsonl").read_text().splitlines()) if "loss" in r]


def test_cosine_schedule_warms_up_linearly_then_follows_the_cosine(make_config, tmp_path):
    import math

    # 3 epochs x 2 steps: 2 warm-up steps from lr / 3, then a cosine over the 4 remaining steps
    cfg = load_train_config(make_config(epochs=3, schedule=", lr_schedule: cosine, warmup_steps: 2, min_lr: 1.0e-5"))
    train(cfg, tmp_path / "run", progress=False)
    lr, low = 1e-3, 1e-5
    expected = [lr / 3, lr * 2 / 3] + [low + (lr - low) * (1 + math.cos(math.pi * t / 4)) / 2 for t in range(4)]
    assert step_lrs(tmp_path / "run") == pytest.approx(expected, rel=1e-9)


def test_step_schedule_drops_the_lr_after_the_listed_epochs(make_config, tmp_path):
    cfg = load_train_config(make_config(epochs=3, schedule=", lr_schedule: step, step_epochs: [1, 2], step_factor: 0.5"))
    train(cfg, tmp_path / "run", progress=False)
    assert step_lrs(tmp_path / "run") == pytest.approx([1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4, 2.5e-4], rel=1e-12)


def test_cpu_bf16_autocast_changes_the_arithmetic_but_not_the_loss(make_config, tmp_path):
    # the first step's loss is computed before any update, from the same initial weights and batch
    first = {}
    for name, extra in (("fp32", ", cpu_bf16: false"), ("bf16", ", cpu_bf16: true")):  # both forced (the default is false)
        train(load_train_config(make_config(epochs=1, schedule=extra)), tmp_path / name, progress=False)
        first[name] = step_losses(tmp_path / name)[(0, 0)]
    assert first["bf16"] != first["fp32"], "bfloat16 autocast was not applied"
    assert first["bf16"] == pytest.approx(first["fp32"], rel=0.05)


def test_the_paper_schedule_keeps_the_lr_within_an_epoch(make_config, tmp_path):
    train(load_train_config(make_config(epochs=2)), tmp_path / "run", progress=False)
    assert step_lrs(tmp_path / "run") == [1e-3] * 4


@pytest.mark.parametrize("extra,message", [
    (", warmup_steps: 5", "lr_schedule: cosine only"),
    (", lr_schedule: cosine, min_lr: 0.01", "must be below schedule.lr"),
    (", lr_schedule: linear", "lr_schedule"),
    (", step_epochs: [1]", "lr_schedule: step only"),
    (", lr_schedule: step", "step_epochs must be increasing"),
    (", lr_schedule: step, step_epochs: [1, 1]", "step_epochs must be increasing"),
    (", lr_schedule: step, step_epochs: [2]", "below schedule.epochs"),
])
def test_bad_schedules_are_refused(make_config, extra, message):
    with pytest.raises(ConfigError, match=message):
        load_train_config(make_config(schedule=extra))


def test_a_second_run_into_the_same_folder_needs_resume(make_config, tmp_path):
    config = make_config(epochs=1)
    out = tmp_path / "run"
    assert subprocess.run([str(EXE), "train", "--config", str(config), "--out", str(out), "--quiet"]).returncode == 0
    r = subprocess.run([str(EXE), "train", "--config", str(config), "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 2 and "--resume" in r.stderr


def test_divergence_stops_with_a_clear_message(make_config, tmp_path):
    cfg = load_train_config(make_config(epochs=3, lr=1e12))
    with pytest.raises(TrainingDiverged, match="non-finite losses in a row"):
        train(cfg, tmp_path / "run", progress=False)
    log = [json.loads(l) for l in (tmp_path / "run" / "train_log.jsonl").read_text().splitlines()]
    assert any(r.get("nonfinite") for r in log)


def test_init_from_a_checkpoint_starts_from_its_weights(make_config, tmp_path):
    import torch

    from centerloc3d.engine.train import Trainer

    cfg = load_train_config(make_config(epochs=1))
    train(cfg, tmp_path / "a", progress=False)
    t = Trainer(cfg, tmp_path / "b", init_from=tmp_path / "a" / "last.pt", progress=False)
    saved = load_checkpoint(tmp_path / "a" / "last.pt")["model"]
    for k, v in t.model.state_dict().items():
        assert torch.equal(v, saved[k]), k


def test_a_crop_travels_from_the_config_to_the_checkpoint_predictor_and_evaluation(make_config, tmp_path):
    """``data.crop`` is applied by the training data, saved in the checkpoint and used by the Predictor (its
    input map cuts the same rows); a crop that keeps nothing is refused naming ``data.crop``."""
    import numpy as np

    from centerloc3d.data.transforms import input_matrix
    from centerloc3d.engine.inference import Predictor

    path = make_config(epochs=1)
    path.write_text(path.read_text().replace("  workers: 0", "  workers: 0\n  crop: [0.0, 0.25, 1.0, 1.0]"))
    cfg = load_train_config(path)
    assert cfg.data.crop == (0.0, 0.25, 1.0, 1.0)
    run = tmp_path / "run"
    train(cfg, run, progress=False)
    predictor = Predictor.from_checkpoint(run / "best.pt")
    assert predictor.crop == (0.0, 0.25, 1.0, 1.0)
    image = np.zeros((270, 480, 3), np.uint8)
    P = np.hstack([np.eye(3), np.ones((3, 1))])
    predictor([image], [P])
    A = input_matrix((480, 270), predictor.input_size, predictor.resize, predictor.crop)
    assert A[1, 2] < input_matrix((480, 270), predictor.input_size, predictor.resize)[1, 2]  # the top rows cut
    path.write_text(path.read_text().replace("crop: [0.0, 0.25, 1.0, 1.0]", "crop: [0.0, 0.5, 1.0, 0.5]"))
    with pytest.raises(ConfigError, match="data.crop"):
        load_train_config(path)


def test_a_base_head_model_trains_and_decodes_both_ways(make_config, engine_data, tmp_path):
    """``model.base_head`` + ``eval.placement: base`` train (the loss logs its ``base`` term), the checkpoint's
    Predictor places by the base head, and ``centerloc3d eval --placement`` decodes the same weights both ways;
    a model without the head refuses ``--placement base`` naming the base head."""
    import yaml

    from centerloc3d.engine.inference import Predictor

    path = make_config(epochs=1)
    data = yaml.safe_load(path.read_text())
    data["model"]["base_head"] = True
    data["eval"] = {**data.get("eval", {}), "placement": "base"}
    path.write_text(yaml.safe_dump(data))
    run = tmp_path / "run"
    train(load_train_config(path), run, progress=False)
    assert Predictor.from_checkpoint(run / "best.pt").placement == "base"
    steps = [json.loads(line) for line in (run / "train_log.jsonl").read_text().splitlines()]
    assert any("base" in r for r in steps)
    root = engine_data
    for placement in ("base", "centroid"):
        done = subprocess.run([str(EXE), "eval", "--checkpoint", str(run / "best.pt"), "--data", str(root),
                               "--split", "all", "--placement", placement, "--out", str(tmp_path / placement),
                               "--quiet"], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        metrics = json.loads((tmp_path / placement / "metrics.json").read_text())
        assert metrics["settings"]["placement"] == placement
    plain = tmp_path / "plain"
    train(load_train_config(make_config(epochs=1, name="plain.yaml")), plain, progress=False)
    done = subprocess.run([str(EXE), "eval", "--checkpoint", str(plain / "best.pt"), "--data", str(root), "--split",
                           "all", "--placement", "base", "--out", str(tmp_path / "refused"), "--quiet"],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "base head" in done.stderr, done.stderr


def test_resuming_with_another_network_is_refused_naming_the_checkpoint(make_config, tmp_path):
    train(load_train_config(make_config(epochs=1)), tmp_path / "run", progress=False)
    other = make_config(epochs=2, name="wide.yaml").read_text().replace("model: {", "model: {fpn_channels: 32, ", 1)
    (tmp_path / "wide.yaml").write_text(other)
    from centerloc3d.engine.train import Trainer

    t = Trainer(load_train_config(tmp_path / "wide.yaml"), tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match=r"last\.pt: its weights do not fit this config's model"):
        t.resume()

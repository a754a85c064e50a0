"""schedule.cpu_bf16: auto / true / false, the rule behind auto, and the precision record a run starts its log with."""
import json
import platform
from pathlib import Path

import pytest
import torch

from centerloc3d.config_schema import ConfigError
from centerloc3d.engine.config import load_train_config
from centerloc3d.engine.precision import cpu_bf16_native, resolve_cpu_bf16
from centerloc3d.engine.train import Trainer, train


def cpuinfo_flags() -> set:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


@pytest.mark.skipif(platform.machine() != "x86_64" or not Path("/proc/cpuinfo").exists(), reason="x86-64 Linux only")
def test_native_bf16_is_what_the_kernel_reports():
    # independent of torch: the kernel's CPU flags; AVX512-BF16 or AMX-BF16 make bfloat16 native
    assert cpu_bf16_native() == bool(cpuinfo_flags() & {"avx512_bf16", "amx_bf16"})


def test_resolve_forces_true_and_false_and_auto_follows_the_cpu():
    assert resolve_cpu_bf16(True, "cpu")[0] is True and "forced" in resolve_cpu_bf16(True, "cpu")[1]
    assert resolve_cpu_bf16(False, "cpu")[0] is False and "float32 on every CPU" in resolve_cpu_bf16(False, "cpu")[1]
    on, reason = resolve_cpu_bf16("auto", "cpu")
    assert on is cpu_bf16_native() and "auto" in reason
    assert resolve_cpu_bf16(True, "cuda")[0] is False  # CUDA follows schedule.amp
    with pytest.raises(ValueError, match="schedule.cpu_bf16"):
        resolve_cpu_bf16("yes", "cpu")


def test_the_default_is_float32_and_yaml_booleans_force(make_config):
    # no default depends on the CPU: float32 unless a config opts in
    default = load_train_config(make_config()).schedule.cpu_bf16
    assert default is False and resolve_cpu_bf16(default, "cpu")[0] is False
    for text, value in (("true", True), ("false", False), ("auto", "auto")):
        assert load_train_config(make_config(schedule=f", cpu_bf16: {text}")).schedule.cpu_bf16 == value


@pytest.mark.parametrize("bad", ["maybe", "'true'", "1", "null", "[auto]"])
def test_bad_values_are_refused_naming_the_key(make_config, bad):
    path = make_config(schedule=f", cpu_bf16: {bad}")
    with pytest.raises(ConfigError) as info:
        load_train_config(path)
    assert "'schedule.cpu_bf16'" in str(info.value) and str(path) in str(info.value)
    assert "auto" in str(info.value) and "true or false" in str(info.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="CPU precision")
@pytest.mark.parametrize("setting,amp", [("true", True), ("false", False), ("auto", None)])
def test_the_trainer_takes_the_resolved_precision(make_config, tmp_path, setting, amp):
    t = Trainer(load_train_config(make_config(schedule=f", cpu_bf16: {setting}")), tmp_path / "run", progress=False)
    expected = cpu_bf16_native() if amp is None else amp
    assert t.amp is expected and t.amp_dtype == torch.bfloat16
    assert t.precision["precision"] == ("bfloat16" if expected else "float32")


def first_loss(run: Path) -> float:
    return next(r["loss"] for r in map(json.loads, (run / "train_log.jsonl").read_text().splitlines()) if "loss" in r)


@pytest.mark.skipif(torch.cuda.is_available(), reason="CPU precision")
def test_auto_trains_as_the_forced_setting_it_resolves_to_and_logs_it_first(make_config, tmp_path, capsys):
    native = cpu_bf16_native()
    train(load_train_config(make_config(epochs=1, schedule=", cpu_bf16: auto")), tmp_path / "auto", progress=False)
    printed = capsys.readouterr().out
    forced = "true" if native else "false"
    other = "false" if native else "true"
    train(load_train_config(make_config(epochs=1, schedule=f", cpu_bf16: {forced}")), tmp_path / "forced", progress=False)
    train(load_train_config(make_config(epochs=1, schedule=f", cpu_bf16: {other}")), tmp_path / "other", progress=False)
    # the same weights and batch: the same first loss as the forced setting, another one than the opposite
    assert first_loss(tmp_path / "auto") == first_loss(tmp_path / "forced") != first_loss(tmp_path / "other")

    records = [json.loads(l) for l in (tmp_path / "auto" / "train_log.jsonl").read_text().splitlines()]
    precision = "bfloat16" if native else "float32"
    assert records[0] == {"precision": precision, "cpu_bf16": "auto", "amp": True,
                          "reason": resolve_cpu_bf16("auto", "cpu")[1],
                          "cpu_capability": torch.backends.cpu.get_cpu_capability(), "device": "cpu"}
    assert all("precision" not in r for r in records[1:]) and any("loss" in r for r in records[1:])
    assert f"precision: {precision} (" in printed and "schedule.cpu_bf16: auto" in printed


@pytest.mark.parametrize("name", ["demo.yaml", "demo_real.yaml", "paper.yaml"])
def test_the_shipped_configs_train_in_float32_on_every_cpu(name):
    config = Path(__file__).resolve().parents[2] / "configs" / name
    assert load_train_config(config).schedule.cpu_bf16 is False, config

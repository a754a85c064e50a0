"""``centerloc3d info`` through the real console script: the machine report, a config's precision and step time."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from centerloc3d.engine.precision import cpu_bf16_native, resolve_cpu_bf16

EXE = Path(sys.executable).with_name("centerloc3d")

def info(*args, timeout=900):  # generous: the machine may be shared; a run takes seconds alone
    return subprocess.run([str(EXE), "info", *map(str, args)], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def data(small_dataset) -> Path:
    return small_dataset("info", 6, width=320, along=60, traffic="{vehicles: [4, 6]}")[1]


def test_the_machine_report_is_json_with_native_bf16_cuda_and_working_egl_and_osmesa():
    r = info("--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert isinstance(report["bf16_native"], bool) and report["bf16_native"] == cpu_bf16_native()
    assert report["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert report["versions"]["torch"] == torch.__version__ and report["torch_threads"] >= 1
    assert report["cuda"]["count"] == torch.cuda.device_count()
    for backend in ("egl", "osmesa"):  # the Makefile installs libegl1 and libosmesa6: both open and draw here
        assert report[backend]["ok"] is True and report[backend]["error"] is None, report[backend]
        assert report[backend]["pixels_drawn"] > 0
    assert "train_precision" not in report


@pytest.mark.parametrize("setting", [", cpu_bf16: auto", ""], ids=["auto", "default"])
def test_a_config_gets_its_precision_and_a_measured_duration(data, tmp_path, setting, train_config_text):
    config = tmp_path / "tiny.yaml"
    config.write_text(train_config_text(data, epochs=3, schedule=setting))  # 1 frozen + 2 trained epochs, 2 steps
    r = info("--config", config, "--json", "--no-render")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    if torch.cuda.is_available():
        expected = "float16"
    else:
        expected = "bfloat16" if resolve_cpu_bf16("auto" if setting else False, "cpu")[0] else "float32"
    assert report["train_precision"] == expected and "egl" not in report
    assert report["seconds_per_step"] > 0 and math.isfinite(report["seconds_per_step"])
    e = report["estimate"]
    # 6 frames, 1 held out for validation: 5 training images, batch 2 -> 2 steps an epoch (also the cap)
    assert e["train_images"] == 5 and [p["frozen"] for p in e["phases"]] == [True, False]
    assert [(p["epochs"], p["steps_per_epoch"]) for p in e["phases"]] == [(1, 2), (2, 2)]
    assert e["total_steps"] == 6
    assert e["estimated_seconds"] == pytest.approx(sum(2 * p["epochs"] * p["seconds_per_step"] for p in e["phases"]))
    assert all(p["seconds_per_step"] > 0 for p in e["phases"])


def test_without_the_training_data_it_times_rendered_frames_and_says_the_duration_is_unknown(tmp_path, train_config_text):
    from centerloc3d.engine.machine_info import format_info

    config = tmp_path / "nodata.yaml"
    config.write_text(train_config_text(tmp_path / "missing", epochs=3))
    r = info("--config", config, "--json", "--no-render", "--repeat", 1)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    e = report["estimate"]
    assert "demo_A.yaml" in e["data"] and str(tmp_path / "missing") in e["data"]
    assert e["train_images"] is None and e["steps_per_epoch"] is None and e["estimated_seconds"] is None
    assert report["seconds_per_step"] > 0 and e["seconds_per_1000_steps"] > 0
    text = format_info(report)
    assert f"trains in {report['train_precision']}" in text and "steps per epoch unknown" in text
    assert "1000 steps take about" in text


def test_a_missing_config_is_named():
    r = info("--config", "no/such/config.yaml", "--no-render")
    assert r.returncode != 0 and "no/such/config.yaml" in r.stderr and "not found" in r.stderr
    assert r.stdout == ""


def test_a_render_platform_that_cannot_open_reports_the_error_and_a_hung_one_times_out():
    from centerloc3d.engine.machine_info import render_probes

    bad = render_probes(("vulkan",), timeout=900)["vulkan"]  # a real child process: simgen refuses the platform
    assert bad["ok"] is False and bad["error"].startswith("ValueError: unknown render backend 'vulkan'")
    slow = render_probes(("egl",), timeout=0.01)["egl"]  # no child imports pyrender in 10 ms
    assert slow == {"ok": False, "error": "no answer within 0.01 s (killed)"}

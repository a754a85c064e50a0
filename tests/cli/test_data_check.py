"""``centerloc3d data check`` through the real console script: statistics, bad files reported, exit codes."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from centerloc3d.io.svld3d import DatasetLayout, flat_list_line, read_annotation

EXE = Path(sys.executable).with_name("centerloc3d")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def dataset(small_dataset) -> Path:
    return small_dataset("tiny", 4, width=320, traffic="{vehicles: [5, 8], mix: {Car: 0.6, Truck: 0.2, Bus: 0.2}}")[1]


def test_a_generated_dataset_passes_with_statistics(dataset, tmp_path):
    report = tmp_path / "stats.json"
    r = run("data", "check", dataset, "--tolerance-px", 0.01, "--json", report)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 images" in r.stdout and "objects per type:" in r.stdout and "objects per image:" in r.stdout
    assert "size (m): mean ± std [5 %, 95 %]" in r.stdout and "visibility (" in r.stdout
    assert r.stdout.rstrip().endswith("OK")
    stats = json.loads(report.read_text())
    n = sum(len(read_annotation(p).objects) for p in (dataset / "Annotations").glob("*.xml"))
    assert stats["objects_total"] == n > 0 and stats["images"] == 4 and stats["errors"] == []
    for vtype, sizes in stats["sizes_m"].items():
        assert vtype in r.stdout
        assert sizes["l"]["p5"] <= sizes["l"]["mean"] <= sizes["l"]["p95"]
    assert sum(b["count"] for b in stats["visibility"]["bins"]) == n


def test_a_corrupted_xml_is_named_and_the_others_still_counted(dataset, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(dataset, bad)
    broken = bad / "Annotations" / "tiny_000001.xml"
    broken.write_text(broken.read_text()[:200])  # truncated: malformed XML
    r = run("data", "check", bad)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "tiny_000001.xml" in r.stdout and "malformed XML" in r.stdout
    assert "3 images" in r.stdout and "1 problems" in r.stdout


def test_a_flat_list_with_a_bad_line_is_checked_line_by_line(dataset, tmp_path):
    layout = DatasetLayout(dataset)
    lines = []
    for iid in layout.annotation_ids():
        ann = read_annotation(layout.annotation(iid))
        lines.append(flat_list_line(f"../DATAdevkit/DATA2021/JPEGImages/{iid}.jpg", "../DATAdevkit/DATA2021/Calib\\tiny.xml",
                                    ann.objects))
    lines.insert(2, "x.jpg y.xml 1,2,3")  # line 3: 3 numbers instead of 29
    flat = tmp_path / "DATA2021_val.txt"
    flat.write_text("\n".join(lines) + "\n")
    r = run("data", "check", dataset, "--flat-list", flat)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "line 3" in r.stdout and "expected 29 numbers" in r.stdout
    assert "4 images" in r.stdout and "1 problems" in r.stdout


def test_a_missing_root_is_a_usage_error(tmp_path):
    r = run("data", "check", tmp_path / "nowhere")
    assert r.returncode == 2 and "dataset root not found" in r.stderr

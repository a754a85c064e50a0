"""``centerloc3d data export ROOT --to official OUT`` through the real console script."""
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

EXE = Path(sys.executable).with_name("centerloc3d")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def dataset(small_dataset) -> Path:
    return small_dataset("cliexp", 2, width=320)[1]


@pytest.fixture(scope="module")
def roll_dataset(tmp_path_factory, small_scene_yaml) -> Path:
    from simgen.dataset import generate

    folder = tmp_path_factory.mktemp("cliroll")
    text = small_scene_yaml("cliroll", width=320).replace("image_size: [320, 180]}", "image_size: [320, 180], roll: -0.02}")
    (folder / "s.yaml").write_text(text)
    generate(folder / "s.yaml", 2, folder / "data", seed=2, progress=False)
    return folder / "data"


def test_export_writes_whole_pixel_files_and_split_lists(dataset, tmp_path):
    out = tmp_path / "DATA2021"
    r = run("data", "export", dataset, "--to", "official", out, "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "exported 2 images" in r.stdout
    assert (out / "ImageSets" / "Main" / "test.txt").is_file()
    for xml in (out / "Annotations").glob("*.xml"):
        for obj in ET.parse(xml).getroot().findall("object"):
            for tag in ("bbox2d", "base_point", "veh_loc_2d"):
                [int(t) for t in obj.find(tag).text.split(" ")]
            [int(i) for x in re.findall(r"[(](.*?)[)]", obj.find("vertex2d").text) for i in x.split(", ")]
            assert obj.find("veh_angle") is not None
    again = run("data", "export", dataset, "--to", "official", out, "--no-progress")
    assert again.returncode == 0 and "0 files written" in again.stdout
    lab = run("data", "export", dataset, "--to", "official", tmp_path / "lab", "--layout", "labelimg3d", "--no-progress")
    assert lab.returncode == 0, lab.stdout + lab.stderr
    (folder,) = (tmp_path / "lab").iterdir()
    assert len(list(folder.glob("*.jpg"))) == len(list(folder.glob("*.xml"))) == 2 and len(list((folder / "calib").iterdir())) == 1


def test_a_roll_camera_is_refused_then_approximated_with_its_error_stated(roll_dataset, tmp_path):
    (calib,) = (roll_dataset / "Calib").glob("*.xml")
    r = run("data", "export", roll_dataset, "--to", "official", tmp_path / "a", "--no-progress")
    assert r.returncode == 1
    assert str(calib) in r.stderr and "field 'roll'" in r.stderr and "--nearest-paper-camera" in r.stderr
    assert not (tmp_path / "a" / "Annotations").exists()

    r = run("data", "export", roll_dataset, "--to", "official", tmp_path / "b", "--nearest-paper-camera", "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"over (\d+) labelled vertices: mean ([\d.]+) px, max ([\d.]+) px", r.stdout)
    assert m, r.stdout
    source = read_calibration(calib, (320, 180))
    exported = read_calibration(tmp_path / "b" / "Calib" / calib.name, (320, 180))
    layout = DatasetLayout(roll_dataset)
    pts = np.concatenate([o.vertex3d for i in layout.annotation_ids() for o in read_annotation(layout.annotation(i)).objects])
    h = np.c_[pts, np.ones(len(pts))]
    a, b = h @ source.P.T, h @ exported.P.T
    err = np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)
    assert int(m.group(1)) == len(pts)
    assert float(m.group(2)) == pytest.approx(err.mean(), abs=6e-4)
    assert float(m.group(3)) == pytest.approx(err.max(), abs=6e-4)

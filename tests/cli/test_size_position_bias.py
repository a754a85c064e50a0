"""scripts/size_position_bias.py: the signed along-road error of detections against labels, and the scaled scenes."""
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from centerloc3d.geometry import box_vertices, boxes_from_vertices
from centerloc3d.io.svld3d import read_annotation, with_objects, write_annotation
from centerloc3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]


def test_labels_moved_along_the_road_as_detections_give_that_error(tmp_path, script):
    """Real generated frames; their labels moved 0.6 m along the road (+y), lengthened x1.1 and scored 0.9 are the
    detections: every car within 120 m whose moved box still overlaps at 2D IoU >= 0.5 reports +0.6 m and 1.1."""
    bias = script("size_position_bias")
    frames, pred = tmp_path / "frames", tmp_path / "pred"
    subprocess.run([str(Path(sys.executable).parent / "simgen"), "generate", "--scene", str(ROOT / "scenes/demo_A.yaml"),
                    "--num", "3", "--out", str(frames), "--seed", "4", "--workers", "1", "--quiet"], check=True)
    (pred / "Annotations").mkdir(parents=True)
    n_within = 0
    for xml in sorted((frames / "Annotations").glob("*.xml")):
        truth = read_annotation(xml)
        moved = []
        for o in truth.objects:
            x, y, z, l, w, h, yaw = boxes_from_vertices(o.vertex3d[None])[0]
            v3 = box_vertices([x, y + 0.6, z], [1.1 * l, w, h], yaw)
            moved.append(dataclasses.replace(o, vertex3d=v3, extra={"score": "0.9"}))
            n_within += o.type == "Car" and y <= 120
        write_annotation(with_objects(truth, moved), pred / "Annotations" / xml.name)
    rows = np.array(bias.along_errors(frames, pred, threshold=0.5))
    assert n_within >= 5 and 0.8 * n_within <= len(rows) <= n_within
    assert np.allclose(rows[:, 2], 0.6, atol=1e-6) and np.allclose(rows[:, 3], 1.1, atol=1e-6)
    assert bias.along_errors(frames, pred, threshold=0.95) == []  # below the threshold: nothing matched


def test_the_scaled_scene_multiplies_every_carriageways_size_scale(tmp_path, script):
    bias = script("size_position_bias")
    src = tmp_path / "A_real.yaml"
    text = (ROOT / "scenes" / "B.yaml").read_text()
    src.write_text(text)
    original = load_scene(src).road.carriageways
    dst = bias.scaled_scene(src, 0.8)
    assert dst.parent == src.parent and dst.name == "A_real_size0.8.yaml"
    scaled = load_scene(dst).road.carriageways
    assert [round(c.size_scale, 9) for c in scaled] == [round(0.8 * c.size_scale, 9) for c in original]
    assert yaml.safe_load(dst.read_text())["camera"] == yaml.safe_load(text)["camera"]

"""The lift's own bias, measured on rendered silhouettes (the real renderer, exact labels)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.annotate.lift_bias import lift_errors, silhouette_rectangles, summarise

ROOT = Path(__file__).resolve().parents[2]


def test_silhouette_rectangles_of_a_hand_made_mask():
    mask = np.zeros((20, 30), np.uint16)
    mask[2:5, 3:10] = 1
    mask[10:18, 20:21] = 3  # instance 2 has no pixel
    mask[0, 0] = 7  # beyond the count: ignored
    rects = silhouette_rectangles(mask, 3)
    assert rects[0].tolist() == [3, 2, 10, 5]
    assert np.isnan(rects[1]).all()
    assert rects[2].tolist() == [20, 10, 21, 18]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, small_scene_yaml):
    """``{style: root}``: the same 5 frames (same seed, so the same traffic and sizes) with box and detailed cars."""
    from simgen.dataset import generate

    roots = {}
    for style in ("box", "detailed"):
        folder = tmp_path_factory.mktemp(f"lift_bias_{style}")
        scene = folder / "scene.yaml"
        scene.write_text(small_scene_yaml(f"lb_{style}", width=960, traffic=f"{{vehicles: [6, 9], style: {style}}}"))
        generate(scene, 5, folder / "data", seed=4, masks=True, progress=False)
        roots[style] = folder / "data"
    return roots


def test_box_cars_lift_to_their_labels_and_shaped_cars_lift_smaller_and_farther(rendered):
    box = lift_errors(rendered["box"])
    detailed = lift_errors(rendered["detailed"])
    assert len(box) >= 8 and len(detailed) >= 8
    # a box car's silhouette is its box's projection: the lift misses only by the mean-size grid of fit_scale
    # (0.02 steps, the car's own proportions are not the mean's)
    assert abs(np.median(box[:, 1])) < 0.25
    assert abs(np.median(box[:, 4]) - 1.0) < 0.08
    # a shaped car is lower and shorter than its box at the top (roof) and the bottom (bumpers above the road):
    # its lifted box is smaller and, placed to fit the smaller rectangle, farther along the road
    assert np.median(detailed[:, 4]) < np.median(box[:, 4]) - 0.03
    assert np.median(detailed[:, 1]) > np.median(box[:, 1]) + 0.05
    rows = summarise(detailed)
    assert sum(r["n"] for r in rows) == len(detailed[detailed[:, 0] < 250])


def test_the_script_prints_the_bands_and_a_root_without_masks_is_refused(rendered, tmp_path):
    run = subprocess.run([sys.executable, str(ROOT / "scripts" / "lift_bias.py"), str(rendered["detailed"])],
                         capture_output=True, text=True, check=True)
    assert "whole cars" in run.stdout and "along (m)" in run.stdout
    (tmp_path / "Annotations").mkdir()
    with pytest.raises(FileNotFoundError, match="Masks.*--masks"):
        lift_errors(tmp_path)

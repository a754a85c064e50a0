"""evaluate() on constructed datasets and write_report()'s files."""
import json
import math

import numpy as np
import pytest

from centerloc3d.metrics import evaluate, write_report

REGIONS = {"A": (120.0, 25.0), "C": (60.0, 15.0)}
SIZES = {0: (4.4, 1.8, 1.5), 2: (11.3, 2.7, 2.85)}  # Car, Bus


def make_image(rng, n, cls):
    cls = np.asarray(cls)
    dims = np.array([SIZES[c] for c in cls])
    xy = np.column_stack([np.linspace(-8, 8, n) + rng.uniform(-0.5, 0.5, n), 10.0 + 15.0 * np.arange(n)])
    boxes3d = np.column_stack([xy, dims[:, 2] / 2, dims, rng.normal(0, 0.1, n)])
    boxes2d = np.column_stack([100.0 * np.arange(n), rng.uniform(0, 500, n), np.full(n, 80.0), np.full(n, 60.0)])
    return {"boxes3d": boxes3d, "boxes2d": boxes2d, "cls": cls}


def perfect(truths, rng):
    return [{**{k: v.copy() for k, v in t.items()}, "scores": rng.uniform(0.3, 1.0, len(t["cls"]))} for t in truths]


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    truths = [make_image(rng, 3, [0, 0, 2]), make_image(rng, 4, [2, 0, 0, 0]),
              make_image(rng, 2, [0, 2]), {"boxes3d": np.zeros((0, 7)), "boxes2d": np.zeros((0, 4)), "cls": np.zeros(0, int)}]
    return truths, perfect(truths, rng), ["A", "A", "C", "C"]


def test_perfect_predictions(data):
    truths, dets, scenes = data
    res = evaluate(dets, truths, REGIONS, scenes)
    n_gt = sum(len(t["cls"]) for t in truths)
    for block in [res["overall"]] + list(res["scenes"].values()):
        for entry in list(block["classes"].values()) + [block["all"]]:
            for metric in ("AP3D@0.5", "AP3D@0.7", "AP2D@0.5", "AP2D@0.7"):
                assert entry[metric]["11point"] == pytest.approx(1.0)
                assert entry[metric]["all"] == pytest.approx(1.0)
            assert entry["P_loc"] == pytest.approx(1.0) and entry["E_loc"] == pytest.approx(0.0)
            assert entry["P_dim"] == pytest.approx(1.0) and entry["E_dim"] == pytest.approx(0.0)
    assert set(res["overall"]["classes"]) == {"Car", "Bus"}
    assert res["overall"]["all"]["n_matched"] == n_gt == res["overall"]["n_gt"] == len(res["objects"])
    assert res["scenes"]["A"]["n_gt"] == 7 and res["scenes"]["C"]["n_images"] == 2
    row = res["objects"][0]
    t = truths[row["image"]]["boxes3d"][row["gt"]]
    assert row["distance"] == pytest.approx(math.hypot(t[0], t[1]))
    assert row["iou3d"] == pytest.approx(1.0) and row["scene"] == "A"
    assert res["bev"]["image"] == 0


def test_a_shifted_prediction_by_hand(data):
    truths, dets, scenes = data
    dets = [{k: v.copy() for k, v in d.items()} for d in dets]
    truths = [{k: v.copy() for k, v in t.items()} for t in truths]
    truths[0]["boxes3d"][2, 6] = dets[0]["boxes3d"][2, 6] = 0.0  # axis-aligned, for the hand IoU
    # the bus of image 0 (scene A) moved by dx = 0.5, dy = 1.2: 3D IoU = 2.2 * 10.1 / (2 * 11.3 * 2.7 - 2.2 * 10.1) = 0.573
    dets[0]["boxes3d"][2, :2] += [0.5, 1.2]
    res = evaluate(dets, truths, REGIONS, scenes)
    row = next(r for r in res["objects"] if r["image"] == 0 and r["gt"] == 2)
    assert row["iou3d"] == pytest.approx(2.2 * 10.1 / (2 * 11.3 * 2.7 - 2.2 * 10.1))
    assert row["p_loc"] == pytest.approx(1 - (0.5 / 12.5 + 1.2 / 60))  # 0.94
    assert row["e_loc"] == pytest.approx(1.7) and (row["dx"], row["dy"]) == pytest.approx((0.5, 1.2))
    bus_a = res["scenes"]["A"]["classes"]["Bus"]
    assert bus_a["n_matched"] == 2 and bus_a["P_loc"] == pytest.approx((0.94 + 1.0) / 2)
    assert bus_a["err_x"] == pytest.approx(0.25) and bus_a["err_y"] == pytest.approx(0.6)
    assert bus_a["AP3D@0.5"]["all"] == pytest.approx(1.0)
    assert bus_a["AP3D@0.7"]["all"] < 1.0  # IoU 0.573 misses the 0.7 threshold
    assert res["scenes"]["C"]["all"]["P_loc"] == pytest.approx(1.0)  # other scene untouched


def test_one_to_one_versus_official_many_to_many(data):
    truths, dets, scenes = data
    dets = [{k: v.copy() for k, v in d.items()} for d in dets]
    dup = {k: v[:1].copy() for k, v in dets[0].items()}  # a lower-scored duplicate of image 0's first car
    dup["boxes3d"][:, 1] += 0.3
    dup["scores"][:] = 0.01
    dets[0] = {k: np.concatenate([dets[0][k], dup[k]]) for k in dets[0]}
    vo = evaluate(dets, truths, REGIONS, scenes, one_to_one=True)
    mm = evaluate(dets, truths, REGIONS, scenes, one_to_one=False)
    n_gt = vo["overall"]["n_gt"]
    assert vo["overall"]["all"]["n_matched"] == n_gt
    assert mm["overall"]["all"]["n_matched"] == n_gt + 1  # the duplicate counts against the reused truth
    assert mm["overall"]["all"]["P_loc"] < 1.0 == vo["overall"]["all"]["P_loc"]
    assert vo["overall"]["all"]["AP3D@0.5"] == mm["overall"]["all"]["AP3D@0.5"]  # AP is VOC either way
    assert not mm["settings"]["one_to_one"]


def test_validation(data):
    truths, dets, scenes = data
    with pytest.raises(ValueError, match="regions lacks"):
        evaluate(dets, truths, {"A": (120, 25)}, scenes)
    with pytest.raises(ValueError, match="> 0"):
        evaluate(dets, truths, {"A": (120, 25), "C": (60, -1)}, scenes)
    with pytest.raises(ValueError, match="one entry per image"):
        evaluate(dets, truths, REGIONS, scenes[:2])
    bad = [dict(d) for d in dets]
    bad[1]["boxes2d"] = bad[1]["boxes2d"][:, :3]
    with pytest.raises(ValueError, match=r"\(4, 3\)"):
        evaluate(bad, truths, REGIONS, scenes)


def test_write_report_writes_the_files(data, tmp_path):
    truths, dets, scenes = data
    paths = write_report(evaluate(dets, truths, REGIONS, scenes), tmp_path / "report")
    for p in paths.values():
        assert p.is_file() and p.stat().st_size > 0
    metrics = json.loads(paths["metrics.json"].read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert metrics["overall"]["all"]["AP3D@0.7"]["11point"] == pytest.approx(1.0)
    assert set(metrics["scenes"]) == {"A", "C"}
    md = paths["report.md"].read_text()
    assert "| scope | class | n_gt |" in md and "| all scenes | Car |" in md and "P_loc" in md
    assert len(paths["objects.csv"].read_text().splitlines()) == 1 + metrics["overall"]["all"]["n_matched"]
    for name in ("errors_vs_distance.png", "dimension_errors_vs_distance.png", "bev.png", "pr_curves.png"):
        assert paths[name].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_report_without_any_detection(tmp_path):
    rng = np.random.default_rng(1)
    truths = [make_image(rng, 2, [0, 0])]
    dets = [{"boxes3d": np.zeros((0, 7)), "boxes2d": np.zeros((0, 4)), "scores": np.zeros(0), "cls": np.zeros(0, int)}]
    res = evaluate(dets, truths, REGIONS, ["A"])
    assert res["overall"]["all"]["AP3D@0.5"]["all"] == 0.0 and res["overall"]["all"]["n_matched"] == 0
    assert math.isnan(res["overall"]["all"]["P_loc"])
    paths = write_report(res, tmp_path)
    assert json.loads(paths["metrics.json"].read_text())["overall"]["all"]["P_loc"] is None
    assert "–" in paths["report.md"].read_text()


def test_metrics_import_neither_torch_nor_matplotlib():
    import subprocess
    import sys

    code = "import sys, centerloc3d.metrics; bad = {'torch', 'matplotlib'} & set(sys.modules); assert not bad, bad"
    subprocess.run([sys.executable, "-c", code], check=True)

"""decode: peaks, K, threshold, letterbox inverse, back-projection, batching; annotations for LabelImg-3D."""
import numpy as np
import pytest
import torch

from centerloc3d.decode import Detections, decode, detections_to_annotation
from centerloc3d.geometry import CameraModel, backproject_points, box_vertices, project_points
from centerloc3d.io.svld3d import read_annotation, write_annotation

IN = 128
H = W = IN // 4
SRC = (1920, 1080)
CAMERA = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, SRC)
# (image, class, score, centre (m), dims (m))
OBJECTS = [
    (0, 0, 0.90, (5.0, 60.0, 0.75), (4.5, 1.8, 1.5)),
    (0, 2, 0.60, (-2.0, 110.0, 1.4), (11.0, 2.6, 2.8)),
    (0, 1, 0.05, (15.0, 60.0, 1.2), (8.0, 2.3, 2.4)),
    (1, 1, 0.80, (8.0, 80.0, 1.2), (8.0, 2.3, 2.4)),
    (1, 0, 0.30, (20.0, 50.0, 0.7), (4.2, 1.8, 1.4)),
]


def letterbox(src=SRC, dst=IN):
    s = dst / max(src)
    return np.array([[s, 0, (dst - s * src[0]) / 2], [0, s, (dst - s * src[1]) / 2], [0, 0, 1.0]])


A = letterbox()
P_IN = A @ CAMERA.P


def synthetic_outputs():
    """Head outputs with exact peaks at the objects' centroid cells; returns (outputs, truth per image)."""
    out = dict(heatmap=torch.full((2, 3, H, W), 0.01), offset=torch.zeros(2, 2, H, W),
               vertex=torch.zeros(2, 16, H, W), size=torch.ones(2, 3, H, W))
    truth = {0: [], 1: []}
    for b, c, score, centre, dims in OBJECTS:
        uv = project_points(P_IN, box_vertices(centre, dims, 0.0))
        centroid = uv.mean(0)
        x, y = (int(np.floor(v)) for v in centroid / 4)
        out["heatmap"][b, c, y, x] = score
        out["heatmap"][b, c, y, x + 1] = score * 0.9            # a neighbour: suppressed by the 3x3 NMS
        out["offset"][b, :, y, x] = torch.tensor(centroid / 4 - (x, y))
        out["vertex"][b, :, y, x] = torch.tensor(uv.reshape(-1) / IN)
        out["size"][b, :, y, x] = torch.tensor(dims)
        truth[b].append(dict(cls=c, score=score, centre=centre, dims=dims,
                             vertex2d=project_points(CAMERA.P, box_vertices(centre, dims, 0.0)),
                             centroid_in=centroid))
    for b in truth:
        truth[b].sort(key=lambda o: -o["score"])
    return out, truth


def run(**kwargs):
    out, truth = synthetic_outputs()
    P = torch.tensor(P_IN).expand(2, 3, 4)
    Ain = torch.tensor(A).expand(2, 3, 3)
    return decode(out, P, Ain, **kwargs), truth


def test_recovers_classes_scores_centroids_vertices():
    dets, truth = run()
    assert len(dets) == 2 and all(isinstance(d, Detections) for d in dets)
    for b, det in enumerate(dets):
        expect = [o for o in truth[b] if o["score"] >= 0.1]
        assert len(det) == len(expect)
        assert det.cls.tolist() == [o["cls"] for o in expect]
        np.testing.assert_allclose(det.score, [o["score"] for o in expect], rtol=1e-6)
        centroid_orig = np.stack([o["vertex2d"].mean(0) for o in expect])
        np.testing.assert_allclose(det.centroid2d, centroid_orig, atol=2e-3)
        np.testing.assert_allclose(det.vertex2d, np.stack([o["vertex2d"] for o in expect]), atol=2e-3)
        np.testing.assert_allclose(det.dims, [o["dims"] for o in expect], rtol=1e-6)
        assert det.names == [("Car", "Truck", "Bus")[o["cls"]] for o in expect]


def test_center3d_is_backprojection_at_half_height():
    dets, _ = run()
    for det in dets:
        # through the ORIGINAL camera and ORIGINAL pixels: the same point as with the input matrix
        expected = backproject_points(CAMERA.P, det.centroid2d, det.dims[:, 2] / 2)
        np.testing.assert_allclose(det.center3d, expected, atol=1e-6)
        np.testing.assert_allclose(det.center3d[:, 2], det.dims[:, 2] / 2)
        np.testing.assert_allclose(det.box3d, np.concatenate([det.center3d, det.dims, np.zeros((len(det), 1))], 1))


def test_threshold_and_K():
    dets, truth = run(score_threshold=0.02)
    assert [len(d) for d in dets] == [3, 2]
    assert dets[0].score[-1] == pytest.approx(0.05)
    dets, _ = run(K=1)
    assert [len(d) for d in dets] == [1, 1]
    assert dets[0].score[0] == pytest.approx(0.9) and dets[1].score[0] == pytest.approx(0.8)
    dets, _ = run(score_threshold=0.95)
    assert [len(d) for d in dets] == [0, 0] and dets[0].vertex2d.shape == (0, 8, 2)
    dets, _ = run(K=10 ** 6, score_threshold=0.02)    # K above the number of cells
    assert [len(d) for d in dets] == [3, 2]


def test_numpy_matrices_and_shape_errors():
    out, _ = synthetic_outputs()
    dets = decode(out, P_IN, A)                         # one (3, 4) / (3, 3) for the whole batch
    assert [len(d) for d in dets] == [2, 2]
    with pytest.raises(ValueError, match="P_input"):
        decode(out, np.zeros((3, 3, 4)), A)
    with pytest.raises(ValueError, match="class names"):
        decode(out, P_IN, A, class_names=("Car",))


def test_annotation_round_trip(tmp_path):
    dets, truth = run()
    ann = detections_to_annotation(dets[0], "/data/JPEGImages/x.jpg", "/data/Calib/A.xml", SRC)
    assert ann.size == (1920, 1080, 3) and [o.type for o in ann.objects] == ["Car", "Bus"]
    path = tmp_path / "x.xml"
    write_annotation(ann, path)
    back = read_annotation(path)
    for obj, o, i in zip(back.objects, truth[0], range(2)):
        assert obj.perspective == ("right" if o["centre"][0] >= 0 else "left")
        assert float(obj.extra["score"]) == pytest.approx(dets[0].score[i])
        np.testing.assert_allclose(obj.base_point, dets[0].vertex2d[i, 1])
        lo, hi = dets[0].vertex2d[i].min(0), dets[0].vertex2d[i].max(0)
        np.testing.assert_allclose(obj.bbox2d, [*lo, *(hi - lo)])
        np.testing.assert_allclose(obj.vertex3d, box_vertices(dets[0].center3d[i], dets[0].dims[i], 0.0), atol=1e-9)
        # the 2D centroid is the mean of the projected vertices, not the projected 3D centre: the paper's
        # back-projection of it misses the true centre by a perspective bias (0.23 m for the bus at 110 m)
        np.testing.assert_allclose(obj.vertex3d, box_vertices(o["centre"], o["dims"], 0.0), atol=0.3)


def test_one_class_per_peak_keeps_only_the_best_class_of_a_cell():
    """A truck that also scores 0.5 as a bus at its own cell: per-class peaks give two detections (truck
    0.8, bus 0.5, same place); ``one_class_per_peak`` gives the truck alone, and everything else as before."""
    out, truth = synthetic_outputs()
    b, truck = 1, next(o for o in truth[1] if o["cls"] == 1)
    x, y = (int(np.floor(v)) for v in truck["centroid_in"] / 4)
    out["heatmap"][b, 2, y, x] = 0.5
    P, Ain = torch.tensor(P_IN).expand(2, 3, 4), torch.tensor(A).expand(2, 3, 3)
    plain = decode(out, P, Ain, score_threshold=0.1)
    single = decode(out, P, Ain, score_threshold=0.1, one_class_per_peak=True)
    np.testing.assert_allclose(plain[b].score, [0.8, 0.5, 0.3], atol=1e-6)
    np.testing.assert_array_equal(plain[b].cls, [1, 2, 0])
    np.testing.assert_allclose(plain[b].centroid2d[0], plain[b].centroid2d[1])  # one place, two classes
    np.testing.assert_allclose(single[b].score, [0.8, 0.3], atol=1e-6)
    np.testing.assert_array_equal(single[b].cls, [1, 0])
    np.testing.assert_allclose(single[b].box3d, plain[b].box3d[[0, 2]])
    for name in ("cls", "score", "box3d", "vertex2d"):  # the image without a conflict is unchanged
        np.testing.assert_allclose(getattr(single[0], name), getattr(plain[0], name))

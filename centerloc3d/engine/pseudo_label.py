"""Pseudo-labels: confident detections on unlabelled real frames that pass geometric checks.

``centerloc3d pseudo-label --checkpoint C ROOT --out OUT`` runs the prediction
path (:func:`centerloc3d.engine.predict.predict`) over the frames and keeps,
per frame, only the detections that pass :class:`PseudoLabelChecks`:

- ``score``: the peak's score is at least ``score_threshold``;
- ``size``: each of ``(l, w, h)`` lies within its type's prior range
  (:data:`vehicle_meshes.types.SIZE_PRIORS`, measured on real labels), widened
  by ``size_tolerance`` and, with a scene's ``road``, times the factors the scene
  draws its vehicles at on the detection's carriageway (its ``size_scale`` and
  the traffic's ``size_jitter``: a model trained on that scene decodes the
  sizes vehicles there appear at, e.g. 0.8x on scene A_real's far side);
- ``camera``: the box is consistent with the camera: the network's eight
  regressed vertices lie on average within ``max_reprojection`` (a fraction of
  the 2D box's diagonal) of the projection of its 3D box;
- ``road``: its base point is on the road (the road mask, and/or inside the
  scene's road extent across and its region along);
- ``overlap``: its footprint overlaps no kept, higher-scored footprint by more
  than ``max_overlap`` (IoU on the ground).

The output is an SVLD-3D root (JPEGImages, Annotations, Calib, pictures) that
the trainer reads like any other source (split ``all``: the frames with at
least one pseudo-label), mixed with synthetic frames by weight;
``pseudo_labels.json`` counts what each check removed.

A detection the checks remove is not thereby no vehicle: trained on as
background it teaches the model to unsee what it half saw (on scene A's real
frames the round-0 model found the far side's cars at 0.37-0.39, the size check
removed them, and after the round they scored 0.12-0.17). With
``ignore_threshold`` below ``score_threshold``, every removed detection scoring
at least ``ignore_threshold`` (save the ``overlap`` ones, duplicates of a kept
label) becomes an ignore region of its frame: its vertices' enclosing
rectangle, written as ``<ignore_region>`` (:attr:`~centerloc3d.io.svld3d.Annotation.ignore`),
where the heatmap loss counts no negative.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..geometry import project_points

CHECKS = ("score", "size", "camera", "road", "overlap")
IGNORED_CHECKS = ("score", "size", "camera", "road")  # removed by these (and scoring >= ignore_threshold): ignored


@dataclass
class PseudoLabelChecks:
    """The geometric checks of a pseudo-label (see the module's docstring).

    Args:
        score_threshold: least peak score kept.
        size_tolerance: the type's prior range ``[low, high]`` widened to ``[low (1 - t), high (1 + t)]``.
        max_reprojection: largest mean distance between regressed and projected vertices, as a fraction of
            the 2D box's diagonal.
        road_mask: ``(H, W)`` bool (True = road) at the frames' size, or None.
        road_x: ``(x_min, x_max)`` (m) across the road, or None.
        road_y: ``(y_min, y_max)`` (m) along the road, or None.
        max_overlap: largest ground-footprint IoU with a kept, higher-scored detection.
        road: a scene's :class:`~centerloc3d.scene.RoadSection`, or None: each detection's prior range times the
            factors that scene draws sizes at on its carriageway (:meth:`~centerloc3d.scene.RoadSection.carriageway_at`
            its x): ``[low_prior s (1 - j) (1 - t), high_prior s (1 + j) (1 + t)]``, s its ``size_scale``;
            None: the prior's range alone.
        size_jitter: ``j``, the scene's ``traffic.size_jitter`` (with ``road``).
        ignore_threshold: least score of a removed detection that becomes an ignore region of its frame
            (:attr:`ignored`); None: none (removed detections are background, as before).

    Attributes:
        ignored: ``{frame name: [(x0, y0, x1, y1), ...]}`` (px), the ignore regions found so far.
    """

    score_threshold: float = 0.5
    size_tolerance: float = 0.1
    max_reprojection: float = 0.15
    road_mask: np.ndarray | None = None
    road_x: tuple[float, float] | None = None
    road_y: tuple[float, float] | None = None
    max_overlap: float = 0.3
    road: object = None
    size_jitter: float = 0.0
    ignore_threshold: float | None = None
    removed: dict = field(default_factory=lambda: {c: 0 for c in CHECKS})
    kept: int = 0
    ignored: dict = field(default_factory=dict)

    def __post_init__(self):
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(f"score_threshold must lie in [0, 1], got {self.score_threshold}")
        for name in ("size_tolerance", "max_reprojection", "max_overlap"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
        if self.ignore_threshold is not None and not 0.0 <= self.ignore_threshold <= self.score_threshold:
            raise ValueError(f"ignore_threshold must lie in [0, score_threshold = {self.score_threshold}], "
                             f"got {self.ignore_threshold}")
        if not 0.0 <= self.size_jitter < 1.0:
            raise ValueError(f"size_jitter must lie in [0, 1), got {self.size_jitter}")

    def failures(self, det, P: np.ndarray) -> list[str | None]:
        """The first check each detection of ``det`` fails (None: kept), in :data:`CHECKS` order.

        Args:
            det: :class:`~centerloc3d.decode.Detections` of one frame (original pixels).
            P: ``(3, 4)`` camera matrix of that frame.
        """
        from vehicle_meshes.types import SIZE_PRIORS

        n = len(det)
        verdict: list[str | None] = [None] * n
        if n == 0:
            return verdict
        t = self.size_tolerance
        low = np.array([[p.low * (1 - t) for p in SIZE_PRIORS[name]] for name in det.names])
        high = np.array([[p.high * (1 + t) for p in SIZE_PRIORS[name]] for name in det.names])
        factors = self.factors_at(det.center3d[:, 0])                                  # (N, 2) low, high
        low, high = low * factors[:, :1], high * factors[:, 1:]
        size_ok = np.all((det.dims >= low) & (det.dims <= high), axis=1)
        projected = det.projected_vertices(P)
        diag = np.linalg.norm(det.vertex2d.max(1) - det.vertex2d.min(1), axis=1)
        error = np.linalg.norm(projected - det.vertex2d, axis=2).mean(1) / np.maximum(diag, 1e-9)
        camera_ok = np.isfinite(error) & (error <= self.max_reprojection)
        road_ok = self._on_road(det.center3d[:, :2], P)
        boxes = np.concatenate([det.center3d[:, :2] - det.dims[:, [1, 0]] / 2,  # yaw 0: footprints are axis-aligned
                                det.center3d[:, :2] + det.dims[:, [1, 0]] / 2], 1)  # (x0, y0, x1, y1), x across = w
        kept: list[int] = []
        for i in np.argsort(-det.score, kind="stable"):
            checks = (det.score[i] >= self.score_threshold, size_ok[i], camera_ok[i], road_ok[i])
            failed = next((name for name, ok in zip(CHECKS, checks) if not ok), None)
            if failed is None and kept and _footprint_iou(boxes[i], boxes[kept]).max() > self.max_overlap:
                failed = "overlap"
            verdict[i] = failed
            if failed is None:
                kept.append(int(i))
        return verdict

    def factors_at(self, x: np.ndarray) -> np.ndarray:
        """``(N, 2)`` the ``(low, high)`` size factors at each ``x (N,)`` (m): ``size_scale (1 -+ size_jitter)`` of
        ``road``'s carriageway there; ones without ``road``."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if self.road is None:
            return np.ones((len(x), 2))
        scale = np.array([self.road.carriageway_at(float(v)).size_scale for v in x], dtype=np.float64)
        return scale[:, None] * np.array([1.0 - self.size_jitter, 1.0 + self.size_jitter])

    def _on_road(self, ground_xy: np.ndarray, P: np.ndarray) -> np.ndarray:
        ok = np.ones(len(ground_xy), dtype=bool)
        if self.road_x is not None:
            ok &= (ground_xy[:, 0] >= self.road_x[0]) & (ground_xy[:, 0] <= self.road_x[1])
        if self.road_y is not None:
            ok &= (ground_xy[:, 1] >= self.road_y[0]) & (ground_xy[:, 1] <= self.road_y[1])
        if self.road_mask is not None:
            uv = np.rint(project_points(P, np.concatenate([ground_xy, np.zeros((len(ground_xy), 1))], 1))).astype(int)
            h, w = self.road_mask.shape
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
            on = np.zeros(len(uv), dtype=bool)
            on[inside] = self.road_mask[uv[inside, 1], uv[inside, 0]]
            ok &= on
        return ok

    def __call__(self, det, cam, frame):
        """The detections of ``det`` that pass every check (a filter for :func:`~centerloc3d.engine.predict.predict`)."""
        if self.road_mask is not None and self.road_mask.shape != frame.image.shape[:2]:
            raise ValueError(f"{frame.name}: the road mask is {self.road_mask.shape[1]}x{self.road_mask.shape[0]}, "
                             f"the frame {frame.image.shape[1]}x{frame.image.shape[0]}")
        verdict = self.failures(det, cam.P)
        for i, v in enumerate(verdict):
            if v is None:
                self.kept += 1
                continue
            self.removed[v] += 1
            if self.ignore_threshold is not None and v in IGNORED_CHECKS and det.score[i] >= self.ignore_threshold:
                lo, hi = det.vertex2d[i].min(0), det.vertex2d[i].max(0)
                self.ignored.setdefault(frame.name, []).append((*lo.tolist(), *hi.tolist()))
        return det.select(np.array([v is None for v in verdict], dtype=bool))


def _footprint_iou(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """IoU of one axis-aligned ground rectangle ``(4,)`` ``(x0, y0, x1, y1)`` with ``others (M, 4)``."""
    w = np.clip(np.minimum(box[2], others[:, 2]) - np.maximum(box[0], others[:, 0]), 0, None)
    h = np.clip(np.minimum(box[3], others[:, 3]) - np.maximum(box[1], others[:, 1]), 0, None)
    inter = w * h
    area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])  # noqa: E731
    return inter / np.maximum(area(box) + area(others) - inter, 1e-12)


def pseudo_label(checkpoint, input_path, out_dir, checks: PseudoLabelChecks, calib=None, scene=None, ground=None,
                 progress: bool = True, K: int | None = None) -> dict:
    """Pseudo-labels of the frames of ``input_path`` (an image, a folder or a video) under ``out_dir``.

    The detections are decoded at the checks' score threshold (their ``ignore_threshold`` when set), filtered by
    ``checks`` and written as an SVLD-3D root (see
    :func:`~centerloc3d.engine.predict.predict`), each frame's ignore regions added to its annotation; returns
    (and writes to ``out_dir/pseudo_labels.json``) the counts: frames, kept labels, per check
    the detections it removed, ignore regions, and the settings. ``calib``, ``scene``,
    ``ground``: the frames' camera, as for :func:`~centerloc3d.engine.predict.predict`.
    """
    from ..io.files import write_bytes_atomic
    from ..io.svld3d import read_annotation, write_annotation
    from .predict import predict

    out = Path(out_dir)
    threshold = checks.score_threshold if checks.ignore_threshold is None else checks.ignore_threshold
    result = predict(checkpoint, input_path, out, calib=calib, scene=scene, ground=ground, progress=progress, K=K,
                     score_threshold=threshold, video_out=False, select=checks,
                     max_distance=False)  # every detection: the checks (road, region) decide, not the reporting range
    for name, rects in checks.ignored.items():
        path = out / "Annotations" / f"{name}.xml"
        write_annotation(replace(read_annotation(path), ignore=np.array(rects, dtype=np.float64)), path)
    # the training list: frames with at least one pseudo-label (a frame without any teaches only "no vehicle here")
    labelled = sorted(f.stem for f in (out / "Annotations").glob("*.xml") if read_annotation(f).objects)
    write_bytes_atomic(out / "ImageSets" / "Main" / "all.txt", "".join(f"{n}\n" for n in labelled).encode())
    report = {"frames": result.frames, "labelled_frames": len(labelled), "kept": checks.kept, "removed": dict(checks.removed),
              "ignore_regions": sum(len(r) for r in checks.ignored.values()),
              "settings": {"score_threshold": checks.score_threshold, "size_tolerance": checks.size_tolerance,
                           "max_reprojection": checks.max_reprojection, "max_overlap": checks.max_overlap,
                           "ignore_threshold": checks.ignore_threshold, "scene_sizes": checks.road is not None,
                           "size_jitter": checks.size_jitter,
                           "road_mask": checks.road_mask is not None, "road_x": checks.road_x, "road_y": checks.road_y},
              "checkpoint": str(checkpoint)}
    write_bytes_atomic(Path(out_dir) / "pseudo_labels.json", (json.dumps(report, indent=2) + "\n").encode())
    return report

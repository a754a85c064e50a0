"""The annotation tool's data side: the frames of an SVLD-3D root, their cameras, editor boxes and saving.

No web framework here: :mod:`centerloc3d.annotate.server` wraps this in HTTP.

An editor box is what the page edits: ``{type, x, y, l, w, h, yaw, perspective, extra, angle}``
with ``(x, y)`` the world position (m) on the road (z = 0) of vertex 1, the
base point (docs/architecture.md, "One box and one vertex order"), ``yaw`` in
radians taken modulo pi into ``(-pi/2, pi/2]`` (a box and the same box turned
by pi are one box), ``angle`` the file's ``veh_angle`` kept while the box is not
turned (None: ``180 + yaw`` in degrees). The saved label is computed here from the camera, never
from what the page drew: ``vertex3d`` from :func:`~centerloc3d.geometry.box_vertices`,
``vertex2d`` its projection, ``veh_loc_2d`` the projection of the 3D centre
(:func:`~centerloc3d.geometry.projected_center`), ``bbox2d`` the enclosing
rectangle clipped to the image, ``base_point`` = vertex 1's projection.
"""
from __future__ import annotations

import math
import re
import threading
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..constants import CLASS_NAMES
from ..geometry import (
    PERSPECTIVES,
    CameraModel,
    box_2d,
    box_from_base_point,
    box_vertices,
    boxes_from_vertices,
    project_points,
    projected_center,
)
from ..io.files import DataFormatError, resolve_in_root, write_bytes_atomic
from ..io.svld3d import ANNOTATIONS, CALIB, IMAGES, Annotation, ObjectLabel, read_annotation, read_calibration, write_annotation

IMAGE_EXTS = (".jpg", ".jpeg", ".png")
#: tags of a label that describe its pixels or its detector and are dropped once the box is edited
STALE_AFTER_EDIT = ("score", "visibility", "truncation")
GRID_SPACING_M = 5.0
GRID_MAX_M = 150.0
_TAG = re.compile(r"[A-Za-z_][\w.-]*")


class AnnotateError(ValueError):
    """A problem the page shows the user as it is (a bad folder, a bad frame, a path outside the root)."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def size_priors() -> dict[str, list[float]]:
    """``{type: [l, w, h]}``: the means of the size priors (vehicle_meshes/types.py, measured on real labels)."""
    from vehicle_meshes.types import SIZE_PRIORS

    return {t: [float(p.mean) for p in SIZE_PRIORS[t]] for t in CLASS_NAMES}


def normalize_box_yaw(yaw: float) -> float:
    """``yaw`` modulo pi in ``(-pi/2, pi/2]``."""
    y = math.fmod(float(yaw), math.pi)
    if y <= -math.pi / 2:
        y += math.pi
    elif y > math.pi / 2:
        y -= math.pi
    return y


def box_axes(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Length axis ``a`` and right axis ``r`` of a box with ``yaw`` in ``(-pi/2, pi/2]`` (``a = +y, r = +x`` at 0)."""
    a = np.array([-math.sin(yaw), math.cos(yaw)])
    return a, np.array([a[1], -a[0]])


# --------------------------------------------------------------------------- editor box <-> label
def check_box(box: dict, index: int = 0) -> dict:
    """A validated, normalised copy of an editor box (ValueError naming the object and the field)."""
    where = f"object {index}"
    if not isinstance(box, dict):
        raise ValueError(f"{where}: expected an object with type, x, y, l, w, h, yaw, perspective")
    kind = box.get("type")
    if kind not in CLASS_NAMES:
        raise ValueError(f"{where}: type must be one of {', '.join(CLASS_NAMES)}, got {kind!r}")
    if box.get("perspective") not in PERSPECTIVES:
        raise ValueError(f"{where}: perspective must be 'left' or 'right', got {box.get('perspective')!r}")
    out = {"type": kind, "perspective": box["perspective"]}
    for name in ("x", "y", "l", "w", "h", "yaw"):
        value = box.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where}: {name} must be a finite number, got {value!r}")
        out[name] = float(value)
    for name in ("l", "w", "h"):
        if out[name] <= 0:
            raise ValueError(f"{where}: {name} must be > 0 m, got {out[name]}")
    out["yaw"] = normalize_box_yaw(out["yaw"])
    extra = box.get("extra") or {}
    if not isinstance(extra, dict) or not all(isinstance(k, str) and _TAG.fullmatch(k) for k in extra):
        raise ValueError(f"{where}: extra must map XML tag names to values")
    out["extra"] = {k: str(v) for k, v in extra.items()}
    angle = box.get("angle")
    if angle is not None and (isinstance(angle, bool) or not isinstance(angle, (int, float)) or not math.isfinite(angle)):
        raise ValueError(f"{where}: angle (veh_angle, degrees) must be a finite number or absent, got {angle!r}")
    out["angle"] = None if angle is None else float(angle)
    return out


def box_world_vertices(box: dict) -> np.ndarray:
    """``(8, 3)`` world vertices (m) of a checked editor box, standing on the road, in the official order."""
    sign = 1.0 if box["perspective"] == "right" else -1.0
    a, r = box_axes(box["yaw"])
    v1 = np.array([box["x"], box["y"]])
    centre = v1 - sign * 0.5 * box["w"] * r + 0.5 * box["l"] * a
    verts = box_vertices([centre[0], centre[1], 0.5 * box["h"]], [box["l"], box["w"], box["h"]], box["yaw"], box["perspective"])
    assert np.allclose(verts[1, :2], v1, atol=1e-9), "vertex 1 must be the base point"
    return verts


def label_from_box(camera: CameraModel, box: dict, index: int = 0) -> ObjectLabel:
    """The official label of an editor box seen by ``camera`` (every 2D value exact, from the camera)."""
    from ..io.official_export import veh_angle

    box = check_box(box, index)
    v3 = box_world_vertices(box)
    v2, depth = project_points(camera.P, v3, return_depth=True)
    if np.any(depth * np.sign(np.linalg.det(camera.P[:, :3])) <= 0):
        raise ValueError(f"object {index} ({box['type']}): part of the box is behind the camera; move it in front of it")
    label = ObjectLabel(type=box["type"], bbox2d=box_2d(v2, camera.image_size), vertex2d=v2,
                        dims=np.array([box["l"], box["w"], box["h"]]), perspective=box["perspective"],
                        base_point=v2[1].copy(), vertex3d=v3, centroid2d=projected_center(camera.P, v3),
                        angle=None, extra=dict(box["extra"]))
    # the file's own veh_angle while the page did not turn the box (LabelImg-3D's is not a function of vertex3d),
    # else 180 + yaw in degrees (180.0 for a box along the road, as on real labels)
    label.angle = box["angle"] if box["angle"] is not None else veh_angle(label)
    return label


def box_from_label(camera: CameraModel, label: ObjectLabel) -> dict:
    """The editor box of a label: from its ``vertex3d`` (put on the road), else its base point and size (yaw 0)."""
    if label.vertex3d is not None:
        x, y, _, l, w, h, yaw = boxes_from_vertices(label.vertex3d)
        v1 = np.asarray(label.vertex3d[1][:2], dtype=np.float64)
    else:
        l, w, h = (float(d) for d in label.dims)
        yaw = 0.0
        v1 = box_from_base_point(camera, label.base_point, label.dims, label.perspective, 0.0)[1, :2]
    return {"type": label.type, "x": float(v1[0]), "y": float(v1[1]), "l": float(l), "w": float(w), "h": float(h),
            "yaw": normalize_box_yaw(float(yaw)), "perspective": label.perspective,
            "extra": {k: str(v) for k, v in label.extra.items()}, "angle": label.angle}


# --------------------------------------------------------------------------- drawing aids
def horizon_segment(camera: CameraModel) -> list[list[float]] | None:
    """The horizon clipped to the image as ``[[u0, v0], [u1, v1]]``, or None when it does not cross the image."""
    a, b, c = camera.horizon()
    w, h = camera.image_size
    points = []
    if abs(b) > 1e-12:
        for u in (-0.5, w - 0.5):
            v = -(a * u + c) / b
            if -0.5 <= v <= h - 0.5:
                points.append([u, v])
    if abs(a) > 1e-12:
        for v in (-0.5, h - 0.5):
            u = -(b * v + c) / a
            if -0.5 <= u <= w - 0.5:
                points.append([u, v])
    if len(points) < 2:
        return None
    points.sort()
    return [points[0], points[-1]]


def road_grid(camera: CameraModel, spacing: float = GRID_SPACING_M, far: float = GRID_MAX_M) -> dict:
    """Lines of a metric grid on the road (z = 0) seen by ``camera``, as image polylines.

    The visible extent comes from back-projecting a lattice of pixels onto the
    road; lines of constant x and constant y every ``spacing`` metres, at most
    ``far`` metres from the camera's foot, sampled finely so the perspective is
    right; points behind the camera are cut out of the polylines.
    Returns ``{"lines": [{"axis": "x"|"y", "value": m, "points": [[u, v], ...], "anchor": [u, v] | None}],
    "spacing": m}`` (``anchor``: where a y line's distance is written).
    """
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, 17), np.linspace(0, h - 1, 17))
    world, ok = camera.backproject(np.stack([uu.ravel(), vv.ravel()], 1), 0.0, return_mask=True)
    world = world[ok]
    world = world[np.all(np.abs(world[:, :2]) <= far, axis=1)]
    if len(world) == 0:
        return {"lines": [], "spacing": spacing}
    lo = np.floor(world[:, :2].min(0) / spacing) * spacing
    hi = np.ceil(world[:, :2].max(0) / spacing) * spacing
    sign = np.sign(np.linalg.det(camera.P[:, :3]))
    lines = []
    for axis, (fixed_lo, fixed_hi), (run_lo, run_hi) in (("x", (lo[0], hi[0]), (lo[1], hi[1])),
                                                          ("y", (lo[1], hi[1]), (lo[0], hi[0]))):
        for value in np.arange(fixed_lo, fixed_hi + spacing / 2, spacing):
            t = np.linspace(run_lo, run_hi, 64)
            pts = np.stack([np.full_like(t, value), t, np.zeros_like(t)], 1) if axis == "x" else \
                np.stack([t, np.full_like(t, value), np.zeros_like(t)], 1)
            uv, s = project_points(camera.P, pts, return_depth=True)
            keep = s * sign > 1e-6
            if keep.sum() >= 2:
                line = {"axis": axis, "value": float(value), "points": np.round(uv[keep], 2).tolist(), "anchor": None}
                if axis == "y":  # where its distance is written: on the line x = 0 (or the nearest visible x)
                    at, s_at = project_points(camera.P, np.array([[min(max(0.0, run_lo), run_hi), value, 0.0]]),
                                              return_depth=True)
                    if s_at[0] * sign > 1e-6:
                        line["anchor"] = np.round(at[0], 2).tolist()
                lines.append(line)
    return {"lines": lines, "spacing": spacing}


# --------------------------------------------------------------------------- the folder
@dataclass
class Frame:
    """One image of the root: its id, image file and annotation file (which may not exist yet)."""

    id: str
    image: Path
    annotation: Path


class Store:
    """The frames of one SVLD-3D root and everything the page asks of them.

    Every path it opens is inside ``root`` (symbolic links resolved); frame ids
    are looked up in the scanned list, never joined to a path.
    """

    def __init__(self, root, checkpoint=None, score_threshold: float | None = None, K: int | None = None):
        self.root = Path(root).resolve()
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.score_threshold, self.K = score_threshold, K
        self._predictor = None
        self._lock = threading.Lock()
        self.problem: str | None = None
        self.frames: list[Frame] = []
        try:
            self.frames = self._scan()
        except AnnotateError as exc:
            self.problem = str(exc)

    # ------------------------------------------------------------------ scanning
    def _scan(self) -> list[Frame]:
        if not self.root.is_dir():
            raise AnnotateError(f"{self.root} is not a folder")
        images = self.root / IMAGES
        if not images.is_dir():
            raise AnnotateError(f"{self.root} is not an SVLD-3D folder: it has no {IMAGES}/ folder of frames "
                                f"(expected {IMAGES}/, {ANNOTATIONS}/ and {CALIB}/)")
        calib = self.root / CALIB
        if not calib.is_dir() or not any(calib.glob("*.xml")):
            raise AnnotateError(f"{self.root} has no calibration: {CALIB}/ holds no .xml file (the camera of the frames)")
        frames, seen = [], set()
        for path in sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file()):
            if path.stem in seen:
                continue
            seen.add(path.stem)
            frames.append(Frame(path.stem, path, self.root / ANNOTATIONS / f"{path.stem}.xml"))
        if not frames:
            raise AnnotateError(f"{images} holds no image ({', '.join(IMAGE_EXTS)})")
        return frames

    def frame(self, frame_id: str) -> Frame:
        for f in self.frames:
            if f.id == frame_id:
                return f
        raise AnnotateError(f"no frame {frame_id!r} in {self.root / IMAGES}", status=404)

    def inside(self, path: Path) -> Path:
        """``path`` resolved, or AnnotateError (403) when it lies outside the root."""
        resolved = Path(path).resolve()
        if self.root != resolved and self.root not in resolved.parents:
            raise AnnotateError(f"refused: {path} lies outside the annotated folder {self.root}", status=403)
        return resolved

    def image_path(self, frame_id: str) -> Path:
        return self.inside(self.frame(frame_id).image)

    # ------------------------------------------------------------------ cameras and annotations
    def _calibration_file(self, frame: Frame, annotation: Annotation | None) -> Path:
        if annotation is not None:
            return self.inside(resolve_in_root(annotation.calibfile, self.root, CALIB, source=annotation.path, field="calibfile"))
        files = sorted((self.root / CALIB).glob("*.xml"))
        for candidate in files:
            if candidate.stem == frame.id:
                return self.inside(candidate)
        prefixed = [c for c in files if frame.id.startswith(c.stem)]
        if prefixed:
            return self.inside(max(prefixed, key=lambda c: len(c.stem)))
        if len(files) == 1:
            return self.inside(files[0])
        raise AnnotateError(f"frame {frame.id}: no annotation names its calibration and {CALIB}/ holds {len(files)} "
                            f"files, none named after the frame (name one {frame.id}.xml, or a prefix of the frame name)")

    def load(self, frame_id: str) -> tuple[Frame, Annotation | None, CameraModel, Path]:
        """``(frame, annotation or None, camera, calibration file)``; data errors become AnnotateError."""
        frame = self.frame(frame_id)
        try:
            annotation = read_annotation(self.inside(frame.annotation)) if frame.annotation.is_file() else None
            size = self.image_size(frame)
            calib = self._calibration_file(frame, annotation)
            if not calib.is_file():
                raise AnnotateError(f"frame {frame.id}: calibration file {calib} not found")
            camera = read_calibration(calib, size)
        except (DataFormatError, OSError) as exc:
            raise AnnotateError(f"frame {frame.id}: {exc}") from None
        if annotation is not None and tuple(annotation.size[:2]) != size:
            raise AnnotateError(f"frame {frame.id}: {frame.annotation.name} records size {annotation.size[:2]} but the "
                                f"image is {size}")
        return frame, annotation, camera, calib

    def image_size(self, frame: Frame) -> tuple[int, int]:
        from PIL import Image

        try:
            with Image.open(self.inside(frame.image)) as im:
                return im.size
        except OSError as exc:
            raise AnnotateError(f"frame {frame.id}: {frame.image.name} is not a readable image ({exc})") from None

    def frame_payload(self, frame_id: str) -> dict:
        """What the page needs to show and edit a frame: camera matrix, horizon, grid and boxes."""
        frame, annotation, camera, calib = self.load(frame_id)
        boxes, source, warning = [], "new", None
        if annotation is not None:
            try:
                boxes = [box_from_label(camera, o) for o in annotation.objects]
            except ValueError as exc:
                raise AnnotateError(f"frame {frame.id}: {frame.annotation.name}: {exc}") from None
            source = "saved"
            off = [i for i, (o, b) in enumerate(zip(annotation.objects, boxes)) if o.vertex3d is not None
                   and np.abs(box_world_vertices(check_box(b, i))[:4, :2] - o.vertex3d[:4, :2]).max() > 0.01]
            if off:  # hand-made vertices that are no box on the road in the official order
                warning = (f"{frame.annotation.name}: the vertex3d of object(s) {off} is not a box standing on the "
                           "road in the official vertex order; it is shown (and saved) as the nearest such box")
        elif self.checkpoint is not None:
            try:
                boxes, source = self.predict_boxes(frame_id), "predicted"
            except AnnotateError as exc:  # the frame still opens, to be labelled by hand
                warning = f"no pre-annotation: {exc}"
        return {"id": frame.id, "image_size": list(camera.image_size), "P": camera.P.tolist(),
                "calibration": calib.relative_to(self.root).as_posix(), "horizon": horizon_segment(camera),
                "grid": road_grid(camera), "boxes": boxes, "source": source, "warning": warning}

    # ------------------------------------------------------------------ pre-annotation
    def predictor(self):
        if self.checkpoint is None:
            raise AnnotateError("no checkpoint: start the tool with --checkpoint CKPT to pre-annotate")
        with self._lock:
            if self._predictor is None:
                import pickle

                from ..engine.inference import Predictor

                try:
                    self._predictor = Predictor.from_checkpoint(self.checkpoint, device="cpu",
                                                                score_threshold=self.score_threshold, K=self.K,
                                                                max_distance=False)  # every box: the labeller decides
                except (ValueError, OSError, RuntimeError, KeyError, pickle.UnpicklingError) as exc:
                    raise AnnotateError(f"checkpoint {self.checkpoint}: cannot be loaded ({exc})") from None
            return self._predictor

    def predict_boxes(self, frame_id: str) -> list[dict]:
        """Editor boxes of the checkpoint's detections on a frame (the predict path: Predictor, then its labels)."""
        import cv2

        from ..decode import detections_to_annotation

        frame, _, camera, _ = self.load(frame_id)
        bgr = cv2.imread(str(self.inside(frame.image)), cv2.IMREAD_COLOR)
        if bgr is None:
            raise AnnotateError(f"frame {frame.id}: {frame.image.name} is not a readable image")
        predictor = self.predictor()
        with self._lock:  # one network call at a time
            det = predictor([np.ascontiguousarray(bgr[..., ::-1])], [camera.P])[0]
        ann = detections_to_annotation(det, frame.image.name, "calib.xml", camera.image_size, camera.P)
        return [box_from_label(camera, o) for o in ann.objects]

    # ------------------------------------------------------------------ saving and progress
    def save(self, frame_id: str, boxes: list) -> dict:
        """Write the frame's official XML atomically; the previous file, if any, is kept as ``{id}.xml.bak``."""
        if not isinstance(boxes, list):
            raise AnnotateError("expected a list of boxes")
        frame, annotation, camera, calib = self.load(frame_id)
        try:
            objects = [label_from_box(camera, b, i) for i, b in enumerate(boxes)]
        except ValueError as exc:
            raise AnnotateError(f"frame {frame.id}: not saved: {exc}") from None
        if annotation is None:
            annotation = Annotation(filename=f"{IMAGES}/{frame.image.name}", calibfile=f"{CALIB}/{calib.name}",
                                    size=(*camera.image_size, 3), objects=[])
        annotation = Annotation(filename=annotation.filename, calibfile=annotation.calibfile,
                                size=annotation.size, objects=objects, ignore=annotation.ignore)  # regions kept
        target = self.inside(frame.annotation)
        backup = None
        if target.is_file():
            backup = target.with_name(target.name + ".bak")
            write_bytes_atomic(backup, target.read_bytes())
        write_annotation(annotation, target)
        return {"saved": target.relative_to(self.root).as_posix(), "objects": len(objects),
                "backup": None if backup is None else backup.relative_to(self.root).as_posix()}

    def progress(self) -> dict:
        """Frames with a saved annotation and the saved objects of each type (unreadable files listed apart)."""
        per_type, done, unreadable = Counter({t: 0 for t in CLASS_NAMES}), [], []
        for frame in self.frames:
            if not frame.annotation.is_file():
                continue
            try:
                ann = read_annotation(self.inside(frame.annotation))
            except (DataFormatError, OSError, AnnotateError) as exc:
                unreadable.append({"id": frame.id, "error": str(exc)})
                continue
            done.append(frame.id)
            per_type.update(o.type for o in ann.objects)
        return {"frames": len(self.frames), "done": len(done), "done_ids": done, "objects": dict(per_type),
                "unreadable": unreadable}

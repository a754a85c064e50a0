"""SVLD-3D -> KITTI layout with Rope3D's ground planes.

Writes ``OUT/training/{label_2,calib,denorm,image_2}/{id}`` and
``OUT/ImageSets/{split}.txt``. Each camera ``P`` (world -> image) is split
as ``P ∝ K [R | t]`` (:func:`centerloc3d.geometry.road_frame.decompose_camera`):
camera coordinates are ``R X + t`` (origin at the projection centre),
``P2 = [K | 0]`` (also written as P0, P1, P3; identity R0_rect and
Tr_velo_to_cam), the road ``z = 0`` becomes ``denorm/{id}.txt``. Boxes follow
Rope3D's convention (upright on the denorm plane,
:mod:`centerloc3d.geometry.kitti_boxes`); a reader that ignores ``denorm``
takes them upright along camera -y, off by the camera's tilt. Images are
copied as they are (JPEG, ``image_2/{id}.jpg``).

Per object: ``bbox2d`` gives ``x1 y1 x2 y2``; ``type`` is the extra tag
``source_type`` when it maps to the same class, else the SVLD-3D type; the
heading is the extra tag ``yaw`` when it agrees with the vertices (modulo
pi), else the vertices' (``(-pi/2, pi/2]``: heading away from the camera);
``truncated`` from the extra tag ``truncation``, else the share of the
projected box's rectangle outside the image; ``occluded`` from the extra tag
``occluded``, else from ``visibility`` (>= 0.999: 0, >= 0.5: 1, else 2),
else 0 (SVLD-3D does not record occlusion); ``alpha`` = ``ry - atan2(x, z)``.
An object without ``vertex3d`` is rebuilt from its base point, dimensions,
perspective and ``veh_angle`` (yaw = veh_angle - 180 degrees).
"""
from __future__ import annotations

import math
import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import box_from_base_point, boxes_from_vertices, project_points
from ..geometry.kitti_boxes import kitti_corners, observation_angle, world_to_kitti
from ..geometry.road_frame import RoadFrame, decompose_camera
from .files import DataFormatError, atomic_path, write_text_atomic
from .kitti import KittiObject, write_calib, write_denorm, write_labels
from .kitti_box2d import Box2dRow, report_lines, tight_rectangle, vehicles_text, write_report_csv
from .kitti_import import map_class
from .svld3d import DatasetLayout, read_annotation, read_calibration

SPLITS = ("train", "val", "trainval", "test")
REPORT_CSV = "convert_box2d.csv"
#: largest disagreement (rad, modulo pi) between the extra tag ``yaw`` and the vertices for the tag to be used
YAW_TOL = 1e-3


@dataclass
class ExportReport:
    out: Path
    frames: int = 0
    objects: Counter = field(default_factory=Counter)
    rebuilt: int = 0
    splits: dict = field(default_factory=dict)
    rows: list = field(default_factory=list)
    csv: Path | None = None


def camera_frame(P) -> tuple[np.ndarray, RoadFrame]:
    """``(P2, frame)`` of a world-to-image matrix: ``P2 = [K | 0]`` and the frame ``X_cam = R X + t``.

    A skew below 1e-9 of the focal (the decomposition's rounding) is written as 0.
    """
    K, R, t = decompose_camera(P)
    if abs(K[0, 1]) < 1e-9 * abs(K[0, 0]):
        K[0, 1] = 0.0
    centre_z = float(-(R.T @ t)[2])
    if centre_z <= 0:
        raise ValueError(f"the camera centre is {centre_z:.3f} m above the road: not above it")
    return np.hstack([K, np.zeros((3, 1))]), RoadFrame(R=R, origin=t, height=centre_z)


def _extra_float(obj, name):
    try:
        value = float(obj.extra[name])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def heading(obj, yaw_mod_pi: float) -> float:
    """The object's yaw (rad): the extra tag ``yaw`` when within :data:`YAW_TOL` of the vertices' modulo pi, else theirs."""
    tag = _extra_float(obj, "yaw")
    if tag is not None:
        diff = (tag - yaw_mod_pi + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        if abs(diff) <= YAW_TOL:
            return tag
    return yaw_mod_pi


def occlusion_state(obj) -> int:
    occ = _extra_float(obj, "occluded")
    if occ is not None and occ == int(occ):
        return int(occ)
    vis = _extra_float(obj, "visibility")
    if vis is None:
        return 0
    return 0 if vis >= 0.999 else 1 if vis >= 0.5 else 2


def _truncation(obj, vertices2d, image_size) -> float:
    tag = _extra_float(obj, "truncation")
    if tag is not None:
        return tag
    lo, hi = vertices2d.min(0), vertices2d.max(0)
    full = float(np.prod(hi - lo))
    c = tight_rectangle(vertices2d[None], image_size)[0]
    inside = float(np.prod(c[2:] - c[:2]))
    return 0.0 if full <= 0 else float(np.clip(1.0 - inside / full, 0.0, 1.0))


def convert_annotation(ann, camera):
    """``(P2, plane (4,), [KittiObject], [(x1 y1 x2 y2 of the box of the written values)], rebuilt count)``."""
    P2, frame = camera_frame(camera.P)
    objects, boxes, rebuilt = [], [], 0
    for i, obj in enumerate(ann.objects):
        verts = obj.vertex3d
        if verts is None:
            yaw0 = 0.0 if obj.angle is None else math.radians(float(obj.angle) - 180.0)
            verts = box_from_base_point(camera, obj.base_point, obj.dims, obj.perspective, yaw0)
            rebuilt += 1
        x, y, z, l, w, h, yaw_mod = boxes_from_vertices(verts)
        yaw = heading(obj, yaw_mod)
        loc, hwl, ry = world_to_kitti(frame, [x, y, z], [l, w, h], yaw)
        source_type = obj.extra.get("source_type")
        kitti_type = source_type if source_type and map_class(source_type) == obj.type else obj.type
        x1, y1, bw, bh = np.asarray(obj.bbox2d, dtype=np.float64)
        v2 = project_points(camera.P, np.asarray(verts, dtype=np.float64))
        objects.append(KittiObject(type=kitti_type, truncated=_truncation(obj, v2, camera.image_size),
                                   occluded=occlusion_state(obj), alpha=float(observation_angle(loc, ry)[0]),
                                   bbox=np.array([x1, y1, x1 + bw, y1 + bh]), dims=hwl[0], location=loc[0],
                                   rotation_y=float(ry[0]), line=i + 1))
        corners = kitti_corners(loc, hwl, ry, frame.up)[0]
        boxes.append(tight_rectangle(project_points(P2, corners)[None], camera.image_size)[0])
    return P2, frame.plane(), objects, boxes, rebuilt


def convert_to_kitti(src, out, report_csv=None, progress: bool = False) -> ExportReport:
    """Write the SVLD-3D root ``src`` as KITTI files with Rope3D ground planes under ``out`` (module docstring).

    The report's rows compare each written 2D box with the tightest rectangle
    of the written 3D box, rebuilt from the KITTI values with Rope3D's
    construction and projected with the written ``P2`` (an end-to-end check).
    """
    layout = DatasetLayout(src)
    out = Path(out)
    if out.resolve() == layout.root.resolve() or layout.root.resolve() in out.resolve().parents:
        raise ValueError(f"{out}: the conversion must not be written into its source {layout.root}")
    ids = layout.annotation_ids()
    if not ids:
        raise DataFormatError(layout.root / "Annotations", "Annotations", "no annotation XML to convert")
    report = ExportReport(out=out)
    base = out / "training"
    from tqdm import tqdm

    for iid in tqdm(ids, desc="convert", unit="image", disable=not progress, dynamic_ncols=True):
        ann = read_annotation(layout.annotation(iid))
        calib = layout.resolve_calibration(ann)
        if not calib.is_file():
            raise DataFormatError(ann.path, "calibfile", f"calibration file {calib} not found")
        camera = read_calibration(calib, ann.size[:2])
        try:
            P2, plane, objects, boxes, rebuilt = convert_annotation(ann, camera)
        except ValueError as exc:
            raise DataFormatError(calib, "camera", str(exc)) from None
        write_labels(base / "label_2" / f"{iid}.txt", objects)
        write_calib(base / "calib" / f"{iid}.txt", P2)
        write_denorm(base / "denorm" / f"{iid}.txt", plane)
        image = layout.resolve_image(ann)
        if image.is_file():
            with atomic_path(base / "image_2" / f"{iid}{image.suffix.lower()}") as tmp:
                shutil.copyfile(image, tmp)
        for o, box, src_obj in zip(objects, boxes, ann.objects):
            report.objects[src_obj.type] += 1
            report.rows.append(Box2dRow(iid, o.line, o.type, src_obj.type, o.bbox.copy(), box))
        report.rebuilt += rebuilt
        report.frames += 1
    for name in SPLITS:
        if layout.split(name).is_file():
            listed = layout.read_split(name)
            write_text_atomic(out / "ImageSets" / f"{name}.txt", "".join(f"{i}\n" for i in listed))
            report.splits[name] = len(listed)
    report.csv = write_report_csv(report.rows, report_csv, out / REPORT_CSV)
    return report


def format_export_report(report: ExportReport) -> str:
    lines = [f"converted {report.frames} images, {vehicles_text(report.objects)} to KITTI + denorm files "
             f"under {report.out}/training"]
    if report.rebuilt:
        lines.append(f"{report.rebuilt} objects had no vertex3d: rebuilt from base_point, veh_size, perspective, veh_angle")
    lines += report_lines(report.rows, report.csv,
                          "written bbox vs the tightest rectangle of the written 3D box through P2 and denorm")
    if report.splits:
        lines.append("splits: " + ", ".join(f"{k} {v}" for k, v in report.splits.items()))
    return "\n".join(lines)

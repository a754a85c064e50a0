"""``simgen check``: validate a dataset: files exist, every label reprojects, the official vertex order holds."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from centerloc3d.geometry import box_from_base_point, boxes_from_vertices, project_points
from centerloc3d.io.files import DataFormatError
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration


@dataclass
class CheckReport:
    images: int = 0
    objects: Counter = field(default_factory=Counter)
    errors: list = field(default_factory=list)
    max_reprojection_px: float = 0.0
    max_order_error_m: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.errors


def check_dataset(root, tolerance_px: float = 0.01, tolerance_m: float = 1e-3) -> CheckReport:
    """Check every annotation of ``root``; problems are collected, never raised."""
    layout = DatasetLayout(root)
    report = CheckReport()
    cams = {}
    masks_dir = Path(root) / "Masks"
    for iid in layout.annotation_ids():
        path = layout.annotation(iid)
        try:
            ann = read_annotation(path)
            image = layout.resolve_image(ann)
            calib = layout.resolve_calibration(ann)
        except (DataFormatError, ValueError) as exc:
            report.errors.append(str(exc))
            continue
        report.images += 1
        if not image.exists():
            report.errors.append(f"{path}: image {image.name} is missing")
        if not calib.exists():
            report.errors.append(f"{path}: calibration {calib.name} is missing")
            continue
        key = (calib, ann.size[:2])
        if key not in cams:
            cams[key] = read_calibration(calib, ann.size[:2])
        cam = cams[key]
        for k, obj in enumerate(ann.objects):
            report.objects[obj.type] += 1
            if obj.vertex3d is None:
                report.errors.append(f"{path}: object[{k}] has no vertex3d")
                continue
            err = float(np.abs(project_points(cam.P, obj.vertex3d) - obj.vertex2d).max())
            report.max_reprojection_px = max(report.max_reprojection_px, err)
            if err > tolerance_px:
                report.errors.append(f"{path}: object[{k}] vertex3d reprojects {err:.3f} px from vertex2d")
            if np.abs(obj.base_point - obj.vertex2d[1]).max() > 1e-6:
                report.errors.append(f"{path}: object[{k}] base_point is not vertex 1")
            yaw = boxes_from_vertices(obj.vertex3d)[6]
            rebuilt = box_from_base_point(cam, project_points(cam.P, obj.vertex3d[1:2])[0], obj.dims, obj.perspective, yaw)
            order_err = float(np.abs(rebuilt - obj.vertex3d).max())
            report.max_order_error_m = max(report.max_order_error_m, order_err)
            if order_err > tolerance_m:
                report.errors.append(f"{path}: object[{k}] does not follow the official vertex order ({order_err:.3f} m)")
        if masks_dir.exists():
            mpath = masks_dir / f"{iid}.png"
            mask = cv2.imread(str(mpath), cv2.IMREAD_UNCHANGED)
            if mask is None:
                report.errors.append(f"{mpath}: mask is missing or unreadable")
            elif mask.dtype != np.uint16 or mask.max() > len(ann.objects):
                report.errors.append(f"{mpath}: mask must be 16-bit with values <= {len(ann.objects)}")
    for name in ("train", "val"):
        try:
            ids = set(layout.read_split(name))
        except FileNotFoundError as exc:
            report.errors.append(str(exc))
            continue
        missing = ids - set(layout.annotation_ids())
        if missing:
            report.errors.append(f"split {name}: {len(missing)} ids without annotation, e.g. {sorted(missing)[:3]}")
    return report

"""KITTI / Rope3D -> SVLD-3D: labels, cameras, images and split lists.

Per frame: the camera is ``P2`` over the ground plane (Rope3D: its
``denorm``; KITTI: the level plane of :mod:`centerloc3d.io.kitti_camera`, at
``camera_height`` or the median bottom-centre ``y`` of the frame's labelled
objects, else 1.65 m), in the road-plane world frame of
:mod:`centerloc3d.geometry.road_frame`; each vehicle becomes an official box
(:func:`centerloc3d.geometry.box_vertices`: 8 vertices, base point and
perspective) with ``vertex2d``, ``bbox2d`` (tightest rectangle clipped to
the image, as simgen writes it) and ``veh_loc_2d`` from that camera. A box
whose bottom is off the plane keeps its height (``vertex3d`` is exact); the
largest offset is reported.

Classes: Car and Van -> Car, Truck -> Truck, Bus -> Bus (any letter case, as
Rope3D writes them lower case); every other type is skipped and counted.
Extra tags keep what SVLD-3D has no field for: ``yaw`` (the heading, rad,
which the vertex order keeps only modulo pi), ``truncation``, ``occluded``
and ``source_type``.
"""
from __future__ import annotations

import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import box_vertices, project_points, projected_center
from ..geometry.kitti_boxes import kitti_to_world
from .check import image_size_of
from .files import DataFormatError, atomic_path
from .kitti import KittiObject, read_calib, read_denorm, read_labels
from .kitti_box2d import Box2dRow, report_lines, tight_rectangle, vehicles_text, write_report_csv
from .kitti_camera import KITTI_CAMERA_HEIGHT, kitti_camera, level_plane
from .kitti_layout import KittiFrame, find_frames
from .svld3d import Annotation, DatasetLayout, ObjectLabel, write_annotation, write_calibration

SOURCES = ("kitti", "rope3d")
CLASS_MAP = {"car": "Car", "van": "Car", "truck": "Truck", "bus": "Bus"}
REPORT_CSV = "convert_box2d.csv"


@dataclass
class ImportReport:
    """What a conversion did; ``rows``: one :class:`Box2dRow` per converted object."""

    source: str
    out: Path
    frames: int = 0
    objects: Counter = field(default_factory=Counter)
    skipped: Counter = field(default_factory=Counter)
    behind_camera: int = 0
    splits: dict = field(default_factory=dict)
    heights: list = field(default_factory=list)
    max_off_plane_m: float = 0.0
    rows: list = field(default_factory=list)
    csv: Path | None = None
    notes: list = field(default_factory=list)


def map_class(kitti_type: str) -> str | None:
    """The SVLD-3D type of a KITTI / Rope3D type (case-insensitive), or None when it is skipped."""
    return CLASS_MAP.get(kitti_type.lower())


def fitted_height(objects: list[KittiObject]) -> float:
    """KITTI's camera height for a frame: the median bottom-centre ``y`` of its objects (DontCare and
    objects at or above the camera left out), else :data:`KITTI_CAMERA_HEIGHT`."""
    ys = [o.location[1] for o in objects if o.type.lower() != "dontcare" and o.location[1] > 0 and o.location[2] > 0]
    return float(np.median(ys)) if ys else KITTI_CAMERA_HEIGHT


def _frame_plane(frame: KittiFrame, source: str, objects, camera_height):
    if source == "rope3d":
        if frame.denorm is None:
            raise DataFormatError(frame.label, "denorm", f"Rope3D frame {frame.frame_id} has no denorm/{frame.frame_id}.txt "
                                                         "(convert with --from kitti to take a level ground plane)")
        return read_denorm(frame.denorm), frame.denorm
    height = fitted_height(objects) if camera_height is None else float(camera_height)
    return level_plane(height), frame.calib


def _copy_image(src: Path, dst: Path) -> None:
    """Copy a JPEG as it is; re-encode another format (KITTI's PNG) as JPEG, quality 95."""
    if src.suffix.lower() in (".jpg", ".jpeg"):
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
        return
    import cv2

    image = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if image is None:
        raise DataFormatError(src, "image", "not a readable image")
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])
    if not ok:
        raise DataFormatError(src, "image", "could not be encoded as JPEG")
    with atomic_path(dst) as tmp:
        tmp.write_bytes(data.tobytes())


def convert_frame(frame: KittiFrame, source: str, image_size, camera_height=None, report: ImportReport | None = None):
    """``(Annotation, CameraModel)`` of one frame (``image_size``: (W, H) px); updates ``report`` if given."""
    objects = read_labels(frame.label)
    try:
        P2 = read_calib(frame.calib)["P2"]
        plane, plane_file = _frame_plane(frame, source, objects, camera_height)
        camera, road = kitti_camera(P2, plane, image_size)
    except DataFormatError:
        raise
    except ValueError as exc:
        raise DataFormatError(frame.denorm or frame.calib, "ground plane", str(exc)) from None
    kept = []
    for o in objects:
        vtype = map_class(o.type)
        if vtype is None:
            if report is not None:
                report.skipped[o.type] += 1
            continue
        if np.any(o.dims <= 0):
            raise DataFormatError(frame.label, f"line {o.line} h w l", f"dimensions must be > 0 m, got {o.dims.tolist()}")
        kept.append((o, vtype))
    labels = []
    if kept:
        centre, dims, yaw = kitti_to_world(road, [o.location for o, _ in kept], [o.dims for o, _ in kept],
                                           [o.rotation_y for o, _ in kept])
        verts = box_vertices(centre, dims, yaw)
        v2, depth = project_points(camera.P, verts, return_depth=True)
        sign = np.sign(np.linalg.det(camera.P[:, :3]))
        in_front = np.all(depth * sign > 0, axis=-1)
        boxes = tight_rectangle(v2, image_size)
        centres2d = projected_center(camera.P, verts)
        for k, (o, vtype) in enumerate(kept):
            if not in_front[k]:
                if report is not None:
                    report.behind_camera += 1
                continue
            x1, y1, x2, y2 = boxes[k]
            labels.append(ObjectLabel(
                type=vtype, bbox2d=np.array([x1, y1, x2 - x1, y2 - y1]), vertex2d=v2[k], dims=dims[k],
                perspective="right" if centre[k, 0] >= 0 else "left", base_point=v2[k, 1].copy(), vertex3d=verts[k],
                centroid2d=centres2d[k], extra={"yaw": repr(float(yaw[k])), "truncation": f"{o.truncated:.4f}",
                                                "occluded": str(o.occluded), "source_type": o.type}))
            if report is not None:
                report.objects[vtype] += 1
                report.max_off_plane_m = max(report.max_off_plane_m, abs(float(centre[k, 2] - 0.5 * dims[k, 2])))
                report.rows.append(Box2dRow(frame.frame_id, o.line, o.type, vtype, o.bbox.copy(), boxes[k].copy()))
    if report is not None:
        report.heights.append(road.height)
    ann = Annotation(filename=f"JPEGImages/{frame.frame_id}.jpg", calibfile=f"Calib/{frame.frame_id}.xml",
                     size=(int(image_size[0]), int(image_size[1]), 3), objects=labels)
    return ann, camera


def convert_to_svld3d(src, out, source: str = "kitti", camera_height: float | None = None, image_size=None,
                      report_csv=None, progress: bool = False) -> ImportReport:
    """Convert a KITTI or Rope3D folder ``src`` into an SVLD-3D root ``out``.

    Args:
        src: the source (:mod:`centerloc3d.io.kitti_layout`).
        out: SVLD-3D root written (JPEGImages, Annotations, Calib/{id}.xml, ImageSets/Main); not inside ``src``.
        source: ``'kitti'`` (level ground plane) or ``'rope3d'`` (its denorm files).
        camera_height: KITTI only: the level plane's height (m) for every frame instead of the fitted one.
        image_size: ``(W, H)`` for frames without an image (their annotation is written, no image).
        report_csv: where the per-object 2D-box distances go (default ``out/convert_box2d.csv``).
        progress: a tqdm bar.

    Raises:
        DataFormatError: naming the file, line and field; FileNotFoundError: no label folder.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    if camera_height is not None and source != "kitti":
        raise ValueError("--camera-height is for --from kitti (Rope3D's ground plane is its denorm file)")
    if camera_height is not None:
        level_plane(camera_height)  # a height <= 0 or not finite fails here, before anything is written
    out, src = Path(out), Path(src)
    if out.resolve() == src.resolve() or src.resolve() in out.resolve().parents:
        raise ValueError(f"{out}: the conversion must not be written into its source {src}")
    frames = find_frames(src)
    seen: dict[str, KittiFrame] = {}
    for f in frames:
        if f.frame_id in seen:
            raise DataFormatError(f.label, "frame id", f"id {f.frame_id!r} is also in split {seen[f.frame_id].split}")
        seen[f.frame_id] = f
    report = ImportReport(source=source, out=out)
    if source == "kitti" and any(f.denorm is not None for f in frames):
        report.notes.append("denorm files found but not used (--from kitti takes a level ground plane; "
                            "--from rope3d uses them)")
    layout = DatasetLayout(out)
    splits: dict[str, list[str]] = {}
    from tqdm import tqdm

    for f in tqdm(frames, desc="convert", unit="frame", disable=not progress, dynamic_ncols=True):
        if f.image is not None:
            size = image_size_of(f.image)
        elif image_size is not None:
            size = tuple(int(v) for v in image_size)
        else:
            raise DataFormatError(f.label, "image", f"no image for frame {f.frame_id} (image_2/ or "
                                                    "{split}-image_2/); pass --image-size W H to convert without images")
        ann, camera = convert_frame(f, source, size, camera_height, report)
        if f.image is not None:
            _copy_image(f.image, layout.image(f.frame_id))
        write_calibration(camera, layout.calibration(f.frame_id))
        write_annotation(ann, layout.annotation(f.frame_id))
        splits.setdefault(f.split, []).append(f.frame_id)
        report.frames += 1
    if "train" in splits or "val" in splits:
        splits["trainval"] = splits.get("train", []) + splits.get("val", [])
    for name, ids in splits.items():
        layout.write_split(name, ids)
        report.splits[name] = len(ids)
    report.csv = write_report_csv(report.rows, report_csv, out / REPORT_CSV)
    return report


def format_import_report(report: ImportReport) -> str:
    """The summary printed by ``centerloc3d data convert``."""
    lines = [f"converted {report.frames} frames, {vehicles_text(report.objects)} from {report.source} "
             f"to SVLD-3D {report.out}"]
    skipped = ", ".join(f"{k} {v}" for k, v in sorted(report.skipped.items()))
    lines.append(f"skipped: {sum(report.skipped.values())} objects of other types" + (f" ({skipped})" if skipped else ""))
    if report.behind_camera:
        lines.append(f"skipped: {report.behind_camera} vehicles not wholly in front of the camera")
    if report.heights:
        h = np.array(report.heights)
        how = "denorm planes" if report.source == "rope3d" else "level ground plane y = H"
        lines.append(f"ground: {how}; camera height over it median {np.median(h):.3f} m, range [{h.min():.3f}, {h.max():.3f}] m")
    lines.append(f"largest distance of a box bottom from the ground plane: {report.max_off_plane_m:.3f} m (kept in vertex3d)")
    lines += report_lines(report.rows, report.csv,
                          "tightest rectangle of the projected 3D box, clipped to the image, vs the label's box")
    lines.append("splits: " + ", ".join(f"{k} {v}" for k, v in report.splits.items()))
    lines += ["note: " + n for n in report.notes]
    return "\n".join(lines)

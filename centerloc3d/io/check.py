"""Validate an SVLD-3D dataset (synthetic or real) and gather its statistics; problems are collected, never raised.

Shared by ``centerloc3d data check`` and ``simgen check`` (which re-exports
:func:`check_dataset` with its own defaults from :mod:`simgen.check`): it
lives in ``centerloc3d.io`` because it only needs the formats and the
geometry, and ``centerloc3d`` must not depend on ``simgen``.

Per annotation XML: it parses; its image and calibration resolve inside the
root and exist; the image header is readable and its size is the recorded
one; every object's ``vertex3d`` reprojects onto ``vertex2d`` within
``tolerance_px``, and so does ``veh_loc_2d`` onto the projection of the box
centre (:func:`~centerloc3d.geometry.projected_center`); ``base_point`` is
vertex 1; the vertices follow the official order (the box rebuilt from the
base point matches within ``tolerance_m``).
With ``Masks/`` (simgen ``--masks``) each mask is 16-bit with ids <= the
object count. The split files present in ``ImageSets/Main`` (and those in
``require_splits``) name only annotated images.

An official flat list (``DATA2021_*.txt``, ``flat_list=``) is checked instead
of the XML files: each line parses (a bad line is reported and the next
read), its image and calibration resolve by name inside the root and exist,
the image size is readable, ``base_point`` is vertex 1, sizes are positive.
The lists carry no 3D vertices, so no reprojection check is possible.
"""
from __future__ import annotations

import math
import re
import tempfile
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry import box_from_base_point, boxes_from_vertices, project_points, projected_center
from .files import DataFormatError, require_complete_jpeg, resolve_in_root
from .svld3d import CALIB, IMAGES, IMAGESETS, DatasetLayout, read_annotation, read_calibration, read_flat_list

MASKS = "Masks"


@dataclass
class CheckReport:
    """Outcome of :func:`check_dataset`.

    Attributes:
        images: annotations (or flat-list lines) read, with or without problems in them.
        objects: objects per type.
        errors: one line per problem, naming the file.
        max_reprojection_px: largest ``|project(vertex3d) - vertex2d|`` (px).
        max_centroid_px: largest ``|projected_center(vertex3d) - veh_loc_2d|`` (px).
        max_order_error_m: largest distance between the vertices and the box rebuilt from the base point (m).
        dims: per type, the ``(l, w, h)`` (m) of every object.
        visibility, truncation: values of the generator's extra tags where present.
        objects_per_image: object count of every image read.
        notes: remarks that are not problems (e.g. no split files).
    """

    images: int = 0
    objects: Counter = field(default_factory=Counter)
    errors: list = field(default_factory=list)
    max_reprojection_px: float = 0.0
    max_centroid_px: float = 0.0
    max_order_error_m: float = 0.0
    dims: dict = field(default_factory=lambda: defaultdict(list))
    visibility: list = field(default_factory=list)
    truncation: list = field(default_factory=list)
    objects_per_image: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def add_objects(self, objects) -> None:
        """Count ``objects`` (ObjectLabel) of one image into the statistics."""
        self.objects_per_image.append(len(objects))
        for obj in objects:
            self.objects[obj.type] += 1
            self.dims[obj.type].append(np.asarray(obj.dims, dtype=np.float64))
            for name, values in (("visibility", self.visibility), ("truncation", self.truncation)):
                if name in obj.extra:
                    try:
                        values.append(float(obj.extra[name]))
                    except ValueError:
                        pass


def image_size_of(path) -> tuple[int, int]:
    """``(width, height)`` from an image's header (Pillow; the pixels are not decoded); a JPEG cut short
    (:func:`~centerloc3d.io.files.jpeg_complete`) is refused too."""
    from PIL import Image, UnidentifiedImageError

    require_complete_jpeg(path, Path(path).read_bytes())
    try:
        with Image.open(path) as im:
            return tuple(int(v) for v in im.size)
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise DataFormatError(path, "image", f"not a readable image ({type(exc).__name__})") from None


def check_dataset(root, tolerance_px: float = 0.01, tolerance_m: float = 1e-3, flat_list=None,
                  require_splits=(), check_images: bool = True) -> CheckReport:
    """Check a dataset root (its ``Annotations/*.xml``, or the official ``flat_list``); never raises for bad files.

    Args:
        root: dataset root (JPEGImages, Annotations, Calib, ImageSets/Main).
        tolerance_px: largest reprojection error of ``vertex3d`` onto
            ``vertex2d``, and of its box centre onto ``veh_loc_2d``, accepted
            (px); synthetic labels are exact (1e-4 px), real labels are
            rounded to whole pixels (about 1 px; ``veh_loc_2d`` within 1.2 px).
        tolerance_m: largest vertex-order error accepted (m).
        flat_list: an official ``DATA2021_*.txt`` to check instead of the XML files.
        require_splits: split names that must exist (``simgen check``: train and val).
        check_images: also read each image's header (size, readability).
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: dataset root not found")
    report = CheckReport()
    if flat_list is not None:
        _check_flat_list(root, Path(flat_list), report, check_images)
        return report
    layout = DatasetLayout(root)
    cams = {}
    masks_dir = root / MASKS
    ids = layout.annotation_ids()
    if not ids:
        report.errors.append(f"{root / 'Annotations'}: no annotation files")
    for iid in ids:
        path = layout.annotation(iid)
        try:
            ann = read_annotation(path)
            image = layout.resolve_image(ann)
            calib = layout.resolve_calibration(ann)
        except (DataFormatError, ValueError, OSError) as exc:
            report.errors.append(str(exc))
            continue
        report.images += 1
        report.add_objects(ann.objects)
        if not image.exists():
            report.errors.append(f"{path}: image {image.name} is missing")
        elif check_images:
            _check_image_size(path, image, ann.size[:2], report)
        if not calib.exists():
            report.errors.append(f"{path}: calibration {calib.name} is missing")
            continue
        key = (calib, tuple(ann.size[:2]))
        if key not in cams:
            try:
                cams[key] = read_calibration(calib, ann.size[:2])
            except (DataFormatError, ValueError, OSError) as exc:
                cams[key] = exc
        cam = cams[key]
        if isinstance(cam, Exception):
            report.errors.append(f"{path}: calibration unusable: {cam}")
            continue
        for k, obj in enumerate(ann.objects):
            _check_object(path, k, obj, cam, report, tolerance_px, tolerance_m)
        if masks_dir.exists():
            _check_mask(masks_dir / f"{iid}.png", len(ann.objects), report)
    _check_splits(layout, set(ids), require_splits, report)
    return report


def _check_image_size(source, image: Path, size, report: CheckReport) -> None:
    try:
        actual = image_size_of(image)
    except DataFormatError as exc:
        report.errors.append(f"{source}: {exc}")
        return
    if tuple(actual) != tuple(int(v) for v in size):
        report.errors.append(f"{source}: image {image.name} is {actual[0]}x{actual[1]}, the label says {size[0]}x{size[1]}")


def _check_object(path, k: int, obj, cam, report: CheckReport, tolerance_px: float, tolerance_m: float) -> None:
    if np.any(~np.isfinite(obj.dims)) or np.any(np.asarray(obj.dims) <= 0):
        report.errors.append(f"{path}: object[{k}] veh_size must be > 0, got {np.asarray(obj.dims).tolist()}")
        return
    if np.abs(np.asarray(obj.base_point) - np.asarray(obj.vertex2d)[1]).max() > 1e-6:
        report.errors.append(f"{path}: object[{k}] base_point is not vertex 1")
    if obj.vertex3d is None:
        report.errors.append(f"{path}: object[{k}] has no vertex3d")
        return
    try:
        err = float(np.abs(project_points(cam.P, obj.vertex3d) - obj.vertex2d).max())
        centre_err = float(np.abs(projected_center(cam.P, obj.vertex3d) - obj.centroid2d).max())
        yaw = boxes_from_vertices(obj.vertex3d)[6]
        rebuilt = box_from_base_point(cam, project_points(cam.P, obj.vertex3d[1:2])[0], obj.dims, obj.perspective, yaw)
        order_err = float(np.abs(rebuilt - obj.vertex3d).max())
    except ValueError as exc:
        report.errors.append(f"{path}: object[{k}] cannot be checked: {exc}")
        return
    if not math.isfinite(err) or not math.isfinite(order_err) or not math.isfinite(centre_err):
        report.errors.append(f"{path}: object[{k}] vertices are not finite in this camera")
        return
    report.max_reprojection_px = max(report.max_reprojection_px, err)
    if err > tolerance_px:
        report.errors.append(f"{path}: object[{k}] vertex3d reprojects {err:.3f} px from vertex2d")
    report.max_centroid_px = max(report.max_centroid_px, centre_err)
    if centre_err > tolerance_px:
        report.errors.append(f"{path}: object[{k}] veh_loc_2d lies {centre_err:.3f} px from the projected box centre")
    report.max_order_error_m = max(report.max_order_error_m, order_err)
    if order_err > tolerance_m:
        report.errors.append(f"{path}: object[{k}] does not follow the official vertex order ({order_err:.3f} m)")


def _check_mask(mpath: Path, n_objects: int, report: CheckReport) -> None:
    import cv2

    mask = cv2.imread(str(mpath), cv2.IMREAD_UNCHANGED)
    if mask is None:
        report.errors.append(f"{mpath}: mask is missing or unreadable")
    elif mask.dtype != np.uint16 or mask.max() > n_objects:
        report.errors.append(f"{mpath}: mask must be 16-bit with values <= {n_objects}")


def _check_splits(layout: DatasetLayout, annotated: set, require_splits, report: CheckReport) -> None:
    split_dir = layout.root / IMAGESETS
    present = sorted(p.stem for p in split_dir.glob("*.txt")) if split_dir.is_dir() else []
    for name in sorted(set(require_splits) - set(present)):
        report.errors.append(str(FileNotFoundError(f"{layout.split(name)}: split '{name}' does not exist in {layout.root}")))
    if not present:
        report.notes.append(f"no split files in {split_dir}")
    for name in present:
        ids = set(layout.read_split(name))
        missing = ids - annotated
        if missing:
            report.errors.append(f"split {name}: {len(missing)} ids without annotation, e.g. {sorted(missing)[:3]}")


# ---------------------------------------------------------------------------- official flat lists
_LINE = re.compile(r"line (\d+)")


def iter_flat_list_lines(path):
    """Yield ``(line number, (image, calib, objects) or None, DataFormatError or None)`` per non-empty line of a flat list.

    Parsing is :func:`centerloc3d.io.svld3d.read_flat_list`'s; after a bad
    line, reading goes on with the next one (the rest of the file is read
    from a temporary copy, so only files with errors cost more).
    """
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    start = 0  # index of the first line still to read
    while start < len(lines):
        tmp = None
        if start:
            with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False, encoding="utf-8") as fh:
                fh.writelines(lines[start:])
                tmp = Path(fh.name)
        numbers = iter([start + i + 1 for i, line in enumerate(lines[start:]) if line.split()])
        try:
            for entry in read_flat_list(tmp or path):
                yield next(numbers), entry, None
            return
        except DataFormatError as exc:
            m = _LINE.match(exc.field)
            bad = start + int(m.group(1)) if m else len(lines)
            message = str(exc).split(f"field '{exc.field}': ", 1)[-1]
            yield bad, None, DataFormatError(path, _LINE.sub(f"line {bad}", exc.field, count=1), message)
            start = bad
        finally:
            if tmp is not None:
                tmp.unlink(missing_ok=True)


def _check_flat_list(root: Path, flat_list: Path, report: CheckReport, check_images: bool) -> None:
    if not flat_list.is_file():
        raise FileNotFoundError(f"{flat_list}: flat list not found")
    cams = {}
    for lineno, entry, error in iter_flat_list_lines(flat_list):
        if error is not None:
            report.errors.append(str(error))
            continue
        image_rec, calib_rec, objects = entry
        where = f"{flat_list}: line {lineno}"
        report.images += 1
        report.add_objects(objects)
        try:
            image = resolve_in_root(image_rec, root, IMAGES, source=flat_list, field=f"line {lineno} image_path", by_name=True)
            calib = resolve_in_root(calib_rec, root, CALIB, source=flat_list, field=f"line {lineno} calib_path", by_name=True)
        except DataFormatError as exc:
            report.errors.append(str(exc))
            continue
        size = None
        if not image.exists():
            report.errors.append(f"{where}: image {image.name} not found in {image.parent}")
        elif check_images:
            try:
                size = image_size_of(image)
            except DataFormatError as exc:
                report.errors.append(f"{where}: {exc}")
        if not calib.exists():
            report.errors.append(f"{where}: calibration {calib.name} not found in {calib.parent}")
        elif size is not None:
            key = (calib, size)
            if key not in cams:
                try:
                    read_calibration(calib, size)
                    cams[key] = None
                except (DataFormatError, ValueError, OSError) as exc:
                    cams[key] = exc
            if cams[key] is not None:
                report.errors.append(f"{where}: calibration unusable: {cams[key]}")
        for k, obj in enumerate(objects):
            if np.any(np.asarray(obj.dims) <= 0):
                report.errors.append(f"{where} object {k}: l w h must be > 0, got {np.asarray(obj.dims).tolist()}")
            if np.abs(np.asarray(obj.base_point) - np.asarray(obj.vertex2d)[1]).max() > 1e-6:
                report.errors.append(f"{where} object {k}: base point is not vertex 1")
    report.notes.append("flat lists carry no 3D vertices: reprojection and vertex order not checked")

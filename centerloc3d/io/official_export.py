"""Export an SVLD-3D dataset as files the official tools read unmodified.

The official CenterLoc3D scripts (``dataset/data2script.py``,
``eval_metrics/get_gt_txt_2d3d.py``) and LabelImg-3D ``int()`` every 2D value,
open ``ImageSets/Main/{train,val,test}.txt``, split ``vertex2d`` on ``", "``
and ``calibfile`` on ``"/"``, and rebuild the camera from ``f, fi, theta, h``
with the principal point at the image centre and no roll. The export is
therefore a copy of the dataset with:

- every 2D value rounded to a whole pixel (the exact values stay in the source);
- ``veh_angle`` on every object (the source's value, else ``180 + yaw`` in
  degrees: 180.0 for the paper's axis-aligned vehicles, as on real labels);
- all four split lists, written empty where the source has none;
- ``filename`` / ``calibfile`` as absolute POSIX paths of the exported files;
- calibration files in paper form, with a finite second vanishing point on the
  horizon (:func:`centerloc3d.io.svld3d.horizon_vanishing_points`);
- a camera the paper form cannot hold (roll, principal point off the image
  centre, a general matrix) refused, or with ``approximate_cameras`` replaced
  by the nearest paper-form camera, whose reprojection error over the
  labelled vertices is reported.

Layouts: ``official`` (``OUT/JPEGImages``, ``Annotations``, ``Calib``,
``ImageSets/Main``: the official ``DATAdevkit/DATA2021``) and ``labelimg3d``
(one folder per calibration, ``OUT/{calib}/`` with each image beside its XML
and the calibration in ``OUT/{calib}/calib/``: LabelImg-3D reads the one file
of that ``calib`` folder for every image of the folder).

The export is idempotent and resumable: every file is written atomically and
only when its content changed (images: when missing or of another size / time).
"""
from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..geometry import CameraModel, angles_from_rotation, boxes_from_vertices
from .files import DataFormatError, atomic_path, write_text_atomic
from .svld3d import (
    ANNOTATIONS, CALIB, IMAGES, DatasetLayout, annotation_to_xml, calibration_to_xml, read_annotation,
    read_calibration,
)

LAYOUTS = ("official", "labelimg3d")
SPLITS = ("train", "val", "trainval", "test")
#: relative tolerance on the principal point / roll below which a camera counts as paper-form
PAPER_FORM_TOL = 1e-9


class CameraNotPaperForm(DataFormatError):
    """A calibration the paper-form file (``f, fi, theta, h``) cannot hold."""


@dataclass
class CameraFit:
    """The nearest paper-form camera written instead of a calibration, and what it costs.

    ``mean_px`` / ``max_px``: distance between where the source camera and the
    written one project each labelled 3D vertex (px), over ``vertices`` vertices.
    """

    calibration: str
    reason: str
    camera: CameraModel
    mean_px: float
    max_px: float
    vertices: int


@dataclass
class ExportReport:
    out: Path
    layout: str
    images: int = 0
    objects: int = 0
    written: int = 0
    unchanged: int = 0
    splits: dict = field(default_factory=dict)
    fits: list = field(default_factory=list)
    notes: list = field(default_factory=list)


def paper_form_problem(camera: CameraModel, tol: float = PAPER_FORM_TOL) -> tuple[str, str] | None:
    """``(field, why)`` when the paper-form calibration file cannot hold ``camera``, else None."""
    if not camera.has_parameters:
        return "calib_matrix", "a general 3x4 matrix (not square pixels / no skew / centre above the road origin)"
    if abs(camera.roll) > tol:
        return "roll", f"roll {camera.roll:.6g} rad (the paper-form file has no roll)"
    w, h = camera.image_size
    dev = np.subtract(camera.principal_point, (w / 2.0, h / 2.0))
    if np.abs(dev).max() > tol * max(w, h):
        return "principal_point", (f"principal point {tuple(round(v, 4) for v in camera.principal_point)} is not the image "
                                   f"centre ({w / 2:g}, {h / 2:g}) (the paper-form file has none)")
    return None


def _initial_parameters(camera: CameraModel) -> np.ndarray:
    if camera.has_parameters:
        return np.array([camera.focal, camera.tilt, camera.pan, camera.height])
    from scipy.linalg import rq

    K, R = rq(camera.P[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    if np.linalg.det(R) < 0:
        K, R = -K, -R
    K = K / K[2, 2]
    tilt, pan, _ = angles_from_rotation(R)
    return np.array([0.5 * (K[0, 0] + K[1, 1]), tilt, pan, abs(float(camera.center[2]))])


def nearest_paper_camera(camera: CameraModel, points) -> tuple[CameraModel, np.ndarray]:
    """The paper-form camera (principal point at the image centre, no roll) nearest ``camera`` on ``points``.

    Fits ``focal, tilt, pan, height`` by least squares on the image distance
    between the two projections of ``points`` ``(N, 3)`` (m; the labelled
    vertices). Returns the camera and the ``(N,)`` distances (px).
    """
    from scipy.optimize import least_squares

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 3:
        raise ValueError(f"nearest_paper_camera needs at least 3 points, got {len(pts)}")
    target = camera.project(pts)
    size = camera.image_size

    def make(p):
        return CameraModel(p[0], p[1], p[2], p[3], size)

    def residuals(p):
        try:
            return (make(p).project(pts) - target).ravel()
        except ValueError:
            return np.full(pts.size // 3 * 2, 1e6)

    x0 = _initial_parameters(camera)
    fit = least_squares(residuals, x0, x_scale=np.array([x0[0], 0.01, 0.01, x0[3]]), method="lm",
                        xtol=1e-14, ftol=1e-14, max_nfev=2000)
    best = make(fit.x)
    return best, np.linalg.norm(best.project(pts) - target, axis=1)


def _grid_points(camera: CameraModel) -> np.ndarray:
    """Road points (m) seen in the lower part of the image: the fit's points when no vertex is labelled."""
    w, h = camera.image_size
    u, v = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0.5 * h, h - 1, 6))
    world, ok = camera.backproject(np.stack([u.ravel(), v.ravel()], 1), 0.0, return_mask=True)
    return world[ok]


def veh_angle(obj) -> float:
    """The object's ``veh_angle`` (degrees): its own, else ``180 + yaw`` (180.0 on an axis-aligned vehicle, as real labels)."""
    if obj.angle is not None:
        return float(obj.angle)
    if obj.vertex3d is None:
        return 180.0
    yaw = float(boxes_from_vertices(obj.vertex3d)[6])
    return round(180.0 + math.degrees(yaw), 6) + 0.0


def _write_if_changed(path: Path, text: str, report: ExportReport) -> None:
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        report.unchanged += 1
        return
    write_text_atomic(path, text)
    report.written += 1


def _copy_if_changed(src: Path, dst: Path, report: ExportReport) -> None:
    s = src.stat()
    if dst.is_file():
        d = dst.stat()
        if d.st_size == s.st_size and int(d.st_mtime) == int(s.st_mtime):
            report.unchanged += 1
            return
    with atomic_path(dst) as tmp:
        shutil.copyfile(src, tmp)
        shutil.copystat(src, tmp)
    report.written += 1


def export_official(root, out, layout: str = "official", approximate_cameras: bool = False,
                    progress: bool = False) -> ExportReport:
    """Write a copy of the SVLD-3D dataset ``root`` into ``out`` that the official tools read unmodified.

    Args:
        root: source dataset root (``JPEGImages``, ``Annotations``, ``Calib``, optional ``ImageSets/Main``).
        out: destination folder (created; must not be ``root`` nor inside it).
        layout: ``'official'`` or ``'labelimg3d'`` (see the module docstring).
        approximate_cameras: write the nearest paper-form camera for a camera the
            paper form cannot hold, instead of refusing (:class:`CameraNotPaperForm`).
        progress: show a tqdm bar over the images.

    Raises:
        CameraNotPaperForm: naming the calibration file and the field (``roll``,
            ``principal_point``, ``calib_matrix``).
        DataFormatError: a malformed source file (naming the file and the field).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    src = DatasetLayout(root)
    out = Path(out).resolve()
    sroot = src.root.resolve()
    if out == sroot or sroot in out.parents:
        raise ValueError(f"{out}: the export must not be written into its source {sroot}")
    ids = src.annotation_ids()
    if not ids:
        raise DataFormatError(src.root / ANNOTATIONS, "Annotations", "no annotation XML to export")
    report = ExportReport(out=out, layout=layout)
    annotations = {i: read_annotation(src.annotation(i)) for i in ids}

    # ---- calibrations: read, check the paper form, approximate if allowed
    cameras: dict[Path, CameraModel] = {}
    users: dict[Path, list[str]] = {}
    for i, ann in annotations.items():
        users.setdefault(src.resolve_calibration(ann), []).append(i)
    for path, who in users.items():
        if not path.is_file():
            raise DataFormatError(src.annotation(who[0]), "calibfile", f"calibration file {path} not found")
        camera = read_calibration(path, annotations[who[0]].size[:2])
        problem = paper_form_problem(camera)
        if problem is not None:
            fieldname, why = problem
            if not approximate_cameras:
                raise CameraNotPaperForm(path, fieldname, f"{why}: the official tools cannot read this camera; "
                                         "export with --nearest-paper-camera to write the nearest paper-form camera "
                                         "(its reprojection error is reported)")
            vertices = [o.vertex3d for i in who for o in annotations[i].objects if o.vertex3d is not None]
            pts = np.concatenate(vertices) if vertices else _grid_points(camera)
            fitted, err = nearest_paper_camera(camera, pts)
            report.fits.append(CameraFit(str(path), f"{fieldname}: {why}", fitted, float(err.mean()), float(err.max()),
                                         len(pts) if vertices else 0))
            camera = fitted
        cameras[path] = camera

    # ---- destinations
    def folder(calib: Path) -> Path:
        return out if layout == "official" else out / calib.stem

    def calib_dst(calib: Path) -> Path:
        return out / CALIB / calib.name if layout == "official" else folder(calib) / "calib" / calib.name

    for path, camera in cameras.items():
        _write_if_changed(calib_dst(path), calibration_to_xml(camera), report)

    from tqdm import tqdm

    for i in tqdm(ids, desc="export", unit="image", disable=not progress, dynamic_ncols=True):
        ann = annotations[i]
        calib = src.resolve_calibration(ann)
        image = src.resolve_image(ann)
        if not image.is_file():
            raise DataFormatError(ann.path, "filename", f"image {image} not found")
        base = folder(calib)
        img_dst = (base / IMAGES / image.name) if layout == "official" else base / image.name
        xml_dst = (base / ANNOTATIONS / f"{i}.xml") if layout == "official" else base / f"{image.stem}.xml"
        _copy_if_changed(image, img_dst, report)
        objects = [replace(o, angle=veh_angle(o)) for o in ann.objects]
        exported = replace(ann, filename=img_dst.as_posix(), calibfile=calib_dst(calib).as_posix(), objects=objects)
        _write_if_changed(xml_dst, annotation_to_xml(exported, whole_pixels=True), report)
        report.images += 1
        report.objects += len(objects)

    # ---- split lists (official layout): data2script.py opens train, val and test
    if layout == "official":
        exported_ids = set(ids)
        for name in SPLITS:
            listed = src.read_split(name) if src.split(name).is_file() else []
            missing = [i for i in listed if i not in exported_ids]
            if missing:
                raise DataFormatError(src.split(name), name, f"lists {len(missing)} ids without an annotation, e.g. {missing[0]!r}")
            _write_if_changed(out / "ImageSets" / "Main" / f"{name}.txt", "".join(f"{i}\n" for i in listed), report)
            report.splits[name] = len(listed)
            if not src.split(name).is_file():
                report.notes.append(f"split '{name}' absent from the source: ImageSets/Main/{name}.txt written empty")
        if report.splits.get("test"):
            report.notes.append("the official scripts read the test split's files from DATAdevkit/TESTDATA2021: place (or "
                                "link) this export there as well as at DATAdevkit/DATA2021")
    elif "." in "".join(out.parts[1:]):
        report.notes.append(f"{out}: LabelImg-3D finds an image's XML by cutting its path at the first '.': "
                            "choose an export folder whose path has no '.'")
    return report


def format_report(report: ExportReport) -> str:
    lines = [f"exported {report.images} images, {report.objects} objects to {report.out} (layout {report.layout}); "
             f"{report.written} files written, {report.unchanged} unchanged"]
    if report.splits:
        lines.append("splits: " + ", ".join(f"{k} {v}" for k, v in report.splits.items()))
    for fit in report.fits:
        c = fit.camera
        lines.append(f"nearest paper-form camera for {fit.calibration} ({fit.reason}): f {c.focal:.3f} px, "
                     f"tilt {c.tilt:.6f} rad, pan {c.pan:.6f} rad, h {c.height:.4f} m; reprojection error over "
                     f"{fit.vertices} labelled vertices: mean {fit.mean_px:.3f} px, max {fit.max_px:.3f} px "
                     "(distance between the source camera's and this camera's projections; the labels are kept)")
    for note in report.notes:
        lines.append("note: " + note)
    return "\n".join(lines)

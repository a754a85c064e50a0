"""The SVLD-3D / LabelImg-3D formats: per-image annotation XML, calibration XML, flat lists, layout.

Layout of a dataset root::

    ROOT/JPEGImages/{id}.jpg   ROOT/Annotations/{id}.xml   ROOT/Calib/{scene}.xml
    ROOT/ImageSets/Main/{train,val,trainval,test}.txt      (one id a line)

In memory every 3D quantity is in metres; on disk ``vertex3d`` is in
millimetres and the calibration height ``h`` is in millimetres, as in the
official files. ``bbox2d`` is ``left top width height`` (the official files and
code; the official README says right/bottom).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterator

import numpy as np

from ..constants import CLASS_NAMES
from ..geometry import CameraModel
from .files import DataFormatError, parse_xml, resolve_in_root, write_text_atomic

TYPES = CLASS_NAMES  # the values of the ``type`` tag
IMAGES, ANNOTATIONS, CALIB, IMAGESETS = "JPEGImages", "Annotations", "Calib", "ImageSets/Main"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)"


@dataclass
class ObjectLabel:
    """One vehicle of an annotation (official tags; metres in memory).

    Attributes:
        type: ``'Car' | 'Truck' | 'Bus'``.
        bbox2d: ``(4,)`` left, top, width, height (px).
        vertex2d: ``(8, 2)`` projected vertices (px), official order.
        dims: ``(3,)`` l, w, h (m).
        perspective: ``'left' | 'right'``.
        base_point: ``(2,)`` vertex 1 in the image (px).
        vertex3d: ``(8, 3)`` world vertices (m) or None (flat lists carry none).
        centroid2d: ``(2,)`` ``veh_loc_2d`` (px).
        angle: ``veh_angle`` (degrees) or None.
        extra: other tags (visibility, truncation, score, ...) as strings.
    """

    type: str
    bbox2d: np.ndarray
    vertex2d: np.ndarray
    dims: np.ndarray
    perspective: str
    base_point: np.ndarray
    vertex3d: np.ndarray | None
    centroid2d: np.ndarray
    angle: float | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class Annotation:
    """One image's annotation. ``filename`` and ``calibfile`` are the recorded strings.

    ``ignore``: ``(M, 4)`` rectangles ``(x0, y0, x1, y1)`` (px) where the image may hold vehicles that are not
    labelled (``<ignore_region>`` tags after the objects, our extension: a pseudo-labelled frame's doubtful
    detections); training counts no "no vehicle here" inside them. Official files have none (``(0, 4)``).
    """

    filename: str
    calibfile: str
    size: tuple[int, int, int]
    objects: list[ObjectLabel]
    path: Path | None = None
    ignore: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @property
    def image_id(self) -> str:
        from .files import file_name_of

        return Path(file_name_of(self.filename)).stem


# --------------------------------------------------------------------------- parsing helpers
def _numbers(path, fieldname: str, text: str | None, count: int | None) -> np.ndarray:
    if text is None:
        raise DataFormatError(path, fieldname, "missing")
    tokens = re.findall(_NUM, text, flags=re.IGNORECASE)
    rest = re.sub(_NUM, " ", text, flags=re.IGNORECASE)
    if re.sub(r"[\s,()]+", "", rest):
        raise DataFormatError(path, fieldname, f"not a list of numbers: {text.strip()[:80]!r}")
    values = np.array([float(t) for t in tokens], dtype=np.float64)
    if count is not None and len(values) != count:
        raise DataFormatError(path, fieldname, f"expected {count} numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise DataFormatError(path, fieldname, f"non-finite value in {text.strip()[:80]!r}")
    return values


def _text(node, tag: str, path, required: bool = True) -> str | None:
    child = node.find(tag)
    if child is None or child.text is None:
        if required:
            raise DataFormatError(path, tag, "missing")
        return None
    return child.text.strip()


def _fmt(x: float) -> str:
    """Shortest float text that round-trips (``repr``), integers without a dot."""
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 1e15 else repr(x)


def _points_text(points: np.ndarray) -> str:
    return " ".join("(" + ", ".join(_fmt(c) for c in p) + ")" for p in points)


# --------------------------------------------------------------------------- annotation XML
IGNORE_TAG = "ignore_region"  # x0 y0 x1 y1 (px): see Annotation.ignore
_OBJECT_TAGS = ("type", "bbox2d", "vertex2d", "veh_size", "perspective", "base_point", "vertex3d", "veh_loc_2d", "veh_angle")


def read_annotation(path) -> Annotation:
    """Read one official annotation XML (defusedxml). Errors name the file and the field."""
    path = Path(path)
    root = parse_xml(path)
    if root.tag != "annotation":
        raise DataFormatError(path, "annotation", f"root tag is <{root.tag}>")
    filename = _text(root, "filename", path)
    calibfile = _text(root, "calibfile", path)
    size_node = root.find("size")
    if size_node is None:
        raise DataFormatError(path, "size", "missing")
    try:
        size = tuple(int(_text(size_node, t, path)) for t in ("width", "height", "depth"))
    except ValueError:
        raise DataFormatError(path, "size", "width/height/depth must be integers") from None
    if size[0] <= 0 or size[1] <= 0:
        raise DataFormatError(path, "size", f"image size must be positive, got {size}")
    objects = []
    for i, node in enumerate(root.findall("object")):
        where = f"object[{i}]/"
        kind = _text(node, "type", path)
        if kind not in TYPES:
            raise DataFormatError(path, where + "type", f"unknown vehicle type {kind!r} (expected one of {TYPES})")
        persp = _text(node, "perspective", path)
        if persp not in ("left", "right"):
            raise DataFormatError(path, where + "perspective", f"must be 'left' or 'right', got {persp!r}")
        v3 = node.find("vertex3d")
        vertex3d = None
        if v3 is not None and v3.text and v3.text.strip():
            vertex3d = _numbers(path, where + "vertex3d", v3.text, 24).reshape(8, 3) / 1000.0
        angle_text = _text(node, "veh_angle", path, required=False)
        dims = _numbers(path, where + "veh_size", _text(node, "veh_size", path), 3)
        if np.any(dims <= 0):
            raise DataFormatError(path, where + "veh_size", f"dimensions must be > 0 m, got {dims.tolist()}")
        objects.append(ObjectLabel(
            type=kind,
            bbox2d=_numbers(path, where + "bbox2d", _text(node, "bbox2d", path), 4),
            vertex2d=_numbers(path, where + "vertex2d", _text(node, "vertex2d", path), 16).reshape(8, 2),
            dims=dims,
            perspective=persp,
            base_point=_numbers(path, where + "base_point", _text(node, "base_point", path), 2),
            vertex3d=vertex3d,
            centroid2d=_numbers(path, where + "veh_loc_2d", _text(node, "veh_loc_2d", path), 2),
            angle=None if angle_text is None else float(_numbers(path, where + "veh_angle", angle_text, 1)[0]),
            extra={c.tag: (c.text or "").strip() for c in node if c.tag not in _OBJECT_TAGS},
        ))
    ignore = []
    for i, node in enumerate(root.findall(IGNORE_TAG)):
        rect = _numbers(path, f"{IGNORE_TAG}[{i}]", node.text, 4)
        if not (rect[0] < rect[2] and rect[1] < rect[3]):
            raise DataFormatError(path, f"{IGNORE_TAG}[{i}]", f"needs x0 < x1 and y0 < y1, got {rect.tolist()}")
        ignore.append(rect)
    return Annotation(filename=filename, calibfile=calibfile, size=size, objects=objects, path=path,
                      ignore=np.array(ignore, dtype=np.float64).reshape(-1, 4))


def whole_pixel(x) -> np.ndarray:
    """Pixel values rounded to whole pixels, halves away from zero (``floor(x + 0.5)`` for x >= 0), as integers."""
    x = np.asarray(x, dtype=np.float64)
    return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)


def annotation_to_xml(annotation: Annotation, whole_pixels: bool = False) -> str:
    """Serialise in the official layout (tab indentation, official tag order; extra tags last).

    With ``whole_pixels`` every 2D value (``bbox2d``, ``vertex2d``,
    ``base_point``, ``veh_loc_2d``) is written rounded to a whole pixel
    (:func:`whole_pixel`), as the official files hold them: the official
    converter and LabelImg-3D ``int()`` them. 3D values are unchanged.
    """
    if whole_pixels:
        rnd = whole_pixel
        annotation = replace(annotation, objects=[replace(
            o, bbox2d=rnd(o.bbox2d), vertex2d=rnd(o.vertex2d), base_point=rnd(o.base_point),
            centroid2d=rnd(o.centroid2d)) for o in annotation.objects])
    w, h, d = annotation.size
    lines = ['<?xml version="1.0" encoding="utf-8"?>', "<annotation>",
             f"\t<filename>{_escape(annotation.filename)}</filename>",
             f"\t<calibfile>{_escape(annotation.calibfile)}</calibfile>",
             "\t<size>", f"\t\t<width>{w}</width>", f"\t\t<height>{h}</height>", f"\t\t<depth>{d}</depth>", "\t</size>"]
    for obj in annotation.objects:
        lines += ["\t<object>",
                  f"\t\t<type>{obj.type}</type>",
                  "\t\t<bbox2d>" + " ".join(_fmt(v) for v in obj.bbox2d) + "</bbox2d>",
                  f"\t\t<vertex2d>{_points_text(np.asarray(obj.vertex2d).reshape(8, 2))}</vertex2d>",
                  "\t\t<veh_size>" + " ".join(_fmt(v) for v in obj.dims) + "</veh_size>",
                  f"\t\t<perspective>{obj.perspective}</perspective>",
                  "\t\t<base_point>" + " ".join(_fmt(v) for v in obj.base_point) + "</base_point>"]
        if obj.vertex3d is not None:
            lines.append(f"\t\t<vertex3d>{_points_text(np.asarray(obj.vertex3d).reshape(8, 3) * 1000.0)}</vertex3d>")
        lines.append("\t\t<veh_loc_2d>" + " ".join(_fmt(v) for v in obj.centroid2d) + "</veh_loc_2d>")
        if obj.angle is not None:
            lines.append(f"\t\t<veh_angle>{float(obj.angle)!r}</veh_angle>")  # "180.0", as the official files
        for tag, value in obj.extra.items():
            lines.append(f"\t\t<{tag}>{_escape(str(value))}</{tag}>")
        lines.append("\t</object>")
    for rect in np.asarray(annotation.ignore, dtype=np.float64).reshape(-1, 4):
        lines.append(f"\t<{IGNORE_TAG}>" + " ".join(_fmt(v) for v in rect) + f"</{IGNORE_TAG}>")
    lines.append("</annotation>")
    return "\n".join(lines) + "\n"


def write_annotation(annotation: Annotation, path, whole_pixels: bool = False) -> None:
    """Write the official annotation XML atomically (``whole_pixels``: see :func:`annotation_to_xml`)."""
    for i, obj in enumerate(annotation.objects):
        for name in ("bbox2d", "vertex2d", "dims", "base_point", "centroid2d"):
            if not np.all(np.isfinite(np.asarray(getattr(obj, name), dtype=np.float64))):
                raise ValueError(f"{path}: object[{i}].{name} has non-finite values; refusing to write")
        if obj.type not in TYPES:
            raise ValueError(f"{path}: object[{i}].type {obj.type!r} is not one of {TYPES}")
    ignore = np.asarray(annotation.ignore, dtype=np.float64).reshape(-1, 4)
    if not np.all(np.isfinite(ignore)) or np.any(ignore[:, :2] >= ignore[:, 2:]):
        raise ValueError(f"{path}: ignore regions must be finite (x0, y0, x1, y1) with x0 < x1, y0 < y1, "
                         f"got {ignore.tolist()}")
    write_text_atomic(path, annotation_to_xml(annotation, whole_pixels=whole_pixels))


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


# --------------------------------------------------------------------------- calibration XML
def read_calibration(path, image_size) -> CameraModel:
    """Read an OpenCV-storage calibration XML: ``f`` (px), ``fi``, ``theta`` (rad), ``h`` (mm), or ``calib_matrix`` (3x4)."""
    path = Path(path)
    root = parse_xml(path)
    matrix = root.find("calib_matrix")
    try:
        if matrix is not None:
            data = matrix.find("data")
            P = _numbers(path, "calib_matrix", data.text if data is not None else matrix.text, 12).reshape(3, 4)
            return CameraModel.from_matrix(P, image_size)
        values = {t: float(_numbers(path, t, _text(root, t, path), 1)[0]) for t in ("f", "fi", "theta", "h")}
        return CameraModel(values["f"], values["fi"], values["theta"], values["h"] / 1000.0, image_size)
    except DataFormatError:
        raise
    except ValueError as exc:
        raise DataFormatError(path, "camera", str(exc)) from None


def calibration_to_xml(camera: CameraModel, as_matrix: bool = False) -> str:
    """OpenCV FileStorage text: ``f, fi, theta, h, vanishPoints`` (road, perpendicular), or ``calib_matrix``."""
    if as_matrix or not camera.has_parameters:
        P = camera.P
        rows = "\n    ".join(" ".join(f"{v:.17g}" for v in row) for row in P)
        return ('<?xml version="1.0"?>\n<opencv_storage>\n<calib_matrix type_id="opencv-matrix">\n  <rows>3</rows>\n'
                f"  <cols>4</cols>\n  <dt>d</dt>\n  <data>\n    {rows}</data></calib_matrix>\n</opencv_storage>\n")
    vp = np.concatenate(horizon_vanishing_points(camera))
    return ('<?xml version="1.0"?>\n<opencv_storage>\n'
            f"<f>{camera.focal:.17g}</f>\n<fi>{camera.tilt:.17g}</fi>\n<theta>{camera.pan:.17g}</theta>\n"
            f"<h>{camera.height * 1000.0:.17g}</h>\n"
            f"<vanishPoints>\n  {vp[0]:.17g} {vp[1]:.17g} {vp[2]:.17g}\n  {vp[3]:.17g}</vanishPoints>\n"
            "</opencv_storage>\n")


#: farthest distance (px) from the road vanishing point at which ``vanishPoints`` places the second one
HORIZON_FAR_PX = 1e6


def horizon_vanishing_points(camera: CameraModel, far: float = HORIZON_FAR_PX) -> tuple[np.ndarray, np.ndarray]:
    """The two ``vanishPoints`` of a calibration file: the road one (+y) and the perpendicular one (+x), ``(2,)`` px each.

    Near pan 0 the perpendicular vanishing point runs to infinity. LabelImg-3D
    reads both as float32, ``int()`` s them and draws the horizon through them
    (slope ``(v2 - v1) / (u2 - u1)``): the second point is then written as the
    point of the horizon at ``far`` px from the first, in the direction of the
    true one, which keeps it finite, exactly on the horizon (the image of the
    road plane's line at infinity) and within float32 precision (< 0.07 px at 1e6).
    """
    M = camera.P[:, :3]
    h1, h2 = M @ np.array([0.0, 1.0, 0.0]), M @ np.array([1.0, 0.0, 0.0])
    if h1[2] == 0:
        raise ValueError("the road vanishing point is at infinity (the camera looks along the road plane's normal?)")
    vp1 = h1[:2] / h1[2]
    d = h2[:2] - h2[2] * vp1  # (vp2 - vp1) * w2: along the horizon
    if h2[2] != 0:
        d = d * np.sign(h2[2])
        if np.linalg.norm(h2[:2] / h2[2] - vp1) <= far:
            return vp1, h2[:2] / h2[2]
    return vp1, vp1 + far * d / np.linalg.norm(d)


def write_calibration(camera: CameraModel, path) -> None:
    """Write the official calibration XML atomically (a ``calib_matrix`` for a general matrix).

    The paper-form file has no roll nor principal point: a camera with a roll,
    or a principal point off the image centre, is written as ``calib_matrix``.
    """
    as_matrix = not camera.has_parameters
    if camera.has_parameters:
        centred = np.allclose(camera.principal_point, (camera.image_size[0] / 2, camera.image_size[1] / 2))
        as_matrix = abs(camera.roll) > 1e-12 or not centred
    write_text_atomic(path, calibration_to_xml(camera, as_matrix=as_matrix))


# --------------------------------------------------------------------------- flat lists
FLAT_FIELDS = 29
FLAT_CLASSES = dict(enumerate(CLASS_NAMES))  # class number of the flat lists -> type: {0: "Car", 1: "Truck", 2: "Bus"}


def read_flat_list(path) -> Iterator[tuple[str, str, list[ObjectLabel]]]:
    """Read an official ``DATA2021_*.txt`` list: yields ``(image path, calib path, objects)``.

    Each object is 29 comma-separated numbers: left, top, width, height,
    class, centroid u v, 16 vertex coordinates, l w h (m), perspective
    (right = 1), base u v. The lists carry no 3D vertices (``vertex3d`` None).
    The recorded paths are relative to the official code's working folder:
    resolve them with ``resolve_in_root(path, root, subdir, by_name=True)``.
    """
    path = Path(path)
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) < 2:
                raise DataFormatError(path, f"line {lineno}", "expected 'image_path calib_path obj ...'")
            objects = []
            for j, token in enumerate(parts[2:]):
                where = f"line {lineno} object {j}"
                try:
                    v = np.array([float(t) for t in token.split(",")], dtype=np.float64)
                except ValueError:
                    raise DataFormatError(path, where, f"not numbers: {token[:60]!r}") from None
                if len(v) != FLAT_FIELDS:
                    raise DataFormatError(path, where, f"expected {FLAT_FIELDS} numbers, got {len(v)}")
                if not np.all(np.isfinite(v)):
                    raise DataFormatError(path, where, "non-finite value")
                cls = int(v[4])
                if cls not in FLAT_CLASSES or v[4] != cls:
                    raise DataFormatError(path, where + " class", f"must be 0, 1 or 2, got {v[4]}")
                objects.append(ObjectLabel(type=FLAT_CLASSES[cls], bbox2d=v[0:4], vertex2d=v[7:23].reshape(8, 2),
                                           dims=v[23:26], perspective="right" if v[26] == 1 else "left",
                                           base_point=v[27:29], vertex3d=None, centroid2d=v[5:7]))
            yield parts[0], parts[1], objects


def flat_list_line(image_path: str, calib_path: str, objects: list[ObjectLabel]) -> str:
    """One line of an official flat list."""
    cls = {v: k for k, v in FLAT_CLASSES.items()}
    objs = []
    for o in objects:
        nums = [*o.bbox2d, cls[o.type], *o.centroid2d, *np.asarray(o.vertex2d).reshape(-1), *o.dims,
                1 if o.perspective == "right" else 0, *o.base_point]
        objs.append(",".join(_fmt(x) for x in nums))
    return " ".join([image_path, calib_path, *objs])


# --------------------------------------------------------------------------- layout
@dataclass(frozen=True)
class DatasetLayout:
    """Paths of an SVLD-3D dataset root."""

    root: Path

    def __init__(self, root):
        object.__setattr__(self, "root", Path(root))

    def image(self, image_id: str) -> Path:
        return self.root / IMAGES / f"{image_id}.jpg"

    def annotation(self, image_id: str) -> Path:
        return self.root / ANNOTATIONS / f"{image_id}.xml"

    def calibration(self, scene: str) -> Path:
        return self.root / CALIB / f"{scene}.xml"

    def split(self, name: str) -> Path:
        return self.root / IMAGESETS / f"{name}.txt"

    def read_split(self, name: str) -> list[str]:
        """Image ids of a split (``train``, ``val``, ``trainval``, ``test``)."""
        path = self.split(name)
        if not path.exists():
            raise FileNotFoundError(f"{path}: split '{name}' does not exist in {self.root}")
        return [line.strip() for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]

    def write_split(self, name: str, ids) -> None:
        write_text_atomic(self.split(name), "".join(f"{i}\n" for i in ids))

    def annotation_ids(self) -> list[str]:
        return sorted(p.stem for p in (self.root / ANNOTATIONS).glob("*.xml"))

    def resolve_image(self, annotation: Annotation) -> Path:
        """The image of an annotation, inside this root (recorded paths resolved by file name)."""
        return resolve_in_root(annotation.filename, self.root, IMAGES, source=annotation.path, field="filename")

    def resolve_calibration(self, annotation: Annotation) -> Path:
        """The calibration file of an annotation, inside this root."""
        return resolve_in_root(annotation.calibfile, self.root, CALIB, source=annotation.path, field="calibfile")


def annotation_cameras(root):
    """``camera(annotation)``: the :class:`CameraModel` of an annotation read from the SVLD-3D ``root``, at its
    image size; each calibration file is read once per image size (the recorded path resolved as
    :meth:`DatasetLayout.resolve_calibration` does)."""
    layout, cameras = DatasetLayout(root), {}

    def camera(annotation: Annotation) -> CameraModel:
        key = (layout.resolve_calibration(annotation), tuple(annotation.size[:2]))
        if key not in cameras:
            cameras[key] = read_calibration(key[0], key[1])
        return cameras[key]

    return camera


def with_objects(annotation: Annotation, objects: list[ObjectLabel]) -> Annotation:
    """A copy of ``annotation`` with other objects."""
    return replace(annotation, objects=list(objects))


def isclose_label(a: ObjectLabel, b: ObjectLabel, atol: float = 1e-9) -> bool:
    """Two labels are equal to ``atol`` (3D in metres)."""
    arrays = ("bbox2d", "vertex2d", "dims", "base_point", "centroid2d")
    same = a.type == b.type and a.perspective == b.perspective and a.extra == b.extra
    same &= all(np.allclose(getattr(a, n), getattr(b, n), atol=atol) for n in arrays)
    same &= (a.vertex3d is None) == (b.vertex3d is None)
    if a.vertex3d is not None and b.vertex3d is not None:
        same &= np.allclose(a.vertex3d, b.vertex3d, atol=atol)
    same &= (a.angle is None and b.angle is None) or (a.angle is not None and b.angle is not None and math.isclose(a.angle, b.angle))
    return bool(same)

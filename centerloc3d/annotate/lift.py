"""Weak 3D labels from hand-drawn 2D boxes: the box along the road whose projection fits the rectangle.

A real frame labelled only with 2D rectangles (``scenes/labels/*.yaml``, read
by :func:`centerloc3d.metrics.hand_boxes.read_hand_boxes`) becomes an SVLD-3D
frame a network can be fine-tuned on: each rectangle is *lifted* to the 3D
box standing on the road, aligned with it (yaw 0, as on the real SVLD-3D
labels), of its type's mean size, placed (x, y of the centre; a truck's or
bus's length too, within the type's prior) so that the bounding rectangle of its eight
projected vertices fits the drawn one in least squares. Every 2D value of the
written label is then the exact projection of that box (the label is
consistent with the camera); what is approximate is the box itself, about
as good as the rectangle: +-10 px at 1920 px is about +-1 m along the road at
60 m for scene A's camera. Such labels teach what real vehicles look like;
their depth is only as good as a by-eye rectangle.

With ``fit_scale`` a car's whole size (l, w, h together) is scaled too, by
the factor in :data:`CAR_SCALES` whose box fits the rectangle best: the box
then looks as big as the car does under the calibration, as official labels,
made by fitting boxes to the image, are (their far-carriageway cars of scene A
are 3.0-3.7 m long, the near ones 3.9-4.7 m).
"""
from __future__ import annotations

import numpy as np

from ..geometry import box_2d, box_vertices, perspective_from_center, project_points


# weights of the rectangle's (x1, y1, x2, y2) residuals: the top edge counts less, since a box's top corners stand
# in empty air above a car's bonnet and boot (its roof is shorter and narrower than its body), so a rectangle drawn
# around the car is lower at the top than the box's projection, most on vehicles seen obliquely
RECT_WEIGHTS = np.array([1.0, 0.3, 1.0, 1.0])
# factors a car's mean size may be scaled by with fit_scale: the car prior's length range 3.2-5.6 m is 0.73-1.28 of
# its mean 4.39 m
CAR_SCALES = np.round(np.arange(0.72, 1.28 + 1e-9, 0.02), 2)


def _rectangle(P: np.ndarray, centre_xy, dims) -> np.ndarray:
    """``(4,)`` ``(x1, y1, x2, y2)`` (px) around the projection of the road-aligned box (yaw 0) at ``centre_xy``."""
    l, w, h = dims
    v3 = box_vertices([centre_xy[0], centre_xy[1], 0.5 * h], [l, w, h], 0.0)
    v2 = project_points(P, v3)
    return np.concatenate([v2.min(0), v2.max(0)])


def lift_rectangle(camera, rect, dims, length_range=None) -> tuple[np.ndarray, np.ndarray, float]:
    """The road-aligned 3D box (yaw 0) on the road whose projection's bounding rectangle best fits ``rect``.

    Args:
        camera: :class:`~centerloc3d.geometry.CameraModel`.
        rect: ``(x1, y1, x2, y2)`` (px) drawn around the vehicle.
        dims: ``(l, w, h)`` (m) of the box (the type's mean size); the length is refined within ``length_range``.
        length_range: ``(low, high)`` (m) the length may take, or None to keep ``dims``' length.

    Returns:
        ``(centre (3,) m, dims (3,) m, rms)``: the box's centre (z = h / 2), its size and the RMS of the four
        rectangle residuals (px; fitted with :data:`RECT_WEIGHTS`).

    Raises:
        ValueError: a rectangle that is empty, or whose bottom centre does not look down onto the road.
    """
    from scipy.optimize import least_squares

    rect = np.asarray(rect, dtype=np.float64).reshape(4)
    if not np.all(np.isfinite(rect)) or rect[2] <= rect[0] or rect[3] <= rect[1]:
        raise ValueError(f"a rectangle must be (x1, y1, x2, y2) with x2 > x1 and y2 > y1, got {rect.tolist()}")
    l0, w, h = (float(d) for d in dims)
    bottom = camera.backproject(np.array([[0.5 * (rect[0] + rect[2]), rect[3]]]), 0.0)[0]
    if not np.all(np.isfinite(bottom)):
        raise ValueError(f"rectangle {rect.tolist()}: its bottom edge lies above the horizon (not on the road)")
    # start: the bottom centre of the rectangle is about the middle of the footprint's near edge
    toward = np.asarray(camera.center[:2]) - bottom[:2]
    start_xy = bottom[:2] - 0.5 * np.array([w, l0]) * np.sign(toward)
    refine_l = length_range is not None
    span = max(rect[2] - rect[0], rect[3] - rect[1])

    def residuals(p):
        length = p[2] if refine_l else l0
        return RECT_WEIGHTS * (_rectangle(camera.P, p[:2], (length, w, h)) - rect) / span

    x0 = np.array([*start_xy, l0]) if refine_l else start_xy
    lower = [-np.inf, -np.inf] + ([length_range[0]] if refine_l else [])
    upper = [np.inf, np.inf] + ([length_range[1]] if refine_l else [])
    if refine_l:
        x0[2] = np.clip(x0[2], *length_range)
    fit = least_squares(residuals, x0, bounds=(lower, upper), x_scale="jac")
    length = float(fit.x[2]) if refine_l else l0
    rms = float(np.sqrt(np.mean((fit.fun / RECT_WEIGHTS * span) ** 2)))
    return np.array([fit.x[0], fit.x[1], 0.5 * h]), np.array([length, w, h]), rms


def apparent_scale(camera, rect, dims, scales=CAR_SCALES) -> tuple[float, np.ndarray, np.ndarray, float]:
    """The factor of ``scales`` by which the box of size ``dims`` (m) must be scaled so that its lifted projection
    fits ``rect`` best: ``(scale, centre (3,), dims (3,), rms px)`` of that fit (:func:`lift_rectangle`)."""
    fits = [(lift_rectangle(camera, rect, np.asarray(dims, dtype=np.float64) * s), float(s)) for s in scales]
    (centre, size, rms), s = min(fits, key=lambda f: f[0][2])
    return s, centre, size, rms


def lift_frame(camera, vehicles, types, fit_scale: bool = False, dims=None) -> list:
    """Official labels (:class:`~centerloc3d.io.svld3d.ObjectLabel`) of one frame's drawn rectangles.

    Args:
        camera: the frame's :class:`~centerloc3d.geometry.CameraModel`.
        vehicles: ``(M, 4)`` rectangles (px).
        types: ``M`` type names (``Car`` / ``Truck`` / ``Bus``).
        fit_scale: scale each car's mean size by its :func:`apparent_scale` (see the module doc).
        dims: None, or ``M`` entries, each None or the ``(l, w, h)`` (m) that vehicle's box takes as it is (no
            scale or length fitted): e.g. the mean size of the official labels where it stands.

    Each label's ``extra`` carries ``lift_rms`` (px): how well the box's projection fits the rectangle.
    """
    from vehicle_meshes.types import SIZE_PRIORS

    from ..geometry import projected_center
    from ..io.svld3d import ObjectLabel
    from ..io.official_export import veh_angle

    rects = np.asarray(vehicles, dtype=np.float64).reshape(-1, 4)
    given = [None] * len(rects) if dims is None else list(dims)
    if len(given) != len(rects):
        raise ValueError(f"dims: {len(given)} entries for {len(rects)} rectangles")
    labels = []
    for rect, name, fixed in zip(rects, types, given):
        prior = SIZE_PRIORS[name]
        size = [p.truncated_mean for p in prior] if fixed is None else np.asarray(fixed, dtype=np.float64)
        # a car's length is the mean (a rectangle pins it poorly: +-1 m for +-5 px); a truck's or bus's, from 5 to
        # 20 m, is refined within its prior
        length_range = None if name == "Car" else (prior[0].low, prior[0].high)
        if fixed is not None:
            centre, size, rms = lift_rectangle(camera, rect, size)
        elif fit_scale and name == "Car":
            _, centre, size, rms = apparent_scale(camera, rect, size)
        else:
            centre, size, rms = lift_rectangle(camera, rect, size, length_range)
        v3 = box_vertices(centre, size, 0.0)
        v2 = project_points(camera.P, v3)
        perspective = str(perspective_from_center(centre))
        label = ObjectLabel(type=name, bbox2d=box_2d(v2, camera.image_size), vertex2d=v2, dims=size,
                            perspective=perspective, base_point=v2[1].copy(), vertex3d=v3,
                            centroid2d=projected_center(camera.P, v3), extra={"lift_rms": f"{rms:.2f}"})
        label.angle = veh_angle(label)
        labels.append(label)
    return labels


def write_lifted_root(boxes_file, images, camera, out_dir, frames=None, fit_scale: bool = False) -> dict:
    """An SVLD-3D root (``JPEGImages``, ``Annotations``, ``Calib``, ``ImageSets/Main/all.txt``) of the frames of
    ``boxes_file`` with their rectangles lifted to 3D (:func:`lift_frame`) and its ``ignore`` rectangles as the
    frames' ignore regions (``Annotation.ignore``: training counts no negative there); returns ``{frame: n_labels}``.

    Args:
        boxes_file: YAML of hand-drawn rectangles (:func:`centerloc3d.metrics.hand_boxes.read_hand_boxes`).
        images: folder holding each frame's image (``<frame>.jpg`` / ``.png``).
        camera: the frames' :class:`~centerloc3d.geometry.CameraModel`.
        out_dir: the root to write (files written atomically).
        frames: the frames to take (default: every frame of the file); a frame the file lacks raises.
        fit_scale: see :func:`lift_frame`.
    """
    from pathlib import Path

    import cv2

    from ..io.files import write_bytes_atomic
    from ..io.svld3d import Annotation, annotation_to_xml, calibration_to_xml
    from ..metrics.hand_boxes import read_hand_boxes

    boxes = read_hand_boxes(boxes_file)
    frames = list(boxes) if frames is None else list(frames)
    missing = [f for f in frames if f not in boxes]
    if missing:
        raise ValueError(f"{boxes_file}: no boxes for frame(s) {', '.join(missing)}")
    out, images = Path(out_dir), Path(images)
    write_bytes_atomic(out / "Calib" / "camera.xml", calibration_to_xml(camera).encode())
    counts = {}
    for frame in frames:
        source = next((p for p in (images / f"{frame}.jpg", images / f"{frame}.png") if p.is_file()), None)
        if source is None:
            raise FileNotFoundError(f"{images}: no image {frame}.jpg or {frame}.png (frame of {boxes_file})")
        image = cv2.imread(str(source), cv2.IMREAD_COLOR)
        if image is None or image.shape[1::-1] != tuple(camera.image_size):
            raise ValueError(f"{source}: not an image of the camera's size {camera.image_size}")
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95]) if source.suffix != ".jpg" else (True, None)
        write_bytes_atomic(out / "JPEGImages" / f"{frame}.jpg", source.read_bytes() if jpeg is None else jpeg.tobytes())
        labels = lift_frame(camera, boxes[frame]["vehicles"], boxes[frame]["types"], fit_scale)
        ann = Annotation(filename=f"JPEGImages/{frame}.jpg", calibfile="Calib/camera.xml",
                         size=(image.shape[1], image.shape[0], 3), objects=labels,
                         ignore=np.asarray(boxes[frame]["ignore"], dtype=np.float64).reshape(-1, 4))
        write_bytes_atomic(out / "Annotations" / f"{frame}.xml", annotation_to_xml(ann).encode())
        counts[frame] = len(labels)
    write_bytes_atomic(out / "ImageSets" / "Main" / "all.txt", "".join(f"{f}\n" for f in frames).encode())
    return counts

"""Prediction: a trained checkpoint run over an image, a folder of images or a video.

Everything goes under one output folder, laid out as an SVLD-3D root so that
LabelImg-3D (or :class:`~centerloc3d.io.svld3d.DatasetLayout`) opens it::

    OUT/JPEGImages/{frame}.jpg     the input frames (JPEG bytes copied as they are; other images re-encoded)
    OUT/Annotations/{frame}.xml    SVLD-3D annotation of the detections (extra tag ``score``)
    OUT/Calib/{name}.xml           the camera (official calibration XML)
    OUT/vis/{frame}.jpg            annotated frames (images and folders; videos with ``video_out=False``)
    OUT/annotated.mp4              annotated video (mp4v; ``annotated.avi`` MJPG where mp4v is missing)
    OUT/bev.png                    top view of the footprints of all detections of all frames
    OUT/detections.jsonl           one JSON object per detection, world coordinates in metres
    BRNO_JSON                      (videos, ``brno_json=``) BrnoCompSpeed system output, untracked (:class:`BrnoSystemWriter`)

Frame names: the image's stem for images, ``{video stem}_{index:06d}`` for
video frames (``index`` = the frame's index in the video).

Structure: frame sources (:func:`image_source`, :func:`folder_source`,
:func:`video_source`, chosen by :func:`open_input`) yield :class:`Frame` objects;
:func:`predict` batches them through the network and hands each frame and its
detections to the output writers (:class:`SvldWriter`, :class:`JsonlWriter`,
:class:`PictureWriter`, :class:`BevWriter`, :class:`BrnoSystemWriter`; all :class:`OutputWriter`).
"""
from __future__ import annotations

import itertools
import json
import os
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from ..io.files import DataFormatError, atomic_path, write_bytes_atomic
from ..io.overlap import ReadAhead, WriteBehind

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp")
VIDEO_EXTS = (".mp4", ".avi", ".mkv", ".mov")


@dataclass
class Frame:
    """One input frame: its output name, RGB uint8 pixels, the file it came from (images only), its 0-based index (videos only)."""

    name: str
    image: np.ndarray
    source: Path | None = None
    index: int | None = None


@dataclass
class PredictResult:
    """What :func:`predict` wrote and how fast the network ran."""

    out_dir: Path
    kind: str                      # 'image' | 'folder' | 'video'
    frames: int
    detections: int
    network_seconds: float
    total_seconds: float
    batch_times: list = field(default_factory=list)  # (frames, seconds) of every network call
    interrupted: bool = False      # stopped by Ctrl-C: the outputs hold the frames done until then
    video_path: Path | None = None
    files: dict = field(default_factory=dict)

    @property
    def network_fps(self) -> float:
        """Frames per second of the network (forward + decoding); the first call (warm-up) is left out when there are others."""
        times = self.batch_times[1:] if len(self.batch_times) > 1 else self.batch_times
        n, s = sum(t[0] for t in times), sum(t[1] for t in times)
        return n / s if s > 0 else float("nan")

    def summary(self) -> str:
        video = f", {self.video_path.name}" if self.video_path else ""
        stop = " (interrupted)" if self.interrupted else ""
        return (f"predicted{stop} {self.frames} frame{'s' * (self.frames != 1)} ({self.kind}), {self.detections} detections; "
                f"network {self.network_fps:.1f} FPS, overall {self.frames / max(self.total_seconds, 1e-9):.1f} FPS "
                f"-> {self.out_dir}{video}")


# --------------------------------------------------------------------------- inputs
def _cv2():
    import cv2

    return cv2


def _read_image(path: Path) -> np.ndarray:
    cv2 = _cv2()
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataFormatError(path, "image", "not a readable image")
    return np.ascontiguousarray(bgr[..., ::-1])


def _image_names(paths: list[Path]) -> list[str]:
    """Stems, made unique where two files differ only by extension (``a.jpg``, ``a.png`` -> ``a_jpg``, ``a_png``)."""
    stems = [p.stem for p in paths]
    dup = {s for s in stems if stems.count(s) > 1}
    return [f"{p.stem}_{p.suffix[1:].lower()}" if p.stem in dup else p.stem for p in paths]


def _is_video(path: Path) -> bool:
    if path.suffix.lower() in VIDEO_EXTS:
        return True
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(path))
    try:
        return bool(cap.isOpened()) and bool(cap.grab())
    finally:
        cap.release()


@dataclass
class _Input:
    """A frame source: its kind (``'image' | 'folder' | 'video'``), the frames, their count when known, the video's fps."""

    kind: str
    frames: Iterator[Frame]
    total: int | None
    fps: float | None = None


def open_input(input_path, stride: int = 1, max_frames: int | None = None) -> _Input:
    """The frames of an image, a folder of images (sorted by name) or a video, every ``stride``-th, at most ``max_frames``.

    Dispatches to :func:`image_source`, :func:`folder_source` or :func:`video_source`.
    """
    path = Path(input_path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: input not found (give an image, a folder of images or a video)")
    if path.is_dir():
        return folder_source(path, stride, max_frames)
    if path.suffix.lower() in IMAGE_EXTS:
        return image_source(path)
    if not _is_video(path):
        raise DataFormatError(path, "input", f"neither an image ({', '.join(IMAGE_EXTS)}) nor a video OpenCV can read")
    return video_source(path, stride, max_frames)


def image_source(path: Path) -> _Input:
    """One image file: one :class:`Frame` named after its stem."""
    return _Input("image", iter([Frame(path.stem, _read_image(path), path)]), 1)


def folder_source(path: Path, stride: int = 1, max_frames: int | None = None) -> _Input:
    """The images of a folder, sorted by file name, every ``stride``-th, at most ``max_frames`` (read lazily)."""
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS)
    if not files:
        raise ValueError(f"{path}: no images ({', '.join(IMAGE_EXTS)}) in this folder")
    files = files[::stride][:max_frames]
    names = _image_names(files)
    return _Input("folder", (Frame(n, _read_image(p), p) for n, p in zip(names, files)), len(files))


def video_source(path: Path, stride: int = 1, max_frames: int | None = None) -> _Input:
    """The frames of a video, every ``stride``-th, at most ``max_frames``, named ``{stem}_{index:06d}`` (decoded lazily)."""
    from ..io.video import iter_video_frames, open_video

    cv2 = _cv2()
    cap = open_video(path)  # raises, naming the file, when OpenCV cannot open it
    try:
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    total = -(-count // stride) if count > 0 else None
    if max_frames is not None:
        total = min(total, max_frames) if total is not None else max_frames

    def frames():
        n = 0
        for index, bgr in iter_video_frames(path, stride=stride, max_frames=max_frames):
            n += 1
            yield Frame(f"{path.stem}_{index:06d}", np.ascontiguousarray(bgr[..., ::-1]), index=index)
        if n == 0:
            raise DataFormatError(path, "video", "no frame could be decoded")

    return _Input("video", frames(), total, fps if fps > 0 and np.isfinite(fps) else None)


# --------------------------------------------------------------------------- cameras
class FrameCameras:
    """The camera of each frame: from a scene (one image size) or a calibration file (read per image size)."""

    def __init__(self, calib=None, scene=None, ground=None):
        if (calib is None) == (scene is None):
            raise ValueError("give exactly one of --calib (calibration XML / BrnoCompSpeed JSON) and --scene (scene YAML)")
        self.calib, self.scene_path = (Path(calib) if calib is not None else None), (Path(scene) if scene is not None else None)
        self.kitti = self.calib is not None and self.calib.suffix.lower() == ".txt"  # a KITTI / Rope3D calib (P2)
        if self.kitti != (ground is not None):
            raise ValueError("a KITTI calib (.txt) needs its ground plane (--denorm a_b_c_d.txt or --camera-height H), "
                             "and only a KITTI calib takes one")
        self.ground = ground
        self._cache: dict[tuple[int, int], tuple] = {}
        if self.scene_path is not None:
            from ..scene import load_scene

            if not self.scene_path.exists():
                raise FileNotFoundError(f"{self.scene_path}: scene not found")
            s = load_scene(self.scene_path)
            self.scene_camera, self.scene_name = s.camera_model(), s.name
        elif not self.calib.exists():
            raise FileNotFoundError(f"{self.calib}: calibration file not found")

    def get(self, size: tuple[int, int], frame: str):
        """``(CameraModel, calibration name)`` for an image of ``size`` (W, H)."""
        size = (int(size[0]), int(size[1]))
        if size in self._cache:
            return self._cache[size]
        if self.scene_path is not None:
            cam = self.scene_camera
            if tuple(cam.image_size) != size:
                raise ValueError(f"{frame}: the image is {size[0]}x{size[1]} but scene '{self.scene_name}' ({self.scene_path}) "
                                 f"is calibrated for {cam.image_size[0]}x{cam.image_size[1]}: use frames of that size or "
                                 f"a calibration of this size (--calib)")
            name = self.scene_name
        else:
            from ..io.calib_files import read_camera_file
            from ..io.kitti_camera import read_kitti_camera

            if self.kitti:  # ground: a denorm file, or the camera height (m) of the level plane y = H
                is_height = isinstance(self.ground, (int, float))
                cam = read_kitti_camera(self.calib, size, denorm=None if is_height else self.ground,
                                        camera_height=self.ground if is_height else None)[0]
            else:
                cam = read_camera_file(self.calib, size)
            name = self.calib.stem if not self._cache else f"{self.calib.stem}_{size[0]}x{size[1]}"
        self._cache[size] = (cam, name)
        return cam, name


# --------------------------------------------------------------------------- drawing
def check_draw(draw: str) -> None:
    """Refuse a ``draw`` setting that is not one of :data:`~centerloc3d.constants.DRAWN_BOXES`."""
    from ..constants import DRAWN_BOXES

    if draw not in DRAWN_BOXES:
        raise ValueError(f"draw must be one of {', '.join(DRAWN_BOXES)}, got {draw!r}")


def draw_detections(image: np.ndarray, det, P=None, draw: str = "box") -> np.ndarray:
    """An annotated copy of an RGB image: 3D boxes, type and score, 3D position (x, y) and dimensions.

    ``draw`` (:data:`~centerloc3d.constants.DRAWN_BOXES`): ``"box"`` draws each detection's 3D box projected
    through ``P (3, 4)`` (the frame's camera, original pixels; :meth:`~centerloc3d.decode.Detections.projected_vertices`),
    the box whose position and size the text gives; ``"vertices"`` the vertex head's eight points (``vertex2d``,
    the paper's 2D output); ``"both"`` the vertices thin and white under the box. ``"box"`` and ``"both"`` need ``P``.
    """
    from ..viz import draw_box3d, type_color

    check_draw(draw)
    if draw != "vertices" and P is None:
        raise ValueError(f"draw={draw!r} projects the 3D boxes: it needs the frame's camera matrix P")
    cv2 = _cv2()
    out = np.ascontiguousarray(image.copy())
    h, w = out.shape[:2]
    thick = max(1, int(round(min(w, h) / 400)))
    scale = max(0.35, 0.55 * min(w, h) / 1080)
    font = cv2.FONT_HERSHEY_SIMPLEX
    names = det.names
    boxes = det.vertex2d if draw == "vertices" else det.projected_vertices(P)
    for i in np.argsort(det.score, kind="stable"):  # highest scores drawn last, on top
        color = type_color(names[i])
        if draw == "both":
            draw_box3d(out, det.vertex2d[i], (255, 255, 255), max(1, thick // 2))
        v = boxes[i]
        draw_box3d(out, v, color, thick, base_point=v[1], centroid=det.centroid2d[i])
        x, y = det.center3d[i, :2]
        l, wd, ht = det.dims[i]
        lines = [f"{names[i]} {det.score[i]:.2f}", f"x {x:.1f} y {y:.1f} m", f"{l:.1f}x{wd:.1f}x{ht:.1f} m"]
        (_, th), base = cv2.getTextSize("Ag", font, scale, 1)
        step = th + base + 2
        left = int(np.clip(v[:, 0].min(), 0, max(w - 1, 0)))
        bottom = int(np.clip(v[4:, 1].min() - 3, step * len(lines), max(h - 1, 0)))
        for k, text in enumerate(reversed(lines)):
            org = (left, bottom - k * step)
            (tw, _), _ = cv2.getTextSize(text, font, scale, 1)
            cv2.rectangle(out, (org[0] - 1, org[1] - th - 1), (org[0] + tw + 1, org[1] + base), (0, 0, 0), -1)
            cv2.putText(out, text, org, font, scale, color, 1, cv2.LINE_AA)
    return out


class _VideoOut:
    """An annotated video written beside its final name and renamed at the end (mp4v, MJPG .avi fallback)."""

    def __init__(self, out_dir: Path, fps: float, size: tuple[int, int]):
        cv2 = _cv2()
        for ext, codec in ((".mp4", "mp4v"), (".avi", "MJPG")):
            self.path = out_dir / f"annotated{ext}"
            self.tmp = out_dir / f".annotated.tmp{ext}"
            self.writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*codec), float(fps), size)
            if self.writer.isOpened():
                break
            self.writer.release()
            self.tmp.unlink(missing_ok=True)
        else:
            raise ValueError(f"{out_dir}: OpenCV can write neither an mp4v .mp4 nor an MJPG .avi video here")
        self.size = size

    def write(self, rgb: np.ndarray) -> None:
        self.writer.write(np.ascontiguousarray(rgb[..., ::-1]))

    def close(self, ok: bool) -> None:
        self.writer.release()
        if ok:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def detection_records(frame: str, det) -> list[dict]:
    """The JSON-lines records of one frame's detections (pixels of the original image, metres)."""
    names = det.names
    return [{"frame": frame, "index": i, "type": names[i], "score": float(det.score[i]),
             "centroid2d": det.centroid2d[i].tolist(), "vertex2d": det.vertex2d[i].tolist(),
             "center3d": det.center3d[i].tolist(), "dims": det.dims[i].tolist(), "box3d": det.box3d[i].tolist()}
            for i in range(len(det))]


# --------------------------------------------------------------------------- output writers
class OutputWriter:
    """One kind of output of :func:`predict`. Subclasses override what they need.

    ``camera`` is called once for each new calibration (before the frames that
    use it), ``frame`` for each frame with its detections (in input order),
    ``finish`` once at the end, after the run's open files are closed.
    """

    def camera(self, cam, calib_name: str) -> None:
        """A new camera ``cam`` (:class:`~centerloc3d.geometry.CameraModel`) named ``calib_name``."""

    def frame(self, frame: Frame, cam, calib_name: str, det) -> None:
        """One frame and its :class:`~centerloc3d.decode.Detections` (pixels of the original image, metres)."""

    def finish(self, title: str) -> None:
        """The run is over (``title``: one line describing it)."""


class SvldWriter(OutputWriter):
    """``JPEGImages/``, ``Annotations/`` and ``Calib/``: the output folder as an SVLD-3D root."""

    def __init__(self, out: Path):
        self.out = out

    def camera(self, cam, calib_name):
        from ..io.svld3d import write_calibration

        write_calibration(cam, self.out / "Calib" / f"{calib_name}.xml")

    def frame(self, frame, cam, calib_name, det):
        from ..decode import detections_to_annotation
        from ..io.svld3d import write_annotation
        from ..io.video import write_image_atomic

        h, w = frame.image.shape[:2]
        image_file = self.out / "JPEGImages" / f"{frame.name}.jpg"
        if frame.source is not None and frame.source.suffix.lower() in (".jpg", ".jpeg"):
            write_bytes_atomic(image_file, frame.source.read_bytes())
        else:
            write_image_atomic(image_file, np.ascontiguousarray(frame.image[..., ::-1]), jpeg_quality=95)
        ann = detections_to_annotation(det, f"JPEGImages/{frame.name}.jpg", f"Calib/{calib_name}.xml", (w, h, 3), cam.P)
        write_annotation(ann, self.out / "Annotations" / f"{frame.name}.xml")


class JsonlWriter(OutputWriter):
    """``detections.jsonl``: one JSON object per detection (:func:`detection_records`), renamed into place at the end."""

    def __init__(self, stack: ExitStack, path: Path):
        tmp = stack.enter_context(_atomic_after_mkdir(path))
        self.file = stack.enter_context(open(tmp, "w", encoding="utf-8", newline="\n"))

    def frame(self, frame, cam, calib_name, det):
        for rec in detection_records(frame.name, det):
            self.file.write(json.dumps(rec) + "\n")


class PictureWriter(OutputWriter):
    """Annotated frames: ``vis/{frame}.jpg``, or with ``video_fps`` one ``annotated.mp4`` (frames resized to the first's
    size); ``draw``: what each detection is drawn as (:func:`draw_detections`)."""

    def __init__(self, out: Path, stack: ExitStack, video_fps: float | None = None, draw: str = "box"):
        self.out, self.stack, self.video_fps, self.draw = out, stack, video_fps, draw
        self.video: _VideoOut | None = None

    def frame(self, frame, cam, calib_name, det):
        from ..io.video import write_image_atomic

        picture = draw_detections(frame.image, det, cam.P, self.draw)
        if self.video_fps is None:
            write_image_atomic(self.out / "vis" / f"{frame.name}.jpg", np.ascontiguousarray(picture[..., ::-1]), jpeg_quality=90)
            return
        h, w = frame.image.shape[:2]
        if self.video is None:
            self.video = self.stack.enter_context(_closing_video(_VideoOut(self.out, self.video_fps, (w, h))))
        if (w, h) != self.video.size:
            picture = _cv2().resize(picture, self.video.size, interpolation=_cv2().INTER_AREA)
        self.video.write(picture)


class BevWriter(OutputWriter):
    """``bev.png``: the footprints of all detections of all frames and the cameras' feet
    (:func:`centerloc3d.metrics.plots.plot_detections_bev`)."""

    def __init__(self, path: Path):
        self.path = path
        self.footprints: list[tuple[str, np.ndarray]] = []
        self.camera_feet: list[np.ndarray] = []

    def camera(self, cam, calib_name):
        self.camera_feet.append(cam.center)

    def frame(self, frame, cam, calib_name, det):
        from ..geometry import box_corners_bev

        if len(det):
            self.footprints.extend(zip(det.names, box_corners_bev(det.box3d)))

    def finish(self, title):
        from ..metrics.plots import plot_detections_bev

        plot_detections_bev(self.footprints, self.camera_feet, self.path, title)


class BrnoSystemWriter(OutputWriter):
    """A BrnoCompSpeed system output ``system_*.json`` (:mod:`centerloc3d.io.brno_system`), for a video.

    ``camera_calibration`` is the camera the frames were predicted with
    (:func:`~centerloc3d.io.brno_system.calibration_from_camera`; one camera per file).

    UNTRACKED: there is no tracker yet, so each detection of each frame is its
    own one-frame car: ``id`` unique (0, 1, ... in frame order, then detection
    order), ``frames = [frame index]`` (0-based index of the frame in the
    video, as BrnoCompSpeed counts: time = index / fps), ``posX = [u]``,
    ``posY = [v]``. BrnoCompSpeed's evaluation drops cars seen on 5 frames or
    fewer, so such a file measures no speed until a tracker links the
    detections into tracks (same layout, longer lists).

    The point (u, v) is the projection of the **bottom centre of the 3D box**
    ``(x, y, z_centre - h / 2)`` (on the road for every box the network
    decodes), in pixels of the original frame. BrnoCompSpeed's evaluation
    projects posX / posY onto its road plane to measure distances and finds
    lanes from them, so the point must lie on the road: the projected 3D centre
    (``veh_loc_2d``, half the height above the road) would land beyond the car
    on the road plane and shrink or stretch the distances; the base point (vertex
    1) is on the road too, but changes corner with the box's perspective. A
    detection whose point projects behind the camera is left out.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.calibration: dict | None = None
        self.cars: list[dict] = []

    def camera(self, cam, calib_name):
        from ..io.brno_system import calibration_from_camera

        calibration = calibration_from_camera(cam)
        if self.calibration is not None and calibration != self.calibration:
            raise ValueError(f"{self.path}: a BrnoCompSpeed system output holds one camera; this input needs a second "
                             f"one ({calib_name}): frames of one size only")
        self.calibration = calibration

    def frame(self, frame, cam, calib_name, det):
        if frame.index is None:
            raise ValueError(f"{frame.name}: a BrnoCompSpeed system output needs video frame indices (give a video)")
        for u, v in brno_track_points(cam, det):
            self.cars.append({"frames": [int(frame.index)], "id": len(self.cars), "posX": [u], "posY": [v]})

    def finish(self, title):
        from ..io.brno_system import write_system_output

        if self.calibration is not None:
            write_system_output(self.path, self.calibration, self.cars)


def brno_track_points(cam, det) -> list[tuple[float, float]]:
    """Pixels ``(u, v)`` of the bottom centres of the 3D boxes of ``det`` (those in front of the camera)."""
    from ..geometry import project_points

    if not len(det):
        return []
    box = np.asarray(det.box3d, dtype=np.float64)
    ground = np.stack([box[:, 0], box[:, 1], box[:, 2] - box[:, 5] / 2.0], axis=1)
    uv, depth = project_points(cam.P, ground, return_depth=True)
    keep = (depth * (1.0 if np.linalg.det(cam.P[:, :3]) > 0 else -1.0) > 0) & np.isfinite(uv).all(1)
    return [(float(u), float(v)) for (u, v), k in zip(uv, keep) if k]


@dataclass
class _Tally:
    """Running totals of a prediction job."""

    frames: int = 0
    detections: int = 0
    network_seconds: float = 0.0
    batch_times: list = field(default_factory=list)


def _run_batch(predictor, pending: list, emit, tally: _Tally, select=None) -> None:
    """Run the network on ``pending`` ``(frame, camera, calib name)`` triples, hand each result (kept by
    ``select(det, camera, frame) -> det`` when given) to ``emit('frame', frame, camera, calib name, det)``, clear it."""
    if not pending:
        return
    dets = predictor([f.image for f, _, _ in pending], [cam.P for _, cam, _ in pending])
    tally.network_seconds += predictor.last_seconds
    tally.batch_times.append((len(pending), predictor.last_seconds))
    for (frame, cam, calib_name), det in zip(pending, dets):
        if select is not None:
            det = select(det, cam, frame)
        emit("frame", frame, cam, calib_name, det)
    pending.clear()


class _Deliver:
    """The output side of :func:`predict`: ``('camera', cam, name)`` and ``('frame', frame, cam, name, det)`` events
    handed to every writer in order, counted in the tally and on the progress bar (in the writer thread when the
    stages overlap)."""

    def __init__(self, writers: list[OutputWriter], tally: _Tally, bar):
        self.writers, self.tally, self.bar = writers, tally, bar

    def __call__(self, kind: str, *args) -> None:
        if kind == "camera":
            for writer in self.writers:
                writer.camera(*args)
            return
        frame, cam, calib_name, det = args
        for writer in self.writers:
            writer.frame(frame, cam, calib_name, det)
        self.tally.frames += 1
        self.tally.detections += len(det)
        self.bar.update(1)
        self.bar.set_postfix(det=self.tally.detections, refresh=False)


def _load_predictor(checkpoint: Path, device, K, score_threshold, runtime: str = "torch", onnx=None, batch: int = 1,
                    placement: str | None = None, raw_sizes: bool = False, far_view=None, size_anchor: str | None = None,
                    max_distance=None):
    """The :class:`~centerloc3d.engine.inference.Predictor` of ``checkpoint`` (device default: CUDA when present, else CPU;
    ``runtime='onnxruntime'``: the CPU, the ``onnx`` file or the checkpoint exported into a cache file, dynamic batch when ``batch > 1``)."""
    import torch

    from .inference import Predictor

    if runtime == "onnxruntime":
        return Predictor.from_checkpoint(checkpoint, device=device, runtime=runtime, onnx=onnx, dynamic_batch=batch > 1,
                                         K=K, score_threshold=score_threshold, operating_point=True, placement=placement,
                                         raw_sizes=raw_sizes, far_view=far_view, size_anchor=size_anchor,
                                         max_distance=max_distance)
    dev = device or ("cuda" if torch.cuda.is_available() else "cpu")
    return Predictor.from_checkpoint(checkpoint, device=dev, runtime=runtime, K=K, score_threshold=score_threshold,
                                     operating_point=True, placement=placement, raw_sizes=raw_sizes, far_view=far_view,
                                     size_anchor=size_anchor, max_distance=max_distance)


# --------------------------------------------------------------------------- the job
def _check_positive(name: str, value, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def predict(checkpoint, input_path, out_dir, calib=None, scene=None, batch: int = 1, stride: int = 1,
            max_frames: int | None = None, video_out: bool = True, progress: bool = True,
            score_threshold: float | None = None, K: int | None = None, device=None, brno_json=None,
            runtime: str = "torch", onnx=None, ground=None, select=None, overlap: bool = True,
            placement: str | None = None, raw_sizes: bool = False, far_view=None,
            size_anchor: str | None = None, max_distance=None, draw: str = "box") -> PredictResult:
    """Run a checkpoint over an image, a folder of images or a video and write the results under ``out_dir``.

    Args:
        checkpoint: a ``.pt`` written by ``centerloc3d train``.
        input_path: an image (.jpg/.jpeg/.png/.bmp), a folder of them (sorted by name) or a video
            (.mp4/.avi/.mkv/.mov or anything ``cv2.VideoCapture`` reads).
        out_dir: output folder (see the module's docstring); existing files of the same names are replaced.
        calib: official calibration XML or BrnoCompSpeed JSON (read for each image size), or a KITTI /
            Rope3D calib ``.txt`` (its P2) over ``ground`` (:func:`centerloc3d.io.kitti_camera.read_kitti_camera`).
        scene: scene YAML whose camera is used; the frames must have its image size.
        batch: images per network call.
        stride: every ``stride``-th frame (or image of a folder).
        max_frames: at most this many frames.
        video_out: for a video input, write ``annotated.mp4``; False writes ``vis/{frame}.jpg`` instead.
        progress: a tqdm bar (folders and videos).
        score_threshold, K, placement: decoding settings (default: the checkpoint's ``eval`` section; the threshold:
            its ``predict_threshold``, the model's operating point, where it has one, else its ``score_threshold``;
            ``placement``: see :func:`~centerloc3d.decode.decode`).
        raw_sizes: decode the network's sizes, without the checkpoint's size calibration (``eval.size_scale``).
        size_anchor: what that calibration keeps of a box, ``'bottom'`` or ``'centroid'`` (None: ``eval.size_anchor``).
        far_view: replaces the checkpoint's ``eval.far_view`` (a :class:`~centerloc3d.engine.far_view.FarView`, or False:
            the main view alone); None: the checkpoint's.
        max_distance: replaces the checkpoint's reporting range ``eval.max_distance`` (m, or False: no limit); None:
            the checkpoint's.
        draw: what the annotated pictures draw of each detection: ``'box'`` (its 3D box projected through the
            frame's camera, the default), ``'vertices'`` (the vertex head's points, the XML's ``vertex2d``) or
            ``'both'`` (:func:`draw_detections`).
        device: torch device (default: CUDA when present, else CPU).
        brno_json: for a video, also write this BrnoCompSpeed system output file
            (:class:`BrnoSystemWriter`: the camera, every detection as its own one-frame car; untracked).
        runtime: ``'torch'`` or ``'onnxruntime'`` (CPU); the same resize, crop, normalisation and decoding for both.
        onnx: for ``runtime='onnxruntime'``, a model written by ``centerloc3d export`` of this checkpoint, float32
            or INT8 (``export --int8``); None:
            the checkpoint is exported into a cache file next to it (keyed by its hash, input size, batch mode).
        ground: with a KITTI calib only: its ground plane, a Rope3D ``denorm`` file (path) or the camera
            height in metres (a number: the level plane ``y = H``).
        select: ``select(detections, camera, frame) -> detections``: which detections every writer gets
            (e.g. :class:`~centerloc3d.engine.pseudo_label.PseudoLabelChecks`); None keeps them all.
        overlap: run the stages in three threads: reading and decoding the next frames (:class:`ReadAhead`),
            the network (this thread), drawing, encoding and writing the outputs (:class:`WriteBehind`); the
            same files as ``overlap=False`` (one thread, one stage after the other), in the same order. On the
            2-core CPU measured it gained 0-45 % frames/s in most runs (most while another job shared the CPU)
            and lost up to 18 % in some (the writers' work is mostly Python, which holds the GIL, and the
            network's threads already take both cores; README).

    Returns:
        A :class:`PredictResult`; ``result.summary()`` is the one-line report.

    Raises:
        FileNotFoundError, ValueError: missing or unreadable inputs, image size not the scene's.
    """
    t_start = time.perf_counter()
    _check_positive("batch", batch)
    _check_positive("stride", stride)
    _check_positive("max_frames", max_frames, allow_none=True)
    _check_positive("K", K, allow_none=True)
    check_draw(draw)  # before anything is written
    if score_threshold is not None and not 0.0 <= float(score_threshold) <= 1.0:
        raise ValueError(f"score threshold must lie in [0, 1], got {score_threshold}")
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise FileNotFoundError(f"{checkpoint}: checkpoint not found")
    from .onnx_export import check_runtime

    check_runtime(runtime)
    if onnx is not None:
        if runtime != "onnxruntime":
            raise ValueError(f"--onnx needs --runtime onnxruntime (got --runtime {runtime})")
        if not Path(onnx).is_file():
            raise FileNotFoundError(f"--onnx {onnx}: ONNX file not found")
    cameras = FrameCameras(calib, scene, ground)
    source = open_input(input_path, int(stride), None if max_frames is None else int(max_frames))
    out = Path(out_dir)
    as_video = source.kind == "video" and video_out

    from tqdm import tqdm

    # the first frame is read and its camera checked before anything is written (a size mismatch writes nothing)
    frames = iter(source.frames)
    first = next(frames)
    first_camera, _ = cameras.get(first.image.shape[1::-1], first.name)
    if brno_json is not None:
        from ..io.brno_system import calibration_from_camera

        if source.kind != "video":
            raise ValueError(f"{input_path}: --brno-json needs a video (BrnoCompSpeed counts time in video frames), got a {source.kind}")
        calibration_from_camera(first_camera)  # a camera the BrnoCompSpeed form cannot hold fails here, before anything is written
    frames = itertools.chain([first], frames)
    # onnxruntime's threads sleep between frames (the Predictor's default spin=False): spinning, they take the cores
    # the preprocessing, the decoding and the reader and writer threads need
    predictor = _load_predictor(checkpoint, device, K, score_threshold, runtime, onnx, int(batch), placement, raw_sizes,
                                far_view, size_anchor, max_distance)  # a bad checkpoint fails here, before anything is written
    tally = _Tally()
    written_calibs: set[str] = set()
    interrupted = False
    pending: list = []
    bar = tqdm(total=source.total, unit="frame", desc="predict", dynamic_ncols=True,
               disable=not progress or source.kind == "image")
    depth = max(2, 2 * int(batch))
    reader = ReadAhead(frames, depth=depth, name="predict-read") if overlap else None
    try:
        with ExitStack() as stack:
            video_fps = max((source.fps or 25.0) / stride, 1.0) if as_video else None
            pictures = PictureWriter(out, stack, video_fps, draw)
            # called in this order for every frame: image + XML, JSON lines, annotated picture, top view
            writers = [SvldWriter(out), JsonlWriter(stack, out / "detections.jsonl"), pictures, BevWriter(out / "bev.png")]
            if brno_json is not None:
                writers.append(BrnoSystemWriter(Path(brno_json)))
            deliver = _Deliver(writers, tally, bar)
            sink = WriteBehind(deliver, depth=depth, name="predict-write") if overlap else None
            emit = sink.submit if overlap else deliver
            try:
                try:
                    for frame in (reader if overlap else frames):
                        h, w = frame.image.shape[:2]
                        cam, calib_name = cameras.get((w, h), frame.name)
                        if calib_name not in written_calibs:
                            emit("camera", cam, calib_name)
                            written_calibs.add(calib_name)
                        pending.append((frame, cam, calib_name))
                        if len(pending) >= batch:
                            _run_batch(predictor, pending, emit, tally, select)
                    _run_batch(predictor, pending, emit, tally, select)
                except KeyboardInterrupt:  # Ctrl-C on a long video: keep (and close properly) what is done
                    interrupted = True
                    pending.clear()
                if sink is not None:  # before the stack unwinds: the video file is registered on it lazily
                    sink.close()  # every frame handed over is written, then the files are closed
            except BaseException:
                if sink is not None:  # after an error: the frames not written yet are dropped, the error propagates
                    try:
                        sink.close(cancel=True)
                    except BaseException:
                        pass
                raise
    finally:
        if reader is not None:
            reader.close()
        bar.close()
    for writer in writers:
        writer.finish(f"{tally.frames} frames, {tally.detections} detections ({Path(input_path).name})")
    video = pictures.video.path if pictures.video is not None else None
    return PredictResult(out_dir=out, kind=source.kind, frames=tally.frames, detections=tally.detections,
                         network_seconds=tally.network_seconds, total_seconds=time.perf_counter() - t_start,
                         batch_times=tally.batch_times, video_path=video, interrupted=interrupted,
                         files={"jsonl": out / "detections.jsonl", "bev": out / "bev.png",
                                **({"brno_json": Path(brno_json)} if brno_json is not None else {})})


class _closing_video:
    """Context manager closing a :class:`_VideoOut` (renamed into place only when the block succeeds)."""

    def __init__(self, video: _VideoOut):
        self.video = video

    def __enter__(self) -> _VideoOut:
        return self.video

    def __exit__(self, exc_type, exc, tb):
        self.video.close(ok=exc_type is None)
        return False


def _atomic_after_mkdir(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_path(path)

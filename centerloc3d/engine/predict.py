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

Frame names: the image's stem for images, ``{video stem}_{index:06d}`` for
video frames (``index`` = the frame's index in the video).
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

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp")
VIDEO_EXTS = (".mp4", ".avi", ".mkv", ".mov")


@dataclass
class Frame:
    """One input frame: its output name, RGB uint8 pixels and the file it came from (images only)."""

    name: str
    image: np.ndarray
    source: Path | None = None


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
    kind: str
    frames: Iterator[Frame]
    total: int | None
    fps: float | None = None


def open_input(input_path, stride: int = 1, max_frames: int | None = None) -> _Input:
    """The frames of an image, a folder of images (sorted by name) or a video, every ``stride``-th, at most ``max_frames``."""
    from ..io.video import iter_video_frames, open_video

    path = Path(input_path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: input not found (give an image, a folder of images or a video)")
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS)
        if not files:
            raise ValueError(f"{path}: no images ({', '.join(IMAGE_EXTS)}) in this folder")
        files = files[::stride][:max_frames]
        names = _image_names(files)
        return _Input("folder", (Frame(n, _read_image(p), p) for n, p in zip(names, files)), len(files))
    if path.suffix.lower() in IMAGE_EXTS:
        return _Input("image", iter([Frame(path.stem, _read_image(path), path)]), 1)
    if not _is_video(path):
        raise DataFormatError(path, "input", f"neither an image ({', '.join(IMAGE_EXTS)}) nor a video OpenCV can read")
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
            yield Frame(f"{path.stem}_{index:06d}", np.ascontiguousarray(bgr[..., ::-1]))
        if n == 0:
            raise DataFormatError(path, "video", "no frame could be decoded")

    return _Input("video", frames(), total, fps if fps > 0 and np.isfinite(fps) else None)


# --------------------------------------------------------------------------- cameras
class _Cameras:
    """The camera of each frame: from a scene (one image size) or a calibration file (read per image size)."""

    def __init__(self, calib=None, scene=None):
        if (calib is None) == (scene is None):
            raise ValueError("give exactly one of --calib (calibration XML / BrnoCompSpeed JSON) and --scene (scene YAML)")
        self.calib, self.scene_path = (Path(calib) if calib is not None else None), (Path(scene) if scene is not None else None)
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

            cam = read_camera_file(self.calib, size)
            name = self.calib.stem if not self._cache else f"{self.calib.stem}_{size[0]}x{size[1]}"
        self._cache[size] = (cam, name)
        return cam, name


# --------------------------------------------------------------------------- drawing
def draw_detections(image: np.ndarray, det) -> np.ndarray:
    """An annotated copy of an RGB image: 3D boxes, type and score, 3D position (x, y) and dimensions."""
    from ..viz import TYPE_COLORS, draw_box3d

    cv2 = _cv2()
    out = np.ascontiguousarray(image.copy())
    h, w = out.shape[:2]
    thick = max(1, int(round(min(w, h) / 400)))
    scale = max(0.35, 0.55 * min(w, h) / 1080)
    font = cv2.FONT_HERSHEY_SIMPLEX
    names = det.names
    for i in np.argsort(det.score, kind="stable"):  # highest scores drawn last, on top
        color = TYPE_COLORS.get(names[i], (255, 255, 0))
        v = det.vertex2d[i]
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


def plot_bev(footprints: list[tuple[str, np.ndarray]], cameras: list[np.ndarray], path, title: str = "") -> None:
    """Top view (world x, y): footprints ``(type, (4, 2) corners)`` coloured by type, cameras' feet as triangles."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    from ..viz import TYPE_COLORS

    fig = Figure(figsize=(6, 8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    alpha = float(np.clip(30.0 / max(len(footprints), 1), 0.05, 0.6))
    pts = [np.zeros((0, 2))]
    for name in dict.fromkeys(n for n, _ in footprints):
        polys = np.stack([c for n, c in footprints if n == name])
        rgb = np.array(TYPE_COLORS.get(name, (255, 255, 0))) / 255.0
        ax.add_collection(PolyCollection(polys, facecolors=[(*rgb, alpha)], edgecolors=[(*rgb, min(1.0, 2 * alpha))],
                                         linewidths=0.6, label=f"{name} ({len(polys)})"))
        pts.append(polys.reshape(-1, 2))
    cams = np.array([c[:2] for c in cameras]).reshape(-1, 2) if cameras else np.zeros((1, 2))
    ax.plot(cams[:, 0], cams[:, 1], "k^", ms=9, label="camera")
    span = np.concatenate(pts + [cams])
    ax.set_xlim(span[:, 0].min() - 5, span[:, 0].max() + 5)
    ax.set_ylim(span[:, 1].min() - 5, span[:, 1].max() + 5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x across the road (m)")
    ax.set_ylabel("y along the road (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "detections, top view")
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    write_bytes_atomic(path, buf.getvalue())


def detection_records(frame: str, det) -> list[dict]:
    """The JSON-lines records of one frame's detections (pixels of the original image, metres)."""
    names = det.names
    return [{"frame": frame, "index": i, "type": names[i], "score": float(det.score[i]),
             "centroid2d": det.centroid2d[i].tolist(), "vertex2d": det.vertex2d[i].tolist(),
             "center3d": det.center3d[i].tolist(), "dims": det.dims[i].tolist(), "box3d": det.box3d[i].tolist()}
            for i in range(len(det))]


# --------------------------------------------------------------------------- the job
def _check_positive(name: str, value, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def predict(checkpoint, input_path, out_dir, calib=None, scene=None, batch: int = 1, stride: int = 1,
            max_frames: int | None = None, video_out: bool = True, progress: bool = True,
            score_threshold: float | None = None, K: int | None = None, device=None) -> PredictResult:
    """Run a checkpoint over an image, a folder of images or a video and write the results under ``out_dir``.

    Args:
        checkpoint: a ``.pt`` written by ``centerloc3d train``.
        input_path: an image (.jpg/.jpeg/.png/.bmp), a folder of them (sorted by name) or a video
            (.mp4/.avi/.mkv/.mov or anything ``cv2.VideoCapture`` reads).
        out_dir: output folder (see the module's docstring); existing files of the same names are replaced.
        calib: official calibration XML or BrnoCompSpeed JSON (read for each image size).
        scene: scene YAML whose camera is used; the frames must have its image size.
        batch: images per network call.
        stride: every ``stride``-th frame (or image of a folder).
        max_frames: at most this many frames.
        video_out: for a video input, write ``annotated.mp4``; False writes ``vis/{frame}.jpg`` instead.
        progress: a tqdm bar (folders and videos).
        score_threshold, K: decoding settings (default: the checkpoint's ``eval`` section).
        device: torch device (default: CUDA when present, else CPU).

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
    if score_threshold is not None and not 0.0 <= float(score_threshold) <= 1.0:
        raise ValueError(f"score threshold must lie in [0, 1], got {score_threshold}")
    checkpoint = Path(checkpoint)
    if not checkpoint.is_file():
        raise FileNotFoundError(f"{checkpoint}: checkpoint not found")
    cameras = _Cameras(calib, scene)
    source = open_input(input_path, int(stride), None if max_frames is None else int(max_frames))
    out = Path(out_dir)
    as_video = source.kind == "video" and video_out

    from tqdm import tqdm

    from ..decode import detections_to_annotation
    from ..io.svld3d import write_annotation, write_calibration
    from ..io.video import write_image_atomic

    state = {"predictor": None, "frames": 0, "detections": 0, "net": 0.0, "video": None, "times": []}
    footprints: list[tuple[str, np.ndarray]] = []
    camera_feet: list[np.ndarray] = []
    cv2 = _cv2()

    def load_predictor():
        import torch

        from .inference import Predictor

        dev = device or ("cuda" if torch.cuda.is_available() else "cpu")
        return Predictor.from_checkpoint(checkpoint, device=dev, K=K, score_threshold=score_threshold)

    def flush(pending, jsonl):
        if not pending:
            return
        predictor = state["predictor"]
        dets = predictor([f.image for f, _, _ in pending], [cam.P for _, cam, _ in pending])
        state["net"] += predictor.last_seconds
        state["times"].append((len(pending), predictor.last_seconds))
        from ..geometry import box_corners_bev

        for (frame, cam, calib_name), det in zip(pending, dets):
            h, w = frame.image.shape[:2]
            image_file = out / "JPEGImages" / f"{frame.name}.jpg"
            if frame.source is not None and frame.source.suffix.lower() in (".jpg", ".jpeg"):
                write_bytes_atomic(image_file, frame.source.read_bytes())
            else:
                write_image_atomic(image_file, np.ascontiguousarray(frame.image[..., ::-1]), jpeg_quality=95)
            ann = detections_to_annotation(det, f"JPEGImages/{frame.name}.jpg", f"Calib/{calib_name}.xml", (w, h, 3), cam.P)
            write_annotation(ann, out / "Annotations" / f"{frame.name}.xml")
            for rec in detection_records(frame.name, det):
                jsonl.write(json.dumps(rec) + "\n")
            picture = draw_detections(frame.image, det)
            if as_video:
                if state["video"] is None:
                    fps = (source.fps or 25.0) / stride
                    state["video"] = stack.enter_context(_closing_video(_VideoOut(out, max(fps, 1.0), (w, h))))
                if (w, h) != state["video"].size:
                    picture = cv2.resize(picture, state["video"].size, interpolation=cv2.INTER_AREA)
                state["video"].write(picture)
            else:
                write_image_atomic(out / "vis" / f"{frame.name}.jpg", np.ascontiguousarray(picture[..., ::-1]), jpeg_quality=90)
            if len(det):
                corners = box_corners_bev(det.box3d)
                footprints.extend(zip(det.names, corners))
            state["frames"] += 1
            state["detections"] += len(det)
            bar.update(1)
            bar.set_postfix(det=state["detections"], refresh=False)
        pending.clear()

    # the first frame is read and its camera checked before anything is written (a size mismatch writes nothing)
    frames = iter(source.frames)
    first = next(frames)
    cameras.get(first.image.shape[1::-1], first.name)
    frames = itertools.chain([first], frames)
    state["predictor"] = load_predictor()  # a bad checkpoint fails here, before anything is written
    written_calibs: set[str] = set()
    interrupted = False
    pending: list = []
    bar = tqdm(total=source.total, unit="frame", desc="predict", dynamic_ncols=True,
               disable=not progress or source.kind == "image")
    try:
        with ExitStack() as stack:
            jsonl_tmp = stack.enter_context(_atomic_after_mkdir(out / "detections.jsonl"))
            jsonl = stack.enter_context(open(jsonl_tmp, "w", encoding="utf-8", newline="\n"))
            try:
                for frame in frames:
                    h, w = frame.image.shape[:2]
                    cam, calib_name = cameras.get((w, h), frame.name)
                    if calib_name not in written_calibs:
                        write_calibration(cam, out / "Calib" / f"{calib_name}.xml")
                        camera_feet.append(cam.center)
                        written_calibs.add(calib_name)
                    pending.append((frame, cam, calib_name))
                    if len(pending) >= batch:
                        flush(pending, jsonl)
                flush(pending, jsonl)
            except KeyboardInterrupt:  # Ctrl-C on a long video: keep (and close properly) what is done
                interrupted = True
                pending.clear()
    finally:
        bar.close()
    title = f"{state['frames']} frames, {state['detections']} detections ({Path(input_path).name})"
    plot_bev(footprints, camera_feet, out / "bev.png", title)
    video = state["video"].path if state["video"] is not None else None
    return PredictResult(out_dir=out, kind=source.kind, frames=state["frames"], detections=state["detections"],
                         network_seconds=state["net"], total_seconds=time.perf_counter() - t_start,
                         batch_times=state["times"], video_path=video, interrupted=interrupted,
                         files={"jsonl": out / "detections.jsonl", "bev": out / "bev.png"})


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

"""A camera's size calibration: the sizes a model decodes on that camera's real frames, mapped to its labels' sizes.

A model trained on synthetic frames reads a vehicle's size off its look. On the
real frames of a camera that look can differ from the synthetic one in a way
that biases every size the same way (on scene A's real view the cars come out
about 0.9 of the official labels' mean size: docs/synthetic_to_real.md, "Sizes calibrated to the
camera"), and a box 0.9 of another's size in every dimension overlaps it by 3D
IoU 0.73 at best. This is the *output transformation* of cross-domain 3D
detection (Wang et al., "Train in Germany, Test in the USA: Making 3D Object
Detectors Generalize", CVPR 2020): the mean size of the target domain's labels
is known, so the predictions are mapped to it.

``centerloc3d calibrate-sizes --checkpoint C FRAMES --reference LABELS --out C2``
runs the model at its operating point on unlabelled frames of the camera
(:func:`detected_sizes`, the network's own sizes), reads the sizes of
reference labels of the camera (:func:`reference_sizes`: an SVLD-3D root or
annotation, or an official ``DATA2021_*.txt`` list; only their sizes are used,
not their images), and writes a copy of the checkpoint whose
``eval.size_scale`` holds, per class with enough of both, the factors
``reference mean / detected mean`` of ``(l, w, h)`` (:func:`size_factors`).
Every later ``predict``, ``eval`` and ``pseudo-label`` of that copy decodes
each box of the class that much larger (or smaller), and places it by
``eval.size_anchor`` (:func:`centerloc3d.decode.decode`): by default scaled
about the centre of its bottom face, where the network's box stood, or,
with ``--anchor centroid``, its 2D centroid back-projected at the calibrated
half height (the paper's eq. 6 with the calibrated height, so a box
calibrated taller stands nearer the camera; measured on scene A's real
frames in docs/synthetic_to_real.md, "The calibrated box placed from its
centroid"). ``--raw-sizes`` decodes the network's own sizes again. The frames measured should be other
frames than those evaluated; the factors are read off the model's own
detections, so no label of the measured frames is needed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..constants import CLASS_NAMES, SIZE_ANCHORS

FACTOR_BOUNDS = (2.0 / 3.0, 1.5)  # a calibration outside this is a wrong reference, not a look: refused
MIN_COUNT = 5  # least detections (and reference labels) of a class to calibrate it

__all__ = ["reference_sizes", "detected_sizes", "size_factors", "calibrate_checkpoint", "FACTOR_BOUNDS", "MIN_COUNT"]


def reference_sizes(path) -> dict[str, np.ndarray]:
    """``{type: (N, 3) (l, w, h) m}`` of the labels of ``path``: an SVLD-3D root (its ``Annotations/*.xml``), one
    annotation XML, or an official ``DATA2021_*.txt`` list. Raises ValueError when it holds no label."""
    from ..io.svld3d import read_annotation, read_flat_list

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: reference labels not found (an SVLD-3D root, an annotation XML or a "
                                f"DATA2021_*.txt list)")
    if path.is_dir():
        files = sorted((path / "Annotations").glob("*.xml"))
        objects = [o for f in files for o in read_annotation(f).objects]
    elif path.suffix.lower() == ".txt":
        objects = [o for _, _, objs in read_flat_list(path) for o in objs]
    else:
        objects = read_annotation(path).objects
    sizes: dict[str, list] = {}
    for o in objects:
        sizes.setdefault(o.type, []).append(np.asarray(o.dims, dtype=np.float64))
    if not sizes:
        raise ValueError(f"{path}: no labelled vehicle to take reference sizes from")
    return {t: np.stack(v) for t, v in sizes.items()}


def detected_sizes(checkpoint, input_path, calib=None, scene=None, ground=None, progress: bool = True,
                   score_threshold: float | None = None) -> tuple[dict[str, np.ndarray], int]:
    """``({type: (N, 3) (l, w, h) m}, frames)``: the network's own sizes (no size calibration) of the detections of
    ``checkpoint`` at its operating point (``eval.predict_threshold``, or ``score_threshold``) on the frames of
    ``input_path`` (an image, a folder or a video); ``calib`` / ``scene`` / ``ground``: the frames' camera, as for
    :func:`~centerloc3d.engine.predict.predict`."""
    from tqdm import tqdm

    from .inference import Predictor
    from .predict import FrameCameras, open_input

    predictor = Predictor.from_checkpoint(checkpoint, operating_point=True, raw_sizes=True,
                                          score_threshold=score_threshold, max_distance=False)  # every detection
    cameras = FrameCameras(calib=calib, scene=scene, ground=ground)
    source = open_input(input_path)
    sizes: dict[str, list] = {}
    frames = 0
    for frame in tqdm(source.frames, total=source.total, desc="sizes", unit="frame", disable=not progress,
                      dynamic_ncols=True):
        cam, _ = cameras.get((frame.image.shape[1], frame.image.shape[0]), frame.name)
        det = predictor([frame.image], [cam.P])[0]
        for name, dims in zip(det.names, det.dims):
            sizes.setdefault(name, []).append(dims)
        frames += 1
    return {t: np.stack(v) for t, v in sizes.items()}, frames


def size_factors(detected: dict[str, np.ndarray], reference: dict[str, np.ndarray], min_count: int = MIN_COUNT,
                 bounds: tuple[float, float] = FACTOR_BOUNDS) -> tuple[dict[str, list[float]], dict[str, dict]]:
    """``(size_scale, table)``: per class of :data:`CLASS_NAMES` with at least ``min_count`` detections and reference
    labels, the factors ``mean(reference) / mean(detected)`` of ``(l, w, h)``; ``table``: per class the counts, the
    means (m), the factors or None and why not.

    Raises ValueError when a factor falls outside ``bounds``: sizes that far apart are another camera's or another
    convention's labels, not a look to correct.
    """
    if int(min_count) < 1:
        raise ValueError(f"min_count must be >= 1, got {min_count}")
    size_scale, table = {}, {}
    for name in CLASS_NAMES:
        det = np.asarray(detected.get(name, np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
        ref = np.asarray(reference.get(name, np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
        row = {"detected": len(det), "reference": len(ref),
               "detected_mean": det.mean(0).tolist() if len(det) else None,
               "reference_mean": ref.mean(0).tolist() if len(ref) else None, "factors": None, "why": None}
        if len(det) < min_count or len(ref) < min_count:
            row["why"] = f"fewer than {min_count} detections or reference labels"
        else:
            factors = ref.mean(0) / det.mean(0)
            if not np.all(np.isfinite(factors)) or np.any(factors < bounds[0]) or np.any(factors > bounds[1]):
                raise ValueError(
                    f"{name}: the reference labels' mean size {np.round(ref.mean(0), 2).tolist()} m is "
                    f"{np.round(factors, 3).tolist()} times the detected {np.round(det.mean(0), 2).tolist()} m, outside "
                    f"[{bounds[0]:.2f}, {bounds[1]:.2f}]: are the reference labels of this camera, and the frames too?")
            row["factors"] = [float(f) for f in factors]
            size_scale[name] = row["factors"]
        table[name] = row
    return size_scale, table


def calibrate_checkpoint(checkpoint, input_path, reference, out, calib=None, scene=None, ground=None,
                         min_count: int = MIN_COUNT, progress: bool = True, score_threshold: float | None = None,
                         anchor: str = "bottom") -> dict:
    """Write to ``out`` (atomically; it may be ``checkpoint`` itself) a copy of ``checkpoint`` whose
    ``eval.size_scale`` maps its sizes on the frames of ``input_path`` to those of the ``reference`` labels
    (:func:`detected_sizes`, :func:`reference_sizes`, :func:`size_factors`); returns the record it also keeps in the
    checkpoint under ``size_calibration``: the frames, the reference, ``size_scale``, ``anchor`` and the per-class
    table.

    The measure is always of the network's own sizes, so calibrating a calibrated checkpoint again gives the same
    factors. No class calibrated (too few detections) leaves ``eval.size_scale`` None. ``score_threshold``: the
    detections measured (default: the checkpoint's operating point, ``eval.predict_threshold``). ``anchor``: what the
    calibration keeps of a decoded box (``eval.size_anchor``: ``'bottom'``, its bottom face's centre, or
    ``'centroid'``, its 2D centroid, back-projected at the calibrated half height; :func:`centerloc3d.decode.decode`).
    """
    from .checkpoint import load_checkpoint, save_checkpoint

    if anchor not in SIZE_ANCHORS:
        raise ValueError(f"anchor must be one of {', '.join(SIZE_ANCHORS)}, got {anchor!r}")
    reference_dims = reference_sizes(reference)  # a bad reference fails before the frames are run
    # (the Predictor refuses a file that is not a training checkpoint)
    detected, frames = detected_sizes(checkpoint, input_path, calib=calib, scene=scene, ground=ground, progress=progress,
                                      score_threshold=score_threshold)
    size_scale, table = size_factors(detected, reference_dims, min_count=min_count)
    state = load_checkpoint(checkpoint)  # all of it (optimiser state included): the copy is a whole checkpoint
    record = {"frames": str(input_path), "n_frames": frames, "reference": str(reference), "min_count": int(min_count),
              "score_threshold": score_threshold, "anchor": anchor,
              "size_scale": size_scale or None, "classes": table}
    state["config"].setdefault("eval", {})["size_scale"] = size_scale or None
    state["config"]["eval"]["size_anchor"] = anchor
    state["size_calibration"] = record
    save_checkpoint(out, state)
    return record


def calibration_table(record: dict) -> str:
    """The per-class lines of a :func:`calibrate_checkpoint` record, for the terminal."""
    lines = []
    for name, row in record["classes"].items():
        if row["factors"] is None:
            lines.append(f"  {name}: {row['detected']} detections, {row['reference']} reference labels: not calibrated "
                         f"({row['why']})")
        else:
            fmt = lambda v: " x ".join(f"{x:.2f}" for x in v)  # noqa: E731
            lines.append(f"  {name}: {row['detected']} detections {fmt(row['detected_mean'])} m, {row['reference']} "
                         f"reference labels {fmt(row['reference_mean'])} m -> factors (l, w, h) "
                         f"{', '.join(f'{f:.3f}' for f in row['factors'])}")
    return "\n".join(lines)

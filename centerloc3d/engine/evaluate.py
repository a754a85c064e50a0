"""Evaluation of a checkpoint on an SVLD-3D split with the paper's metrics.

Truth boxes come from each label's ``vertex3d`` (or, for labels without 3D,
from its base point and dimensions). Detections are made on the ORIGINAL
images (letterboxed inside the predictor) and compared in world
coordinates. The region ``D_r`` of a scene (for P_loc) comes from
``--region``, else from the scene file recorded in a synthetic dataset's
manifest; a scene with neither is refused before anything runs (P_loc
depends on it: no default is guessed).

Files that cannot be evaluated (an annotation that does not parse, a missing
or undecodable image, a JPEG cut short) are left out of every figure and
listed: ``settings["skipped_files"]`` (one message naming each file),
``settings["n_skipped_files"]``, a line in ``report.md`` and a warning.
"""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..data.dataset import Source, SVLD3DDataset
from ..geometry import box_2d, box_from_base_point, boxes_from_vertices
from ..io.files import write_text_atomic
from ..metrics import evaluate, write_report
from .inference import Predictor, training_state

log = logging.getLogger(__name__)


def scene_regions(root, scenes, region=None) -> dict:
    """``{scene: (D_ry, D_rx)}``: ``region`` for all, else from the scene files in the dataset's ``manifest.json``.

    Raises:
        ValueError: a scene without a region (no manifest, the scene not in it, its scene file unreadable),
            naming the scene and the reason and asking for ``--region``.
    """
    if region is not None:
        return {s: tuple(float(v) for v in region) for s in scenes}
    found, why = {}, {}
    manifest = Path(root) / "manifest.json"
    if manifest.exists():
        from ..scene import load_scene

        try:
            entries, default = json.loads(manifest.read_text()).get("datasets", []), f"{manifest} does not list it"
        except (OSError, ValueError, AttributeError) as exc:
            entries, default = [], f"{manifest} is unreadable ({exc})"
        for entry in entries:
            name = entry.get("scene") if isinstance(entry, dict) else None
            try:
                sc = load_scene(entry["scene_file"])
                found[name] = (float(sc.region.along), float(sc.region.across))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                why[name] = f"its scene file in {manifest} cannot be read ({exc})"
    else:
        default = f"{root} has no manifest.json (only simgen datasets record their scene files)"
    missing = [s for s in scenes if s not in found]
    if missing:
        reasons = "; ".join(f"scene '{s}': {why.get(s, default)}" for s in missing)
        raise ValueError(f"no region D_r known for {len(missing)} scene(s) ({reasons}): P_loc needs it, "
                         f"pass --region ALONG ACROSS (metres)")
    return {s: found[s] for s in scenes}


def truth_of(sample) -> dict:
    """Truth boxes of a sample at its original size."""
    if sample.vertex3d is not None:
        v3 = sample.vertex3d
    elif len(sample):
        v3 = box_from_base_point(sample.P, sample.base_point, sample.dims, sample.perspective)
    else:
        v3 = np.zeros((0, 8, 3))
    return {"boxes3d": boxes_from_vertices(v3).reshape(-1, 7), "boxes2d": box_2d(sample.vertex2d).reshape(-1, 4),
            "cls": sample.cls.astype(int)}


def _operating_threshold(checkpoint, asked: float | None, score_threshold: float) -> float | None:
    """The operating point to report: ``asked``, else the checkpoint's ``eval.predict_threshold`` (None: none).

    Raises:
        ValueError: ``asked`` below ``score_threshold`` (the decoding drops what it would count). The checkpoint's own
            operating point below it only leaves the section out, with a warning.
    """
    if asked is not None:
        if asked < score_threshold:
            raise ValueError(f"operating threshold {asked:g} is below the decoding's score threshold "
                             f"{score_threshold:g}: lower --score-threshold to evaluate it")
        return float(asked)
    own = training_state(checkpoint)["config"].get("eval", {}).get("predict_threshold")
    if own is not None and own < score_threshold:
        log.warning("no operating-point section: the checkpoint's eval.predict_threshold %g is below the score "
                    "threshold %g of this evaluation", own, score_threshold)
        return None
    return own


def detections_of(det) -> dict:
    return {"boxes3d": det.box3d.reshape(-1, 7), "boxes2d": box_2d(det.vertex2d).reshape(-1, 4),
            "cls": det.cls.astype(int), "scores": det.score}


def evaluate_checkpoint(checkpoint, root, split: str | None = "test", out_dir=None, region=None, one_to_one: bool = True,
                        K: int | None = None, score_threshold: float | None = None, flat_list=None,
                        progress: bool = True, one_class_per_peak: bool | None = None, runtime: str = "torch",
                        onnx=None, placement: str | None = None, operating_threshold: float | None = None,
                        raw_sizes: bool = False, far_view=None, size_anchor: str | None = None,
                        max_distance=None) -> dict:
    """Run a checkpoint over a split and write ``metrics.json``, ``report.md`` and plots into ``out_dir``.

    ``operating_threshold``: the score of the report's operating-point section (truths found and detections on
    nothing at that score, by distance; :mod:`centerloc3d.metrics.operating_point`); None: the checkpoint's
    ``eval.predict_threshold``, and no such section when it has none.

    ``K``, ``score_threshold``, ``one_class_per_peak``, ``placement``: decoding settings replacing the checkpoint's
    (None: its own); ``raw_sizes``: the network's sizes, without the checkpoint's size calibration (``eval.size_scale``);
    ``size_anchor``: what that calibration keeps of a box (``'bottom'`` or ``'centroid'``; None: ``eval.size_anchor``);
    ``far_view``: a :class:`~centerloc3d.engine.far_view.FarView` replacing the checkpoint's ``eval.far_view``, False for the
    main view alone, None for the checkpoint's; ``max_distance``: the reporting range replacing the checkpoint's
    ``eval.max_distance`` (m, False for no limit, None for the checkpoint's): detections beyond it are dropped, the
    truths there stay (missed).
    ``runtime``, ``onnx``: the network runner, as for :meth:`Predictor.from_checkpoint` (``'onnxruntime'`` with ``onnx``
    an exported model of this checkpoint, float32 or INT8, or None to export it on the fly); the preprocessing,
    decoding and metrics are the same for every runtime.
    """
    if onnx is not None and runtime != "onnxruntime":
        raise ValueError(f"--onnx {onnx} needs --runtime onnxruntime")
    predictor = Predictor.from_checkpoint(checkpoint, runtime=runtime, onnx=onnx, K=K, score_threshold=score_threshold,
                                          one_class_per_peak=one_class_per_peak, placement=placement, raw_sizes=raw_sizes,
                                          far_view=far_view, size_anchor=size_anchor, max_distance=max_distance)
    operating_threshold = _operating_threshold(checkpoint, operating_threshold, predictor.score_threshold)
    dataset = SVLD3DDataset([Source(str(root), split=split, flat_list=flat_list)], input_size=predictor.input_size,
                            resize=predictor.resize, crop=predictor.crop, augment=None)
    regions = scene_regions(root, sorted({e.calib.stem for e in dataset.entries}), region)  # refused before the run
    detections, truths, scene_of, seconds = [], [], [], []
    for i in tqdm(range(len(dataset)), desc="evaluating", unit="image", disable=not progress, dynamic_ncols=True):
        try:
            sample = dataset.load_sample(i)
        except (OSError, ValueError) as exc:
            dataset.report_unreadable(dataset.entries[i].image, str(exc))
            continue
        det = predictor([sample.image], [sample.P])[0]
        seconds.append(predictor.last_seconds)
        detections.append(detections_of(det))
        truths.append(truth_of(sample))
        scene_of.append(dataset.entries[i].calib.stem)
    if not truths:
        raise ValueError(f"{root}: no image of split {split!r} could be evaluated ({len(dataset.skipped)} skipped)")
    regions = {s: regions[s] for s in sorted(set(scene_of))}
    result = evaluate(detections, truths, regions, scene_of, one_to_one=one_to_one,
                      operating_threshold=operating_threshold)
    fps = 1.0 / float(np.mean(seconds[1:] if len(seconds) > 1 else seconds))
    result["settings"].update({"checkpoint": str(checkpoint), "root": str(root), "split": split, "fps": fps,
                               "runtime": runtime, "onnx": None if onnx is None else str(onnx),
                               "K": predictor.K, "score_threshold": predictor.score_threshold,
                               "one_class_per_peak": predictor.one_class_per_peak, "placement": predictor.placement,
                               "size_scale": predictor.size_scale, "size_anchor": predictor.size_anchor,
                               "far_view": None if predictor.far_view is None else predictor.far_view.to_config(),
                               "max_distance": predictor.max_distance,
                               "regions": {k: list(v) for k, v in regions.items()},
                               "skipped_files": list(dataset.skipped), "n_skipped_files": len(dataset.skipped)})
    if out_dir is not None:
        write_report(result, out_dir)
        _append_fps(Path(out_dir) / "report.md", fps, len(seconds), dataset.skipped)
    return result


def skipped_line(skipped) -> str:
    """One line saying how many files were left out of the evaluation and which (empty when none)."""
    if not skipped:
        return ""
    return f"Skipped {len(skipped)} file(s), left out of every figure above: " + "; ".join(skipped)


def _append_fps(report: Path, fps: float, images: int, skipped=()) -> None:
    text = report.read_text(encoding="utf-8")
    text += f"\nSpeed: {fps:.2f} FPS (network + decoding, per image, batch 1, {images} images, this machine).\n"
    if skipped:
        text += f"\n{skipped_line(skipped)}\n"
    write_text_atomic(report, text)


def headline(result: dict) -> str:
    """One line with the paper's headline figures (overall, all classes)."""
    a = result["overall"]["all"]
    pick = lambda k, m: a.get(k, {}).get(m, float("nan")) if isinstance(a.get(k), dict) else float("nan")
    return (f"AP3D@0.5 {pick('AP3D@0.5', '11point'):.3f} (11-pt) / {pick('AP3D@0.5', 'all'):.3f} (all-pt), "
            f"AP3D@0.7 {pick('AP3D@0.7', '11point'):.3f} / {pick('AP3D@0.7', 'all'):.3f}, "
            f"AP2D@0.7 {pick('AP2D@0.7', 'all'):.3f}, {_localisation(a)}, "
            f"{result['settings'].get('fps', float('nan')):.1f} FPS")


def _localisation(a: dict) -> str:
    """``P_loc, P_dim, E_loc`` of the matched detections, or that none matched (no figure to give, not NaN)."""
    p_loc = a.get("P_loc")
    if p_loc is None or p_loc != p_loc:
        return "P_loc / P_dim / E_loc: no detection matched a vehicle"
    return f"P_loc {p_loc:.4f}, P_dim {a['P_dim']:.4f}, E_loc {a['E_loc']:.3f} m"

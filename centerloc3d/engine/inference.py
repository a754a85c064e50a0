"""Inference shared by evaluation and prediction: a model from a checkpoint, images in, detections out.

The network sees each image letterboxed (or resized, as in training) to
its input size; its detections come back in the ORIGINAL image's pixels and
in world coordinates of that image's camera (``P`` of the original image).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from ..data.dataset import normalize_image
from ..data.sample import Sample
from ..data.transforms import crop_box, to_input_size
from ..decode import Detections, decode, size_scale_matrix
from ..geometry.road_frame import distance_from_foot
from ..model import CenterLoc3D
from ..model.ensemble import CenterLoc3DEnsemble
from .checkpoint import ENSEMBLE_KEY, is_ensemble, load_checkpoint
from .far_view import FarView, merge_views


def training_state(checkpoint) -> dict:
    """The state a checkpoint written by ``centerloc3d train`` holds (memory-mapped: only what is used is read)."""
    state = load_checkpoint(checkpoint, mmap=True)
    if "model" not in state or "config" not in state:
        raise ValueError(f"{checkpoint}: not a centerloc3d training checkpoint (no 'model' / 'config')")
    return state


def model_section(config: dict) -> dict:
    """A training config's ``model`` section without ``pretrained`` (the architecture; the weights come from the
    checkpoint)."""
    return {k: v for k, v in (config.get("model") or {}).items() if k != "pretrained"}


def model_from_state(state: dict, device: str | torch.device = "cpu") -> CenterLoc3D | CenterLoc3DEnsemble:
    """The network of a :func:`training_state`, in eval mode on ``device`` (an ensemble checkpoint's:
    a :class:`~centerloc3d.model.ensemble.CenterLoc3DEnsemble` of its members)."""
    model_cfg = model_section(state["config"])
    if is_ensemble(state):
        model = CenterLoc3DEnsemble([CenterLoc3D.from_config(model_cfg)
                                     for _ in range(int(state[ENSEMBLE_KEY]["members"]))])
    else:
        model = CenterLoc3D.from_config(model_cfg)
    model.load_state_dict(state["model"])
    return model.to(device).eval()


def load_model(checkpoint, device: str | torch.device = "cpu") -> tuple[CenterLoc3D, dict]:
    """``(model in eval mode, training config dict)`` of a checkpoint written by ``centerloc3d train``."""
    state = training_state(checkpoint)
    return model_from_state(state, device), state["config"]


def input_settings(data: dict) -> dict:
    """``input_size``, ``resize``, ``crop`` and ``far_stretch`` of a checkpoint's ``data`` config section (a mapping),
    as the Predictor and the INT8 calibration build each input from them (the dataset's defaults where absent)."""
    return {"input_size": tuple(data.get("input_size", (512, 512))), "resize": data.get("resize", "letterbox"),
            "crop": None if data.get("crop") is None else tuple(data["crop"]),
            "far_stretch": None if data.get("far_stretch") is None else tuple(data["far_stretch"])}


@dataclass
class Predictor:
    """Runs a model on images of known cameras.

    Args:
        model: a :class:`CenterLoc3D` in eval mode.
        input_size: ``(W, H)`` of the network input.
        resize: ``'letterbox'`` or ``'resize'`` (as in training).
        crop: ``(left, top, right, bottom)`` fractions of each image kept before the resize (as in training), or None.
        far_stretch: ``(top, center)`` of the stretch after the resize (``data.far_stretch``, as in training), or None.
        K, score_threshold, one_class_per_peak, placement: decoding settings (see :func:`~centerloc3d.decode.decode`).
        size_scale: ``{class: (l, w, h) factors}``, the camera's size calibration (``eval.size_scale``), or None.
        size_anchor: what the size calibration keeps of a box, ``'bottom'`` or ``'centroid'`` (``eval.size_anchor``).
        far_view: a :class:`~centerloc3d.engine.far_view.FarView` or its ``eval.far_view`` mapping: the network also
            runs on that window of each image and its detections replace the main view's far ones; None or False: one view.
        max_distance: the reporting range (m, ``eval.max_distance``): detections whose box centre stands farther from
            the camera's foot (:func:`~centerloc3d.geometry.road_frame.distance_from_foot` of each image's ``P``) are dropped (after the far view's merge); None or False: no limit.
        channels_last: run in channels-last memory format (faster on CPU).
        runner: the network runner, ``images (B, 3, H, W) -> dict of head maps``
            (:class:`~centerloc3d.engine.onnx_export.TorchRunner` of ``model`` when None, or an
            :class:`~centerloc3d.engine.onnx_export.OnnxRuntimeRunner`); everything else (resize, crop,
            normalisation, decoding) is the Predictor's, the same for every runtime.
    """

    model: CenterLoc3D | None
    input_size: tuple[int, int]
    resize: str = "letterbox"
    crop: tuple[float, float, float, float] | None = None
    far_stretch: tuple[float, float] | None = None
    K: int = 100
    score_threshold: float = 0.1
    one_class_per_peak: bool = False
    placement: str = "centroid"
    size_scale: dict | None = None
    size_anchor: str = "bottom"
    far_view: FarView | None = None
    max_distance: float | None = None
    channels_last: bool = True
    runner: object = None

    @classmethod
    def from_checkpoint(cls, checkpoint, device="cpu", runtime: str = "torch", onnx=None, dynamic_batch: bool = False,
                        spin: bool = False, threads: int | None = None, operating_point: bool = False,
                        raw_sizes: bool = False, **overrides) -> "Predictor":
        """The Predictor of a checkpoint with its data and eval settings.

        ``runtime``: ``'torch'`` or ``'onnxruntime'`` (CPU; ``onnx``: an exported model of this checkpoint, float32
        or INT8 (``centerloc3d export --int8``), or None to export it into a cache file next to the checkpoint,
        ``dynamic_batch`` for batches of any size; ``threads``: its intra-op threads (None: one per core); ``spin``:
        whether they spin between calls, see :class:`~centerloc3d.engine.onnx_export.OnnxRuntimeRunner`: off by
        default, spinning they slow the Predictor's own preprocessing and decoding (torch) down, measured 2-20x);
        ``operating_point``: the score threshold is the config's ``eval.predict_threshold`` where it has one (the
        model's operating point, for predictions) instead of ``eval.score_threshold`` (for evaluation);
        ``raw_sizes``: decode the network's sizes, without the checkpoint's size calibration (``eval.size_scale``);
        ``far_view``: replaces the checkpoint's ``eval.far_view`` (a :class:`FarView`, or False for the main view alone);
        ``max_distance``: replaces the checkpoint's ``eval.max_distance`` (metres, or False for no limit).
        """
        from .onnx_export import check_runtime

        if check_runtime(runtime) == "onnxruntime" and device not in (None, "cpu"):
            raise ValueError(f"--runtime onnxruntime runs on the CPU only, got --device {device}")
        state = training_state(checkpoint)
        cfg = state["config"]
        data, ev = cfg.get("data", {}), cfg.get("eval", {})
        kw = dict(**input_settings(data), K=ev.get("K", 100), score_threshold=(ev["predict_threshold"] if operating_point
                                                       and ev.get("predict_threshold") is not None
                                                       else ev.get("score_threshold", 0.1)),
                  one_class_per_peak=bool(ev.get("one_class_per_peak", False)),
                  placement=ev.get("placement", "centroid"),
                  size_scale=None if raw_sizes else ev.get("size_scale"),
                  size_anchor=ev.get("size_anchor", "bottom"),
                  far_view=ev.get("far_view"), max_distance=ev.get("max_distance"))
        kw.update({k: v for k, v in overrides.items() if v is not None})
        if runtime == "onnxruntime":
            from ..io.files import file_digest
            from .onnx_export import OnnxRuntimeRunner, cached_export

            if onnx is None:  # the torch network is built only when the export is not cached yet
                path = cached_export(checkpoint, lambda: model_from_state(state, "cpu"), kw["input_size"], dynamic_batch)
                runner = OnnxRuntimeRunner(path, threads, spin)
            else:
                runner = OnnxRuntimeRunner(onnx, threads, spin)
                sha = runner.metadata.get("centerloc3d.checkpoint_sha256")
                if sha is not None and sha != file_digest(checkpoint):
                    raise ValueError(f"--onnx {onnx}: exported from another checkpoint than {checkpoint} "
                                     f"(export it again with 'centerloc3d export')")
            kw["input_size"] = runner.input_size  # the exported graph's (the checkpoint's unless export --input-size)
            return cls(None, runner=runner, **kw)
        return cls(model_from_state(state, device), **kw)

    def __post_init__(self):
        if self.far_view is False:  # the override for "the main view alone"
            self.far_view = None
        elif not isinstance(self.far_view, FarView):
            self.far_view = FarView.from_config(self.far_view)  # a config mapping, or None
        if self.max_distance is False:  # the override for "no limit"
            self.max_distance = None
        if self.max_distance is not None and not (math.isfinite(self.max_distance) and self.max_distance > 0):
            raise ValueError(f"max_distance must be a finite distance > 0 (m) or None, got {self.max_distance!r}")
        self._size_factors = size_scale_matrix(self.size_scale)
        if self.runner is None:
            from .onnx_export import TorchRunner

            self.runner = TorchRunner(self.model, self.channels_last)
            self.model = self.runner.model
        self.last_seconds = 0.0

    @property
    def device(self):
        return self.runner.device

    @torch.no_grad()
    def __call__(self, images: list[np.ndarray], P: list[np.ndarray]) -> list[Detections]:
        """Detections of uint8 RGB ``images`` whose cameras are ``P`` (each ``(3, 4)``, original pixels)."""
        self.last_seconds = 0.0
        dets = self._view(images, P, self.crop, self.far_stretch)
        if self.far_view is not None:
            far = self._view(images, P, self.far_view.crop)
            dets = [merge_views(d, f, p, crop_box((im.shape[1], im.shape[0]), self.far_view.crop), self.far_view)
                    for d, f, p, im in zip(dets, far, P, images)]
        if self.max_distance is None:
            return dets
        return [d.select(distance_from_foot(p, d.center3d) <= self.max_distance) for d, p in zip(dets, P)]

    def _view(self, images, P, crop, far_stretch=None) -> list[Detections]:
        """The detections of one view: each image's ``crop`` resized to the input size (then ``far_stretch``;
        ``last_seconds`` += its time)."""
        samples = [to_input_size(_bare_sample(im, p), self.input_size, self.resize, crop, far_stretch)
                   for im, p in zip(images, P)]
        x = torch.stack([normalize_image(s.image) for s in samples])
        t0 = time.perf_counter()
        out = self.runner(x)
        dets = decode(out, torch.from_numpy(np.stack([s.P for s in samples])),
                      torch.from_numpy(np.stack([s.A for s in samples])), K=self.K, score_threshold=self.score_threshold,
                      one_class_per_peak=self.one_class_per_peak, placement=self.placement,
                      size_scale=self._size_factors, size_anchor=self.size_anchor)
        self.last_seconds += time.perf_counter() - t0
        return dets


def _bare_sample(image: np.ndarray, P: np.ndarray) -> Sample:
    z = np.zeros
    return Sample(image=image, P=np.asarray(P, dtype=np.float64), A=np.eye(3), cls=z(0, dtype=np.int64),
                  vertex2d=z((0, 8, 2)), centroid2d=z((0, 2)), dims=z((0, 3)), perspective=z(0), vertex3d=None, center3d=None)

"""The training config (``configs/*.yaml``): one validated schema, errors name the file and the key.

Paths inside a config are relative to the repository root (the working
folder) unless absolute. The ``model`` and ``loss`` sections are passed to
``CenterLoc3D.from_config`` and ``CenterLoc3DLoss.from_config``, which check
their own keys.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..config_schema import ConfigError, build, load_yaml, spec
from ..constants import CLASS_NAMES, PLACEMENTS, SIZE_ANCHORS
from ..data.augment import AugmentConfig


@dataclass(frozen=True)
class SourceSection:
    """One dataset root (or official flat list) with its sampling weight."""

    root: str
    split: str | None = None
    flat_list: str | None = None
    weight: float = field(default=1.0, metadata=spec(gt=0))


@dataclass(frozen=True)
class DataSection:
    train: tuple[SourceSection, ...]
    val: tuple[SourceSection, ...] = ()
    val_fraction: float = field(default=0.1, metadata=spec(gt=0, lt=1, doc="held out of train when val is empty (9:1)"))
    input_size: tuple[int, ...] = field(default=(512, 512), metadata=spec(gt=0, length=2))
    resize: str = field(default="letterbox", metadata=spec(choices=("letterbox", "resize")))
    crop: tuple[float, ...] | None = field(default=None, metadata=spec(ge=0, le=1, length=4, doc=(
        "(left, top, right, bottom) fractions of each image kept before the resize (train, eval, predict)")))
    far_stretch: tuple[float, ...] | None = field(default=None, metadata=spec(ge=0, le=4, length=2, doc=(
        "(top, center): after the resize, a projective stretch that magnifies the top row top times (1-4) about "
        "the column at fraction center (0-1) of the input width and compresses the bottom row top times "
        "vertically, so the far vehicles get more rows (data/transforms.py far_stretch_matrix; not the paper's); "
        "train, eval and predict alike")))
    max_objects: int = field(default=128, metadata=spec(ge=1))
    centroid: str = field(default="projected_center", metadata=spec(choices=("projected_center", "label")))
    workers: int = field(default=2, metadata=spec(ge=0, le=64))

    def check(self):
        if not self.train:
            raise ValueError("data.train: at least one source is needed")
        if any(v % 32 for v in self.input_size):
            raise ValueError(f"data.input_size {list(self.input_size)} must be multiples of 32")
        if self.crop is not None:
            left, top, right, bottom = self.crop
            if not (left < right and top < bottom):
                raise ValueError(f"data.crop {list(self.crop)}: needs left < right and top < bottom")
        if self.far_stretch is not None:
            top, center = self.far_stretch
            if not (1 <= top and center <= 1):
                raise ValueError(f"data.far_stretch {list(self.far_stretch)}: needs top >= 1 and 0 <= center <= 1")


@dataclass(frozen=True)
class AugmentSection:
    enabled: bool = True
    color_jitter: float = field(default=0.3, metadata=spec(ge=0, le=1))
    hue: float = field(default=5.0, metadata=spec(ge=0, le=90))
    flip: float = field(default=0.5, metadata=spec(ge=0, le=1))
    perspective: float = field(default=0.3, metadata=spec(ge=0, le=1))
    perspective_strength: float = field(default=0.04, metadata=spec(ge=0, le=0.3))
    zoom: float = field(default=0.0, metadata=spec(ge=0, le=1, doc=(
        "probability that a training sample's input crop is a random window of it, 1 / zoom_scale its size (not the "
        "paper's: the framing of eval.far_view)")))
    zoom_scale: float = field(default=1.5, metadata=spec(ge=1, le=4))

    def to_augment(self) -> AugmentConfig | None:
        if not self.enabled:
            return None
        return AugmentConfig(self.color_jitter, self.hue, self.flip, self.perspective, self.perspective_strength,
                             self.zoom, self.zoom_scale)


@dataclass(frozen=True)
class ScheduleSection:
    """The paper: Adam lr 1e-3, plateau x0.1 after 3 flat epochs, backbone frozen 60 epochs at batch 16,
    then unfrozen at batch 8 up to 100 epochs, early stop after 7 flat validation epochs."""

    epochs: int = field(default=100, metadata=spec(ge=1))
    frozen_epochs: int = field(default=60, metadata=spec(ge=0))
    batch_size_frozen: int = field(default=16, metadata=spec(ge=1))
    batch_size: int = field(default=8, metadata=spec(ge=1))
    lr: float = field(default=1e-3, metadata=spec(gt=0))
    lr_schedule: str = field(default="plateau", metadata=spec(
        choices=("plateau", "step", "cosine"),
        doc="plateau: x plateau_factor after plateau_patience flat validation epochs (the paper); "
            "step: x step_factor after each epoch count in step_epochs; "
            "cosine: linear warm-up over warmup_steps, then cosine decay, reaching min_lr after the last step"))
    step_epochs: tuple[int, ...] = field(default=(), metadata=spec(ge=1, doc="step only: epochs after which the lr drops"))
    step_factor: float = field(default=0.1, metadata=spec(gt=0, lt=1, doc="step only: factor of each drop"))
    warmup_steps: int = field(default=0, metadata=spec(ge=0, doc="cosine only: steps of linear warm-up"))
    min_lr: float = field(default=0.0, metadata=spec(ge=0, doc="cosine only: the lr the decay ends at"))
    weight_decay: float = field(default=0.0, metadata=spec(ge=0))
    plateau_patience: int = field(default=3, metadata=spec(ge=0))
    plateau_factor: float = field(default=0.1, metadata=spec(gt=0, lt=1))
    early_stop_patience: int = field(default=7, metadata=spec(ge=1))
    steps_per_epoch: int | None = field(default=None, metadata=spec(ge=1, doc="cap on steps per epoch (fast configs)"))
    grad_clip: float | None = field(default=None, metadata=spec(gt=0))
    ema_decay: float | None = field(default=None, metadata=spec(gt=0, lt=1, doc=(
        "validate, draw and save the exponential moving average of the weights over the steps, with this decay "
        "(engine/weight_average.py; e.g. 0.99: about the last 100 steps); None: the trained weights")))
    max_nonfinite_steps: int = field(default=10, metadata=spec(ge=1, doc="stop after this many non-finite losses in a row"))
    amp: bool = field(default=True, metadata=spec(doc="automatic mixed precision (float16) when CUDA is present"))
    cpu_bf16: bool | str = field(default=False, metadata=spec(
        choices=("auto",),
        doc="bfloat16 autocast when training on the CPU (the losses are computed in float32): false (the default: "
            "float32, the same numerics on every CPU), true (forced) or auto (opt-in: on where the CPU runs "
            "bfloat16 natively, AVX512-BF16 / AMX-BF16 / ARM BF16, float32 elsewhere; see engine/precision.py); "
            "a demo step is about 2-2.5x faster on such a CPU, 4-18x slower where bfloat16 is emulated"))
    channels_last: bool = True

    def check(self):
        if self.lr_schedule != "cosine" and (self.warmup_steps or self.min_lr):
            raise ValueError("schedule.warmup_steps and schedule.min_lr apply to lr_schedule: cosine only")
        if self.lr_schedule != "step" and self.step_epochs:
            raise ValueError("schedule.step_epochs applies to lr_schedule: step only")
        if self.lr_schedule == "step" and (not self.step_epochs or list(self.step_epochs) != sorted(set(self.step_epochs))
                                           or self.step_epochs[-1] >= self.epochs):
            raise ValueError(f"schedule.step_epochs must be increasing epoch counts below schedule.epochs "
                             f"({self.epochs}), got {list(self.step_epochs)}")
        if self.min_lr >= self.lr:
            raise ValueError(f"schedule.min_lr {self.min_lr} must be below schedule.lr {self.lr}")


@dataclass(frozen=True)
class EvalSection:
    K: int = field(default=100, metadata=spec(ge=1))
    score_threshold: float = field(default=0.1, metadata=spec(ge=0, le=1, doc=(
        "least score decoded for evaluation (AP is computed over the ranked detections: keep it low)")))
    predict_threshold: float | None = field(default=None, metadata=spec(ge=0, le=1, doc=(
        "the model's operating point: the least score 'centerloc3d predict' keeps by default (None: score_threshold)")))
    one_class_per_peak: bool = field(default=False, metadata=spec(doc=(
        "decode peaks on each cell's best class and keep that class alone (False: peaks per class, CenterNet's)")))
    placement: str = field(default="centroid", metadata=spec(choices=PLACEMENTS, doc=(
        "where a box stands: centroid (the paper's: the 2D centroid back-projected at half the predicted height) "
        "or base (the base head's point, the bottom face's centre, back-projected onto the road; needs "
        "model.base_head: true)")))
    region: tuple[float, ...] | None = field(default=None, metadata=spec(gt=0, length=2, doc="(D_ry, D_rx) m; default: the scenes'"))
    size_scale: dict[str, tuple[float, ...]] | None = field(default=None, metadata=spec(
        choices=CLASS_NAMES, ge=0.5, le=2.0, length=3, doc=(
            "a camera's size calibration: {class: [l, w, h] factors} applied to the decoded sizes, the box placed "
            "by size_anchor (written by 'centerloc3d calibrate-sizes'; None: the network's sizes)")))
    size_anchor: str = field(default="bottom", metadata=spec(choices=SIZE_ANCHORS, doc=(
        "what size_scale keeps of a decoded box: bottom (its bottom face's centre: the box grows upwards where the "
        "network's box stood) or centroid (its 2D centroid, back-projected again at the calibrated half height: "
        "eq. 6 with the calibrated height)")))
    max_distance: float | None = field(default=None, metadata=spec(gt=0, doc=(
        "the model's reporting range: predict and eval drop every box whose centre stands farther than this from "
        "the camera's foot in metres (read off each image's P; in the paper's road frame hypot(x, y), the distance "
        "of the operating-point report); None: no limit. "
        "pseudo-label and calibrate-sizes see every detection")))
    far_view: dict[str, Any] | None = field(default=None, metadata=spec(doc=(
        "a zoomed second view of the far road: {crop: [left, top, right, bottom] fractions of the image, from_m, "
        "margin_m (5), overlap_iou (0.1)}; the network also runs on that window resized to the input size, and its "
        "detections from from_m metres on replace the main view's (engine/far_view.py; None: one view)")))


@dataclass(frozen=True)
class LogSection:
    tensorboard: bool = True
    images: int = field(default=2, metadata=spec(ge=0, doc="validation images drawn to TensorBoard per epoch"))


@dataclass(frozen=True)
class TrainConfig:
    data: DataSection
    seed: int = 0
    model: dict[str, Any] = field(default_factory=dict)
    loss: dict[str, Any] = field(default_factory=dict)
    augment: AugmentSection = field(default_factory=AugmentSection)
    schedule: ScheduleSection = field(default_factory=ScheduleSection)
    eval: EvalSection = field(default_factory=EvalSection)
    log: LogSection = field(default_factory=LogSection)
    source: str = field(default="", compare=False)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source", None)
        return d


def load_train_config(path, overrides: dict | None = None) -> TrainConfig:
    """Read and validate a training config; ``model`` and ``loss`` are checked by building them."""
    path = Path(path)
    data = load_yaml(path)
    if overrides:
        data = merge_config(data, overrides)
    data["source"] = str(path)
    cfg = build(TrainConfig, data, path)
    from ..losses import CenterLoc3DLoss
    from ..model import CenterLoc3D

    unknown = sorted(set(cfg.model) - set(CenterLoc3D.CONFIG_KEYS))
    if unknown:
        raise ConfigError(path, f"model.{unknown[0]}", f"unknown key (known keys: {', '.join(CenterLoc3D.CONFIG_KEYS)})")
    if cfg.eval.placement == "base" and cfg.model.get("base_head") is not True:
        raise ConfigError(path, "eval.placement", "'base' needs the base head: set model.base_head: true")
    from ..model.heads import VERTEX_ORIGINS

    if cfg.model.get("vertex_origin", "image") not in VERTEX_ORIGINS:
        raise ConfigError(path, "model.vertex_origin",
                          f"must be one of {', '.join(VERTEX_ORIGINS)}, got {cfg.model['vertex_origin']!r}")
    from .far_view import FarView

    try:
        FarView.from_config(cfg.eval.far_view)
    except (ValueError, TypeError) as exc:
        raise ConfigError(path, "eval.far_view", str(exc)) from None
    pretrained = cfg.model.get("pretrained")
    if pretrained is not None and not Path(pretrained).exists():
        raise ConfigError(path, "model.pretrained", f"file {pretrained} not found")
    try:
        CenterLoc3DLoss.from_config(cfg.loss)
    except (ValueError, TypeError) as exc:
        raise ConfigError(path, "loss", str(exc)) from None
    return cfg


def merge_config(base: dict, extra: dict) -> dict:
    """``base`` with ``extra``'s keys merged in, nested mappings key by key (a new dict; inputs unchanged)."""
    out = dict(base)
    for k, v in extra.items():
        out[k] = merge_config(out.get(k, {}), v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out

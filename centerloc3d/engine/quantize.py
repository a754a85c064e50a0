"""INT8 post-training (static) quantisation of an exported ONNX model with onnxruntime, calibrated on SVLD-3D frames.

The float32 graph of :func:`~centerloc3d.engine.onnx_export.export_model` is quantised in the QDQ format
(``QuantizeLinear`` / ``DequantizeLinear`` pairs around the quantised operators), weights int8 per output
channel, activations uint8 with ranges calibrated (min / max) on frames of a dataset root. The frames are
preprocessed exactly as :class:`~centerloc3d.engine.inference.Predictor` does (the checkpoint's crop, resize
and normalisation, to the graph's input size).

Kept in float32: the nodes that produce the graph's outputs after the heads' last convolutions (the
heatmap's sigmoid and clamp, the 3x3 peak max-pool) and the heads' last convolutions themselves
(``keep_head_convs_float``), so that the heatmap stays in ``[1e-4, 1 - 1e-4]``, the peak test
``pooled == heatmap`` stays exact and the regressed offsets, vertices and sizes are not rounded to
256 levels. The float model's metadata (the checkpoint's SHA-256: the Predictor's check) is kept, and the
quantisation settings are added to it.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..io.files import atomic_path
from .onnx_export import INPUT_NAME, write_metadata

DEFAULT_CALIB_FRAMES = 64


def calibration_inputs(root, checkpoint, input_size, frames: int = DEFAULT_CALIB_FRAMES, split: str | None = None):
    """``(list of (1, 3, H, W) float32 arrays, list of image paths)``: up to ``frames`` frames of the SVLD-3D ``root``
    (``split`` of ImageSets/Main, None: every annotated frame), evenly spaced over its sorted frames, preprocessed as the
    Predictor of ``checkpoint`` does at ``input_size`` ``(W, H)``. Unreadable frames are passed over.

    Raises:
        ValueError: ``frames`` < 1, or no frame of ``root`` could be read.
    """
    import torch

    from ..data.dataset import Source, SVLD3DDataset, normalize_image
    from ..data.transforms import to_input_size
    from .inference import _bare_sample, input_settings, training_state

    if int(frames) < 1:
        raise ValueError(f"--calib-frames must be at least 1, got {frames}")
    cfg = training_state(checkpoint)["config"]
    settings = input_settings(cfg.get("data", {}))
    resize, crop, stretch = settings["resize"], settings["crop"], settings["far_stretch"]
    try:
        dataset = SVLD3DDataset([Source(str(root), split=split)], input_size=tuple(input_size), resize=resize,
                                crop=crop, augment=None)
    except (OSError, ValueError) as exc:
        raise ValueError(f"--calib-data {root}: no calibration frames ({exc})") from None
    n = len(dataset)
    order = np.unique(np.linspace(0, n - 1, num=min(int(frames), n)).round().astype(int))
    inputs, used = [], []
    for i in order:
        try:
            sample = dataset.load_sample(int(i))
        except (OSError, ValueError) as exc:
            dataset.report_unreadable(dataset.entries[i].image, str(exc))
            continue
        s = to_input_size(_bare_sample(sample.image, sample.P), tuple(input_size), resize, crop, stretch)
        x = torch.stack([normalize_image(s.image)])
        inputs.append(np.ascontiguousarray(x.numpy(), dtype=np.float32))
        used.append(str(dataset.entries[i].image))
    if not inputs:
        raise ValueError(f"--calib-data {root}: none of its {len(order)} chosen frames could be read")
    return inputs, used


class FrameReader:
    """The :class:`onnxruntime.quantization.CalibrationDataReader` protocol over preprocessed frames, one per call."""

    def __init__(self, inputs):
        self.inputs = list(inputs)
        self._next = 0

    def get_next(self):
        if self._next >= len(self.inputs):
            return None
        self._next += 1
        return {INPUT_NAME: self.inputs[self._next - 1]}

    def rewind(self):
        self._next = 0

    def __len__(self):
        return len(self.inputs)


def float_output_nodes(model, keep_head_convs_float: bool = True) -> list[str]:
    """Names of the nodes kept out of quantisation: those from each graph output back to the convolution that feeds it
    (that convolution included when ``keep_head_convs_float``), through the single-input ops in between (the heatmap's
    sigmoid and clamp, the peak max-pool)."""
    producer = {out: node for node in model.graph.node for out in node.output}
    names: list[str] = []
    for output in (o.name for o in model.graph.output):
        node = producer.get(output)
        while node is not None:
            if node.op_type == "Conv":
                if keep_head_convs_float:
                    names.append(node.name)
                break
            names.append(node.name)
            node = producer.get(node.input[0])
    missing = [n for n in names if not n]
    if missing:
        raise ValueError("the ONNX graph has unnamed nodes on its output paths; export it again with 'centerloc3d export'")
    return sorted(set(names))


def quantize_model(float_onnx, out, calib_inputs, keep_head_convs_float: bool = True, metadata: dict | None = None) -> Path:
    """Write the INT8 (QDQ, per-channel weights, uint8 activations, min/max calibration on ``calib_inputs``) model of
    ``float_onnx`` to ``out`` (atomically); its metadata is the float model's plus ``metadata``.

    A ReLU that follows a quantised node is folded into that node's output range (onnxruntime's default; the
    ReLU and its quantise / dequantise pair leave the graph): ResNet-50 at 512x512 runs 11 % faster than with the
    ReLUs kept (``QDQKeepRemovableActivations``; median of 12 calls of each in alternation, 2-core AMX CPU)."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    float_onnx, out = Path(float_onnx), Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    source = onnx.load(str(float_onnx))
    with tempfile.TemporaryDirectory(prefix="centerloc3d-quant-") as tmpdir:
        prepared = Path(tmpdir) / "prepared.onnx"
        quant_pre_process(str(float_onnx), str(prepared))  # shape inference + graph optimisation (folds, fusions)
        prepared_model = onnx.load(str(prepared))
        exclude = float_output_nodes(prepared_model, keep_head_convs_float)
        with atomic_path(out) as tmp:
            quantize_static(str(prepared), str(tmp), FrameReader(calib_inputs), quant_format=QuantFormat.QDQ,
                            per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            nodes_to_exclude=exclude, calibrate_method=CalibrationMethod.MinMax)
            meta = {e.key: e.value for e in source.metadata_props}
            meta.update({f"centerloc3d.{k}": str(v) for k, v in (metadata or {}).items()})
            meta["centerloc3d.float_nodes"] = ",".join(exclude)
            write_metadata(tmp, meta)
    return out


def export_int8(checkpoint, out, calib_root, calib_frames: int = DEFAULT_CALIB_FRAMES, input_size=None,
                dynamic_batch: bool = False, calib_split: str | None = None, keep_head_convs_float: bool = True) -> Path:
    """Export ``checkpoint`` to float32 ONNX (a temporary file) and write its INT8 model, calibrated on ``calib_frames``
    frames of ``calib_root``, to ``out``."""
    from .onnx_export import OnnxRuntimeRunner, export_checkpoint

    if int(calib_frames) < 1:
        raise ValueError(f"--calib-frames must be at least 1, got {calib_frames}")
    if not Path(calib_root).is_dir():
        raise ValueError(f"--calib-data {calib_root}: not a folder (an SVLD-3D root of calibration frames)")
    with tempfile.TemporaryDirectory(prefix="centerloc3d-export-") as tmpdir:
        fp32 = export_checkpoint(checkpoint, Path(tmpdir) / "float32.onnx", input_size, dynamic_batch)
        size = OnnxRuntimeRunner(fp32).input_size
        inputs, used = calibration_inputs(calib_root, checkpoint, size, calib_frames, calib_split)
        return quantize_model(fp32, out, inputs, keep_head_convs_float,
                              metadata={"quantization": "int8 static QDQ, per-channel int8 weights, uint8 activations, minmax",
                                        "calibration_root": str(Path(calib_root).resolve()),
                                        "calibration_frames": len(used)})

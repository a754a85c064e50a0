"""ONNX export of a checkpoint and the network runners (torch, onnxruntime) of :class:`~centerloc3d.engine.inference.Predictor`.

The graph holds the network and its heads (sigmoid + clamp of the heatmap
included) and the 3x3 max-pool of the heatmap used for peak finding; its
outputs are ``heatmap, offset, vertex, size, pooled``. Top-K, decoding and the
3D back-projection with each frame's own P stay outside, in
:func:`centerloc3d.decode.decode`, which takes the ONNX outputs as tensors:
one decoder serves every runtime. Letterbox / resize / crop and the
normalisation stay in the Predictor too, with the checkpoint's data settings.

Graph input ``images``: ``(B, 3, H, W)`` float32, normalised; H and W fixed at
export, B fixed (1) or dynamic (``dynamic_batch``). The ONNX metadata records
the checkpoint's SHA-256, the input size and the batch mode.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..io.files import atomic_path, file_digest

RUNTIMES = ("torch", "onnxruntime")
OUTPUT_NAMES = ("heatmap", "offset", "vertex", "size", "pooled")
OPTIONAL_OUTPUTS = ("base",)  # heads a model may have beside the paper's (model.base_head), after OUTPUT_NAMES
INPUT_NAME = "images"
OPSET = 17
INPUT_DIVISOR = 32


def check_runtime(runtime: str) -> str:
    if runtime not in RUNTIMES:
        raise ValueError(f"--runtime: unknown runtime {runtime!r} (choose from {', '.join(RUNTIMES)})")
    return runtime


def check_input_size(input_size) -> tuple[int, int]:
    """``(W, H)`` as ints, both positive multiples of 32; else a ValueError naming ``--input-size``."""
    try:
        w, h = (int(v) for v in input_size)
    except (TypeError, ValueError):
        raise ValueError(f"--input-size must be two integers W H, got {input_size!r}") from None
    if w < INPUT_DIVISOR or h < INPUT_DIVISOR or w % INPUT_DIVISOR or h % INPUT_DIVISOR:
        raise ValueError(f"--input-size {w} {h}: width and height must be positive multiples of {INPUT_DIVISOR}")
    return w, h


def output_names(model: nn.Module) -> tuple[str, ...]:
    """The graph outputs of an export of ``model``: :data:`OUTPUT_NAMES`, then those of :data:`OPTIONAL_OUTPUTS` it has."""
    return OUTPUT_NAMES + tuple(name for name in OPTIONAL_OUTPUTS if getattr(model.heads, name, None) is not None)


class _ExportGraph(nn.Module):
    """The network's heads as a tuple, plus the 3x3 max-pool of the heatmap (the peak test is ``pooled == heatmap``),
    then its optional heads (:func:`output_names`)."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model
        self.optional = output_names(model)[len(OUTPUT_NAMES):]

    def forward(self, images: torch.Tensor):
        out = self.model(images)
        heat = out["heatmap"]
        return (heat, out["offset"], out["vertex"], out["size"], F.max_pool2d(heat, kernel_size=3, stride=1, padding=1),
                *(out[name] for name in self.optional))


def export_model(model: nn.Module, out, input_size, dynamic_batch: bool = False, metadata: dict | None = None) -> Path:
    """Write ``model`` (eval mode, CPU) as ONNX to ``out`` (atomically); ``input_size`` ``(W, H)``."""
    w, h = check_input_size(input_size)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    graph = _ExportGraph(model).eval()
    names = output_names(model)
    x = torch.zeros(1, 3, h, w)
    dynamic_axes = {name: {0: "batch"} for name in (INPUT_NAME, *names)} if dynamic_batch else None
    with atomic_path(out) as tmp, torch.no_grad(), warnings.catch_warnings():
        # the legacy exporter's deprecation notice and the tracer's notes on the network's constant shape checks
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(graph, (x,), str(tmp), dynamo=False, input_names=[INPUT_NAME], output_names=list(names),
                          dynamic_axes=dynamic_axes, opset_version=OPSET, do_constant_folding=True)
        write_metadata(tmp, {"centerloc3d.input_size": f"{w} {h}", "centerloc3d.dynamic_batch": str(bool(dynamic_batch)).lower(),
                             **{f"centerloc3d.{k}": str(v) for k, v in (metadata or {}).items()}})
    return out


def write_metadata(path, meta: dict) -> None:
    """Replace the metadata of the ONNX file ``path`` by ``meta`` (str -> str), check the model and save it in place."""
    import onnx

    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for key, value in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))


def export_checkpoint(checkpoint, out, input_size=None, dynamic_batch: bool = False) -> Path:
    """Export a training checkpoint to ONNX; ``input_size`` defaults to the checkpoint's ``data.input_size``."""
    from .inference import load_model

    checkpoint = Path(checkpoint)
    model, cfg = load_model(checkpoint, "cpu")
    size = input_size if input_size is not None else cfg.get("data", {}).get("input_size", (512, 512))
    return export_model(model, out, size, dynamic_batch, metadata={"checkpoint_sha256": file_digest(checkpoint)})


def cache_path(checkpoint, input_size, dynamic_batch: bool, sha256: str | None = None) -> Path:
    """The cache file of an on-the-fly export, next to the checkpoint, keyed by its hash, the input size and the batch mode."""
    checkpoint = Path(checkpoint)
    sha = sha256 or file_digest(checkpoint)
    w, h = check_input_size(input_size)
    return checkpoint.with_name(f"{checkpoint.stem}.{sha[:16]}.{w}x{h}.{'dynbatch' if dynamic_batch else 'batch1'}.onnx")


def cached_export(checkpoint, make_model, input_size, dynamic_batch: bool) -> Path:
    """The cached ONNX export of ``checkpoint``, written when missing (``make_model()`` builds its network then)."""
    sha = file_digest(checkpoint)
    path = cache_path(checkpoint, input_size, dynamic_batch, sha)
    if not path.is_file():
        export_model(make_model(), path, input_size, dynamic_batch, metadata={"checkpoint_sha256": sha})
    return path


# --------------------------------------------------------------------------- runners
class TorchRunner:
    """``images (B, 3, H, W) -> dict of head maps`` with a torch module (channels-last on request)."""

    def __init__(self, model: nn.Module, channels_last: bool = True):
        self.channels_last = channels_last
        self.model = model.to(memory_format=torch.channels_last) if channels_last else model

    @property
    def device(self):
        return next(self.model.parameters()).device

    def __call__(self, x: torch.Tensor) -> dict:
        x = x.to(self.device)
        if self.channels_last:
            x = x.to(memory_format=torch.channels_last)
        return {k: v.float() for k, v in self.model(x).items()}


class OnnxRuntimeRunner:
    """``images (B, 3, H, W) -> dict of head maps (+ pooled)`` with an onnxruntime CPU session of an exported model."""

    device = torch.device("cpu")

    def __init__(self, path, threads: int | None = None, spin: bool = True):
        """``threads``: onnxruntime's intra-op threads (None: its default, one per core); ``spin=False``: its
        threads sleep as soon as a call is done instead of spinning for the next one (onnxruntime's default),
        which leaves the cores to other threads of the process between calls (e.g. :func:`predict`'s reader
        and writer threads). Neither changes the results."""
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"--onnx {path}: ONNX file not found")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        if not spin:
            opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            self.session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ValueError(f"--onnx {path}: not a loadable ONNX model ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None
        self.path = path
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        inputs, outputs = self.session.get_inputs(), [o.name for o in self.session.get_outputs()]
        if (len(inputs) != 1 or inputs[0].name != INPUT_NAME or tuple(outputs[:len(OUTPUT_NAMES)]) != OUTPUT_NAMES
                or any(name not in OPTIONAL_OUTPUTS for name in outputs[len(OUTPUT_NAMES):])):
            raise ValueError(f"--onnx {path}: not a 'centerloc3d export' model (inputs {[i.name for i in inputs]}, outputs {outputs})")
        shape = inputs[0].shape
        self.batch = shape[0] if isinstance(shape[0], int) else None  # None: dynamic
        self.input_size = (int(shape[3]), int(shape[2]))
        self.output_names = tuple(outputs)

    def __call__(self, x: torch.Tensor) -> dict:
        if self.batch is not None and x.shape[0] != self.batch:
            raise ValueError(f"--onnx {self.path}: exported for batch {self.batch}, got {x.shape[0]} frames "
                             f"(export with --dynamic-batch, or predict with --batch {self.batch})")
        arrays = self.session.run(None, {INPUT_NAME: np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)})
        return {name: torch.from_numpy(a) for name, a in zip(self.output_names, arrays)}

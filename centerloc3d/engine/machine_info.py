"""What this machine offers and what a training config will do on it (``centerloc3d info``).

:func:`machine_info` returns a JSON-ready dict: library versions, the CPU
(model name, torch's CPU capability, native bfloat16 per
:func:`centerloc3d.engine.precision.cpu_bf16_native`), torch's threads, the
CUDA devices, and whether simgen can open an EGL and an OSMesa context. The
render check is real: one fresh Python process per platform (``PYOPENGL_PLATFORM``
must be set before OpenGL is imported, so pyrender is never imported in this
process) opens simgen's :class:`simgen.render.Renderer` at 16x16, draws a box
and checks that it reached the depth buffer.

With a config it adds the precision the run will train in and a measured
estimate of its duration: the trainer of that config is built as
``centerloc3d train`` builds it and :func:`time_training_step` times its own
optimisation step (``Trainer.losses`` + ``Trainer.optimise``) on a real
batch, per phase of the schedule (backbone frozen / unfrozen: other batch
sizes and other work). The batch comes from the config's training data
where it exists (then the steps per epoch are known and the run's duration
is estimated), else from frames of ``scenes/demo_A.yaml`` rendered into a
temporary folder (the steps per epoch are unknown; the time of 1000 steps is
given). The estimate covers optimisation steps only: data loading (done by
the loader's workers, overlapped with the steps), validation and checkpoints
come on top. :func:`format_info` renders the dict for people.
"""
from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from .precision import bf16_features, cpu_bf16_native, cpu_capability, cpuinfo_value, training_precision

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENE = ROOT / "scenes" / "demo_A.yaml"
RENDER_BACKENDS = ("egl", "osmesa")
_PROBE_PREFIX = "CENTERLOC3D-RENDER-PROBE "

# Run in a fresh interpreter with PYOPENGL_PLATFORM set: open simgen's renderer, draw a unit box, close it.
_RENDER_PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
backend = sys.argv[1]
out = {}
try:
    import numpy as np
    import trimesh
    from simgen.render import Renderer

    renderer = Renderer((16, 16), backend=backend)
    try:
        pr = renderer.pr
        scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
        scene.add(pr.Mesh.from_trimesh(trimesh.creation.box((1.0, 1.0, 1.0)), smooth=False))
        pose = np.eye(4)
        pose[2, 3] = 3.0
        scene.add(pr.PerspectiveCamera(yfov=0.8), pose=pose)
        color, depth = renderer.renderer.render(scene, flags=pr.RenderFlags.FLAT)
        drawn = int((np.asarray(depth) > 0).sum())
        try:
            from OpenGL import GL
            out["gl_renderer"] = GL.glGetString(GL.GL_RENDERER).decode(errors="replace")
            out["gl_version"] = GL.glGetString(GL.GL_VERSION).decode(errors="replace")
        except Exception:
            pass
    finally:
        renderer.close()
    if drawn == 0:
        raise RuntimeError("the context opened but the test box was not drawn (empty depth buffer)")
    out.update(ok=True, error=None, pixels_drawn=drawn)
except BaseException as exc:
    lines = str(exc).strip().splitlines()
    out.update(ok=False, error=type(exc).__name__ + (": " + lines[0] if lines else ""))
out["seconds"] = round(time.perf_counter() - t0, 3)
print(%r + json.dumps(out), flush=True)
""" % _PROBE_PREFIX


# ---------------------------------------------------------------------------------------------------- machine
def _version(*dists: str) -> str | None:
    for name in dists:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def versions() -> dict:
    """Versions of Python and of the libraries the tools use (``None``: not installed); nothing is imported for it."""
    import numpy

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
            "pyrender": _version("pyrender"), "PyOpenGL": _version("PyOpenGL"),
            "opencv": _version("opencv-python-headless", "opencv-python", "opencv-contrib-python-headless",
                               "opencv-contrib-python")}


def cpu_model() -> str:
    """The CPU's model name: ``/proc/cpuinfo`` where it is present, else what the platform or torch reports."""
    name = cpuinfo_value("model name", "hardware", "processor name")
    if name:
        return name
    get = getattr(torch.cpu, "get_capabilities", None)
    name = (get() or {}).get("cpu_name") if get is not None else None
    return name or platform.processor() or platform.machine() or "unknown"


def bf16_matmul_speedup(n: int = 1024, repeat: int = 5) -> float:
    """float32 / bfloat16 time of an ``n x n`` matmul on the CPU (best of ``repeat``, the two interleaved after a
    warm-up of each): evidence for :func:`cpu_bf16_native`, not its rule (a timing depends on the load)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    pairs = {dtype: (a.to(dtype), b.to(dtype)) for dtype in (torch.float32, torch.bfloat16)}
    best = {}
    for dtype, (x, y) in pairs.items():
        x @ y
        best[dtype] = math.inf
    for _ in range(repeat):
        for dtype, (x, y) in pairs.items():
            t0 = time.perf_counter()
            x @ y
            best[dtype] = min(best[dtype], time.perf_counter() - t0)
    return best[torch.float32] / max(best[torch.bfloat16], 1e-9)


def cuda_devices() -> dict:
    if not torch.cuda.is_available():
        return {"available": False, "count": 0, "devices": [], "cuda": torch.version.cuda}
    devices = []
    for i in range(torch.cuda.device_count()):
        p = torch.cuda.get_device_properties(i)
        devices.append({"name": p.name, "memory_gib": round(p.total_memory / 2**30, 1)})
    return {"available": True, "count": len(devices), "devices": devices, "cuda": torch.version.cuda}


def render_probes(backends=RENDER_BACKENDS, timeout: float = 60.0) -> dict:
    """``{backend: {"ok", "error", "seconds", ...}}``: can simgen open a context and draw on each platform?

    One fresh process per platform (run side by side), each with ``PYOPENGL_PLATFORM`` set before
    anything imports OpenGL; ``error`` is the first line of the failure (or the crash / timeout).
    """
    procs = {}
    for backend in backends:
        env = dict(os.environ, PYOPENGL_PLATFORM=backend)
        procs[backend] = subprocess.Popen([sys.executable, "-c", _RENDER_PROBE, backend], env=env, cwd=str(ROOT),
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    results = {}
    for backend, proc in procs.items():
        try:
            stdout, stderr = proc.communicate(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            results[backend] = {"ok": False, "error": f"no answer within {timeout:g} s (killed)"}
            continue
        line = next((l for l in reversed(stdout.splitlines()) if l.startswith(_PROBE_PREFIX)), None)
        if line is not None:
            results[backend] = json.loads(line[len(_PROBE_PREFIX):])
            continue
        last = next((l.strip() for l in reversed(stderr.splitlines()) if l.strip()), "")
        how = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit code {proc.returncode}"
        results[backend] = {"ok": False, "error": f"the probe process crashed ({how}){': ' + last if last else ''}"}
    return results


# ---------------------------------------------------------------------------------------------------- a config
def time_training_step(trainer, images, targets, warmup: int = 1, repeat: int = 3) -> dict:
    """Seconds of ``trainer``'s own optimisation step (:meth:`Trainer.losses` then :meth:`Trainer.optimise`:
    forward under the configured autocast, the full loss, backward, Adam) on one collated batch.

    ``warmup`` untimed steps first (allocations, oneDNN kernel selection), then ``repeat`` timed ones.
    The steps change the trainer's weights and optimiser state. Returns ``{"seconds": [...], "median", "min",
    "losses": [...]}`` (the loss of each timed step).
    """
    if repeat < 1 or warmup < 0:
        raise ValueError(f"time_training_step: repeat must be >= 1 and warmup >= 0, got {repeat}, {warmup}")
    trainer.net.train()
    cuda = trainer.device.type == "cuda"

    def step() -> float:
        loss, _ = trainer.losses(images, dict(targets))
        trainer.optimise(loss)
        if cuda:
            torch.cuda.synchronize(trainer.device)
        return float(loss.detach())

    for _ in range(warmup):
        step()
    seconds, losses = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        losses.append(step())
        seconds.append(time.perf_counter() - t0)
    return {"seconds": seconds, "median": statistics.median(seconds), "min": min(seconds), "losses": losses}


def render_frames(scene, num: int, out, backend: str = "egl", seed: int = 0, timeout: float = 600.0) -> Path:
    """Render ``num`` frames of ``scene`` into the SVLD-3D folder ``out`` with simgen, in a child process
    (this process never imports OpenGL)."""
    scene = Path(scene)
    if not scene.is_file():
        raise FileNotFoundError(f"{scene}: scene file not found (needed to render a batch to time)")
    cmd = [sys.executable, "-c", "import sys; from simgen.cli import main; sys.exit(main())", "generate",
           "--scene", str(scene), "--num", str(num), "--out", str(out), "--seed", str(seed), "--workers", "1",
           "--backend", backend, "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=str(ROOT))
    if r.returncode != 0:
        last = next((l for l in reversed(r.stderr.splitlines()) if l.strip()), f"exit code {r.returncode}")
        raise RuntimeError(f"simgen could not render {num} frames of {scene}: {last}")
    return Path(out)


def _phases(schedule) -> list[dict]:
    """The schedule's phases: ``{"frozen", "batch_size", "epochs", "first_epoch"}`` (backbone frozen, then not)."""
    frozen = min(schedule.frozen_epochs, schedule.epochs)
    phases = []
    if frozen:
        phases.append({"frozen": True, "batch_size": schedule.batch_size_frozen, "epochs": frozen, "first_epoch": 0})
    if schedule.epochs > frozen:
        phases.append({"frozen": False, "batch_size": schedule.batch_size, "epochs": schedule.epochs - frozen,
                       "first_epoch": frozen})
    return phases


def estimate_training(config, warmup: int = 1, repeat: int = 3, scene=DEFAULT_SCENE, backend: str = "egl") -> dict:
    """The precision ``config`` (a path or a :class:`TrainConfig`) trains in here, and its measured step time.

    Returns ``{"config", "device", "train_precision", "precision_reason", "seconds_per_step" (the first phase's),
    "estimate": {"data", "train_images", "phases": [...], "steps_per_epoch", "total_steps",
    "estimated_seconds", "seconds_per_1000_steps", "covers"}}``; ``steps_per_epoch``, ``total_steps`` and
    ``estimated_seconds`` are ``None`` when the config's training data is not there.
    """
    from ..data.dataset import collate
    from ..model import freeze_backbone
    from .config import SourceSection, TrainConfig, load_train_config
    from .train import Trainer

    cfg = config if isinstance(config, TrainConfig) else load_train_config(config)
    device_type = "cuda" if torch.cuda.is_available() else "cpu"
    precision = training_precision(cfg.schedule, device_type)
    phases = _phases(cfg.schedule)
    # no loader workers (the batch is built here) and no TensorBoard; everything else as the config says
    quiet = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, workers=0),
                                log=dataclasses.replace(cfg.log, tensorboard=False))
    with tempfile.TemporaryDirectory(prefix="centerloc3d-info-") as tmp:
        try:
            trainer = Trainer(quiet, Path(tmp) / "run", progress=False)
            data = {"data": "the config's training data", "train_images": len(trainer.train_ds)}
            known = True
        except (ValueError, FileNotFoundError) as exc:  # no training data here: time a rendered batch
            frames = render_frames(scene, max(p["batch_size"] for p in phases), Path(tmp) / "frames", backend=backend)
            src = (SourceSection(root=str(frames)),)
            trainer = Trainer(dataclasses.replace(quiet, data=dataclasses.replace(quiet.data, train=src, val=src)),
                              Path(tmp) / "run", progress=False, allow_shared_val=True)
            data = {"data": f"{len(trainer.train_ds)} frames of {scene} rendered for the estimate "
                            f"(the config's training data is not available: {str(exc).splitlines()[0]})",
                    "train_images": None}
            known = False
        n = len(trainer.train_ds)
        for phase in phases:
            freeze_backbone(trainer.model, phase["frozen"])
            k = min(phase["batch_size"], n)
            images, targets, _ = collate([trainer.train_ds[i] for i in range(k)])
            timing = time_training_step(trainer, images, targets, warmup=warmup, repeat=repeat)
            phase.update(seconds_per_step=timing["median"], seconds_min=timing["min"], images_per_batch=k,
                         steps_per_epoch=trainer._steps_in_epoch(phase["first_epoch"]) if known else None)
            phase.pop("first_epoch")
    if known:
        total_steps = sum(p["steps_per_epoch"] * p["epochs"] for p in phases)
        seconds = sum(p["steps_per_epoch"] * p["epochs"] * p["seconds_per_step"] for p in phases)
        per_1000 = 1000 * seconds / total_steps
    else:  # the phases' steps in proportion to epochs / batch size (an epoch is the training set in batches)
        total_steps = seconds = None
        weights = [p["epochs"] / p["batch_size"] for p in phases]
        per_1000 = 1000 * sum(w * p["seconds_per_step"] for w, p in zip(weights, phases)) / sum(weights)
    estimate = dict(data, phases=phases, steps_per_epoch=phases[0]["steps_per_epoch"], total_steps=total_steps,
                    estimated_seconds=seconds, seconds_per_1000_steps=per_1000, warmup=warmup, repeat=repeat,
                    covers="optimisation steps only (forward, loss, backward, Adam; median of the timed steps); "
                           "data loading, validation and checkpoints come on top")
    return {"config": cfg.source or None, "device": device_type, "train_precision": precision["precision"],
            "precision_reason": precision["reason"], "input_size": list(cfg.data.input_size),
            "backbone": cfg.model.get("backbone", "resnet50"), "seconds_per_step": phases[0]["seconds_per_step"],
            "estimate": estimate}


# ---------------------------------------------------------------------------------------------------- together
def machine_info(config=None, render: bool = True, render_timeout: float = 60.0, warmup: int = 1,
                 repeat: int = 3) -> dict:
    """What this machine offers (see the module) and, with ``config``, what that config does on it."""
    cfg = None
    if config is not None:  # a bad config fails first, before anything slow
        from .config import load_train_config

        cfg = load_train_config(config)
    features = bf16_features()
    info = {"versions": versions(), "cpu": cpu_model(), "machine": platform.machine(), "os": platform.platform(),
            "cpu_count": os.cpu_count(),
            "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "load_average": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
            "torch_threads": torch.get_num_threads(), "torch_interop_threads": torch.get_num_interop_threads(),
            "cpu_capability": cpu_capability(), "bf16_native": cpu_bf16_native(), "bf16_features": list(features),
            "bf16_matmul_speedup": round(bf16_matmul_speedup(), 2), "cuda": cuda_devices(),
            "pyopengl_platform": os.environ.get("PYOPENGL_PLATFORM")}
    if render:
        info.update(render_probes(timeout=render_timeout))
    if cfg is not None:
        backend = next((b for b in RENDER_BACKENDS if info.get(b, {}).get("ok")), "egl")
        info.update(estimate_training(cfg, warmup=warmup, repeat=repeat, backend=backend))
    return info


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes = seconds / 60
    if minutes < 60:
        return f"{int(minutes)} min {int(round(seconds - 60 * int(minutes)))} s"
    return f"{int(minutes // 60)} h {int(round(minutes % 60))} min"


def format_info(info: dict) -> str:
    """A :func:`machine_info` dict as lines for people (what ``centerloc3d info`` prints)."""
    v = info["versions"]
    lib = ", ".join(f"{k} {v[k] or 'not installed'}" for k in ("python", "torch", "numpy", "pyrender", "PyOpenGL", "opencv"))
    lines = ["this machine:", f"  {lib}",
             f"  CPU: {info['cpu']} ({info['machine']}), {info['cpus_available']} of {info['cpu_count']} cores available, "
             f"torch threads {info['torch_threads']} (inter-op {info['torch_interop_threads']})",
             f"  torch CPU capability {info['cpu_capability']}; native bfloat16: "
             + (f"yes ({', '.join(info['bf16_features'])})" if info["bf16_native"] else "no")
             + f"; a 1024x1024 matmul in bfloat16 is {info['bf16_matmul_speedup']:.2f}x the float32 speed"]
    load = info.get("load_average")
    if load is not None and load > info["cpus_available"]:
        lines.append(f"  busy: load average {load:.1f} on {info['cpus_available']} cores (timings here come out slower)")
    cuda = info["cuda"]
    lines.append("  CUDA: " + (", ".join(f"{d['name']} ({d['memory_gib']} GiB)" for d in cuda["devices"])
                               if cuda["count"] else "no device"))
    for backend in RENDER_BACKENDS:
        r = info.get(backend)
        if r is None:
            continue
        detail = r.get("gl_renderer") if r["ok"] else r["error"]
        lines.append(f"  simgen {backend.upper() if backend == 'egl' else 'OSMesa'} context: "
                     f"{'ok' if r['ok'] else 'FAILED'}{f' ({detail})' if detail else ''}")
    if info.get("train_precision") is not None:
        e = info["estimate"]
        w, h = info["input_size"]
        lines += [f"config {info['config']}:",
                  f"  trains in {info['train_precision']} on {info['device']} ({info['precision_reason']})"]
        for p in e["phases"]:
            phase = "backbone frozen" if p["frozen"] else "backbone trained"
            lines.append(f"  {p['epochs']} epochs {phase}, batch {p['batch_size']} at {w}x{h} ({info['backbone']}): "
                         f"{p['seconds_per_step']:.3f} s a step"
                         + (f", {p['steps_per_epoch']} steps an epoch" if p["steps_per_epoch"] is not None else ""))
        if e["estimated_seconds"] is not None:
            lines.append(f"  {e['train_images']} training images, {e['total_steps']} steps: about "
                         f"{_duration(e['estimated_seconds'])}")
        else:
            lines.append(f"  steps per epoch unknown ({e['data']}); 1000 steps take about "
                         f"{_duration(e['seconds_per_1000_steps'])}")
        lines.append(f"  (measured: {e['repeat']} timed steps after {e['warmup']} warm-up; {e['covers']})")
    return "\n".join(lines)

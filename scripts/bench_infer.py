"""``make bench-infer``: inference speed on this machine, per runtime, against torch.compile's bare ResNet-50 backbone.

For the paper's network (ResNet-50, 512x512, ``configs/paper.yaml``'s model) and
the demo network (``configs/demo.yaml``'s model at its input size, 384x160 of a
crop of 384x224 frames), with untrained weights (timing only; nothing is
downloaded), for each runtime of :class:`~centerloc3d.engine.inference.Predictor`
(``torch`` eager, channels-last; ``onnxruntime`` CPU, the checkpoint exported on
the fly with a dynamic batch; ``onnxruntime-int8``: its INT8 export, ``centerloc3d
export --int8`` calibrated on a few frames of the generated video; ``--no-int8``
leaves it out):

- network latency: batch 1, the runner alone on a normalised input tensor;
- pipeline latency: batch 1, ``Predictor([image], [P])`` = preprocessing (crop,
  resize/letterbox, normalisation) + network + decoding + 3D back-projection,
  on a 1920x1080 frame (paper network) or a 384x224 frame (demo network);
- throughput: images/s of the pipeline at batch ``--batch`` (4);
- end to end on a video: :func:`centerloc3d.engine.predict.predict` over a
  short video of generated demo_A frames (decode + preprocessing + network +
  decoding + 3D + writing the SVLD-3D folder, the JSON lines and the annotated
  video), frames/s and the peak resident memory of that run (each run in its
  own process, so the peak is its own); with the stages overlapped in reader
  and writer threads (the default) and one stage after the other
  (``overlap=False``, ``predict --sequential``), for every runtime.

Untrained weights put K (64) detections on every frame, a worst case for the
writers (each detection is drawn, written to the XML and the JSON lines). The
demo network as ``make demo`` trains it (``--checkpoint``, default
``runs/demo/train/best.pt`` when it exists) finds the frame's few vehicles: its
end-to-end rows ("demo (trained)", its INT8 export calibrated on the same few
frames, its own score threshold) are the figure a user of the demo model gets,
and issue 14's video target (>= 25 frames/s) is read from them when present.

In the same run, the reference: the bare ResNet-50 backbone at 512x512,
batch 1, compiled by ``torch.compile`` (inductor, channels-last, freezing), and
the ratio of the paper network's pipeline latency with the best runtime to it
(issue 14's target: <= 1.0), timed in alternation (pipeline, backbone,
pipeline, ...; ``--paired`` pairs, the median of the pairs' ratios) so that a
change of the machine's load during the run reaches both sides; the rows'
medians, timed minutes apart, are printed beside it. Absolute times move with
the machine's load; the ratios measured in one run much less.

Prints a table and writes ``runs/bench_infer/results.json``. About 2-5 minutes
on a 2-core machine (compilation and the ONNX export of ResNet-50 take most).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_model import time_ms as bench_model_time_ms  # noqa: E402  (scripts/ is not a package)

from centerloc3d.engine.machine_info import cpu_model  # noqa: E402

RUNTIMES = ("torch", "onnxruntime", "onnxruntime-int8")
INT8_CALIB_FRAMES = 4  # untrained weights: the calibration only has to run, timing is the point
VIDEO_SCENE = ROOT / "scenes" / "demo_A.yaml"
TRAINED_DEMO = ROOT / "runs" / "demo" / "train" / "best.pt"


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MB).

    ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` (KiB on Linux), except that
    Linux carries a parent's peak into a child across fork + exec (the
    ``spawn`` children of the end-to-end runs would report this process's
    peak): there the address space's own high-water mark, ``VmHWM`` of
    ``/proc/self/status``, is taken when it is available.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def time_ms(fn, warmup: int, repeat: int) -> dict:
    """Median and min wall milliseconds of ``fn()`` after ``warmup`` untimed calls (bench_model's timer)."""
    median, fastest = bench_model_time_ms(fn, warmup, repeat)
    return {"median_ms": median, "min_ms": fastest}


def network_specs() -> dict:
    """name -> (model config, data config, eval config) of the two networks."""
    specs = {}
    for name, cfg_file in (("paper_resnet50_512", "paper.yaml"), ("demo", "demo.yaml")):
        cfg = yaml.safe_load((ROOT / "configs" / cfg_file).read_text())
        model = {k: v for k, v in cfg.get("model", {}).items() if k != "pretrained"}
        data = {k: cfg["data"][k] for k in ("input_size", "resize", "crop") if k in cfg.get("data", {})}
        specs[name] = (model, data, cfg.get("eval", {}))
    return specs


def write_checkpoint(path: Path, model_cfg: dict, data: dict, ev: dict) -> Path:
    """A checkpoint of an untrained network in the layout ``centerloc3d train`` writes (model + config)."""
    from centerloc3d.engine.checkpoint import save_checkpoint
    from centerloc3d.model import CenterLoc3D

    torch.manual_seed(0)
    model = CenterLoc3D.from_config(model_cfg).eval()
    save_checkpoint(path, {"model": model.state_dict(), "config": {"model": model_cfg, "data": data, "eval": ev}})
    return path


def test_frame(name: str):
    """``(image, P)``: a 1920x1080 frame of scene A's camera for the paper network, 384x224 of demo_A for the demo."""
    from centerloc3d.scene import load_scene

    scene = load_scene(ROOT / "scenes" / ("A.yaml" if name.startswith("paper") else "demo_A.yaml"))
    cam = scene.camera_model()
    w, h = cam.image_size
    image = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    return image, cam.P


def export_int8_model(ckpt: Path, calib_root: Path, out: Path) -> tuple[Path, float]:
    """The INT8 export of ``ckpt`` (dynamic batch) calibrated on ``calib_root``, and the seconds it took."""
    from centerloc3d.engine.quantize import export_int8

    t0 = time.perf_counter()
    path = export_int8(ckpt, out, calib_root, calib_frames=INT8_CALIB_FRAMES, dynamic_batch=True)
    return path, time.perf_counter() - t0


def load_predictor(ckpt: Path, runtime: str, onnx=None):
    from centerloc3d.engine.inference import Predictor

    if runtime == "onnxruntime-int8":
        return Predictor.from_checkpoint(ckpt, device="cpu", runtime="onnxruntime", onnx=onnx)
    return Predictor.from_checkpoint(ckpt, device="cpu", runtime=runtime, dynamic_batch=True)


def paired_ms(fn_a, fn_b, warmup: int, repeat: int, pause_s: float = 0.02) -> dict:
    """``fn_a`` and ``fn_b`` timed in alternation (a, b, a, b, ...; ``warmup`` untimed pairs first), so that both
    see the same machine at the same moments: ``{"a_ms", "b_ms"}`` medians (ms) and ``"ratio"``, the median of the
    pairs' a / b. Each call starts after an untimed pause of ``pause_s``, so that the thread pools of the other
    (torch's OpenMP workers spin after a parallel region) are asleep again and neither is timed in the other's
    wake."""
    import statistics

    a, b = [], []
    with torch.no_grad():
        for i in range(warmup + repeat):
            for fn, samples in ((fn_a, a), (fn_b, b)):
                time.sleep(pause_s)
                t0 = time.perf_counter()
                fn()
                if i >= warmup:
                    samples.append((time.perf_counter() - t0) * 1e3)
    return {"a_ms": statistics.median(a), "b_ms": statistics.median(b),
            "ratio": statistics.median(x / y for x, y in zip(a, b)), "pairs": repeat}


def pipeline_parts(pred, image, P, warmup: int, repeat: int) -> tuple[dict, dict]:
    """Timings of the pipeline's two other parts, as :class:`Predictor` runs them: preprocessing (crop, resize or
    letterbox, normalisation of one frame) and decoding (peaks, 3D back-projection) of the network's outputs."""
    from centerloc3d.data.dataset import normalize_image
    from centerloc3d.data.transforms import to_input_size
    from centerloc3d.decode import decode
    from centerloc3d.engine.inference import _bare_sample

    def preprocess():
        s = to_input_size(_bare_sample(image, P), pred.input_size, pred.resize, pred.crop, pred.far_stretch)
        return s, torch.stack([normalize_image(s.image)])

    s, x = preprocess()
    with torch.no_grad():
        out = pred.runner(x)
        Ps, As = torch.from_numpy(s.P[None]), torch.from_numpy(s.A[None])
        post = time_ms(lambda: decode(out, Ps, As, K=pred.K, score_threshold=pred.score_threshold,
                                      one_class_per_peak=pred.one_class_per_peak, placement=pred.placement),
                      warmup, repeat)
    return time_ms(preprocess, warmup, repeat), post


def bench_network(name: str, ckpt: Path, runtime: str, args, onnx=None) -> dict:
    from centerloc3d.data.dataset import normalize_image

    t0 = time.perf_counter()
    pred = load_predictor(ckpt, runtime, onnx)
    setup = time.perf_counter() - t0
    w, h = pred.input_size
    image, P = test_frame(name)
    x = torch.stack([normalize_image(np.zeros((h, w, 3), dtype=np.uint8))])
    reps = args.repeat if name == "demo" else max(3, args.repeat // 2)
    net = time_ms(lambda: pred.runner(x), args.warmup, reps)
    pipe = time_ms(lambda: pred([image], [P]), args.warmup, reps)
    pre, post = pipeline_parts(pred, image, P, args.warmup, reps)
    b = args.batch
    batch = time_ms(lambda: pred([image] * b, [P] * b), 1, max(2, reps // 2))
    return {"network": name, "runtime": runtime, "input_size": [w, h], "image_size": list(image.shape[1::-1]),
            "setup_s": setup, "network_latency_ms": net["median_ms"], "network_latency_min_ms": net["min_ms"],
            "pipeline_latency_ms": pipe["median_ms"], "pipeline_latency_min_ms": pipe["min_ms"],
            "preprocess_ms": pre["median_ms"], "decode_ms": post["median_ms"],
            "throughput_batch": b, "throughput_images_per_s": 1e3 * b / batch["median_ms"],
            "peak_rss_mb_so_far": peak_rss_mb()}


def bench_compiled_backbone(args) -> tuple[dict, object]:
    """The reference: ResNet-50 (CenterLoc3D's backbone) at 512x512, batch 1, torch.compile'd; its row and a
    callable that runs it once (None when compiling failed)."""
    import torch._inductor.config as inductor_config

    from centerloc3d.model import CenterLoc3D

    torch.manual_seed(0)
    backbone = CenterLoc3D.from_config({"backbone": "resnet50"}).backbone.eval().to(memory_format=torch.channels_last)
    x = torch.randn(1, 3, 512, 512).contiguous(memory_format=torch.channels_last)
    row = {"network": "bare_resnet50_backbone_512", "runtime": "torch.compile"}
    run = None
    eager = time_ms(lambda: backbone(x), args.warmup, args.repeat)
    row["eager_latency_ms"] = eager["median_ms"]
    t0 = time.perf_counter()
    try:
        inductor_config.freezing = True
        compiled = torch.compile(backbone)
        with torch.no_grad():
            compiled(x)
        row["setup_s"] = time.perf_counter() - t0
        t = time_ms(lambda: compiled(x), args.warmup, args.repeat)
        row.update(network_latency_ms=t["median_ms"], network_latency_min_ms=t["min_ms"])
        run = lambda: compiled(x)  # noqa: E731
    except Exception as exc:  # torch.compile needs a working C++ toolchain
        row["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
    finally:
        inductor_config.freezing = False
    row["peak_rss_mb_so_far"] = peak_rss_mb()
    return row, run


def make_video(folder: Path, frames: int) -> Path:
    """An mp4 of ``frames`` generated demo_A frames (the generator's JPEGs, in order)."""
    import cv2

    from simgen.dataset import generate

    generate(VIDEO_SCENE, frames, folder / "frames", seed=0, workers=1, progress=False)
    names = sorted((folder / "frames" / "JPEGImages").glob("*.jpg"))
    first = cv2.imread(str(names[0]))
    path = folder / "demo_A.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, first.shape[1::-1])
    for name in names:
        writer.write(cv2.imread(str(name)))
    writer.release()
    return path


def _e2e_child(queue, ckpt: str, video: str, out: str, runtime: str, max_frames: int, onnx, overlap: bool) -> None:
    try:
        from centerloc3d.engine.predict import predict

        kw = dict(scene=str(VIDEO_SCENE), runtime="onnxruntime" if runtime == "onnxruntime-int8" else runtime,
                  onnx=onnx, overlap=overlap, progress=False)
        predict(ckpt, video, out, max_frames=2, **kw)  # export, warm-up
        r = predict(ckpt, video, out, max_frames=max_frames, **kw)
        queue.put({"frames": r.frames, "seconds": r.total_seconds, "fps": r.frames / r.total_seconds,
                   "network_fps": r.network_fps, "detections_per_frame": r.detections / max(r.frames, 1),
                   "peak_rss_mb": peak_rss_mb()})
    except Exception as exc:  # reported in the table
        queue.put({"error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"})


def bench_end_to_end(name: str, ckpt: Path, video: Path, runtime: str, max_frames: int, work: Path, onnx=None,
                     overlap: bool = True) -> dict:
    """:func:`predict` over the video in a fresh process (its own peak memory); the 2-frame warm-up run is left out."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    p = ctx.Process(target=_e2e_child, args=(queue, str(ckpt), str(video), str(work / f"pred_{name}_{runtime}_{overlap}"),
                                             runtime, max_frames, None if onnx is None else str(onnx), overlap))
    p.start()
    result = queue.get()
    p.join()
    return {"network": name, "runtime": runtime, "overlap": overlap, "video": video.name, **result}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=6)
    ap.add_argument("--batch", type=int, default=4, help="batch of the throughput measurement")
    ap.add_argument("--paired", type=int, default=12,
                    help="pairs (paper pipeline, compiled backbone) timed in alternation for the ratio")
    ap.add_argument("--video-frames", type=int, default=48, help="frames of the generated video")
    ap.add_argument("--paper-video-frames", type=int, default=12, help="frames of it the paper network predicts")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_infer")
    ap.add_argument("--no-int8", action="store_true", help="leave the INT8 runtime out (its exports take ~1 min)")
    ap.add_argument("--checkpoint", type=Path, default=TRAINED_DEMO,
                    help="a trained demo checkpoint for the end-to-end rows 'demo (trained)' (default: make demo's, "
                         "when it exists; a missing file leaves the rows out)")
    args = ap.parse_args(argv)
    runtimes = RUNTIMES[:2] if args.no_int8 else RUNTIMES
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import onnxruntime

    machine = {"cpu": cpu_model(), "cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
               "torch": torch.__version__, "onnxruntime": onnxruntime.__version__, "python": platform.python_version()}
    print(f"{machine['cpu']}, {machine['cpus']} CPUs, torch {machine['torch']} ({machine['torch_threads']} threads), "
          f"onnxruntime {machine['onnxruntime']}; untrained weights, fp32")
    t_start = time.perf_counter()
    rows, e2e = [], []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        ckpts = {name: write_checkpoint(work / f"{name}.pt", *spec) for name, spec in network_specs().items()}
        video = make_video(work, args.video_frames)  # its frames also calibrate the INT8 exports
        int8 = {}
        if "onnxruntime-int8" in runtimes:
            for name, ckpt in ckpts.items():
                int8[name], seconds = export_int8_model(ckpt, work / "frames", work / f"{name}_int8.onnx")
                print(f"  {name:<20} INT8 export ({INT8_CALIB_FRAMES} calibration frames) {seconds:.0f} s", flush=True)
        for name, ckpt in ckpts.items():
            for runtime in runtimes:
                rows.append(bench_network(name, ckpt, runtime, args, int8.get(name) if runtime.endswith("int8") else None))
                r = rows[-1]
                print(f"  {name:<20} {runtime:<16} network {r['network_latency_ms']:7.1f} ms  "
                      f"pipeline {r['pipeline_latency_ms']:7.1f} ms (preprocessing {r['preprocess_ms']:.1f}, decoding "
                      f"{r['decode_ms']:.1f})  {r['throughput_images_per_s']:6.2f} img/s", flush=True)
        ref, run_ref = bench_compiled_backbone(args)
        print(f"  reference: compiled bare ResNet-50 backbone "
              f"{ref.get('network_latency_ms', float('nan')):.1f} ms (eager {ref['eager_latency_ms']:.1f} ms)"
              + (f"  FAILED: {ref['error']}" if "error" in ref else ""), flush=True)
        runs = [(rt, True) for rt in runtimes] + [(rt, False) for rt in runtimes]
        for runtime, overlap in runs:
            e2e.append(bench_end_to_end("demo", ckpts["demo"], video, runtime, args.video_frames, work,
                                        int8.get("demo") if runtime.endswith("int8") else None, overlap))
        trained = args.checkpoint if args.checkpoint is not None and args.checkpoint.is_file() else None
        if trained is not None:
            print(f"  demo (trained): {trained}", flush=True)
            trained_int8 = None
            if "onnxruntime-int8" in runtimes:
                trained_int8, seconds = export_int8_model(trained, work / "frames", work / "demo_trained_int8.onnx")
                print(f"  demo (trained)       INT8 export ({INT8_CALIB_FRAMES} calibration frames) {seconds:.0f} s", flush=True)
            for runtime in runtimes:
                e2e.append(bench_end_to_end("demo (trained)", trained, video, runtime, args.video_frames, work,
                                            trained_int8 if runtime.endswith("int8") else None))
        else:
            print(f"  no trained demo checkpoint ({args.checkpoint}): run `make demo` for the 'demo (trained)' rows",
                  flush=True)
        paper = [r for r in rows if r["network"] == "paper_resnet50_512"]
        best = min(paper, key=lambda r: r["pipeline_latency_ms"])
        paired = None
        if run_ref is not None:  # the target's ratio: the best paper pipeline and the reference in alternation
            pred = load_predictor(ckpts["paper_resnet50_512"], best["runtime"],
                                  int8.get("paper_resnet50_512") if best["runtime"].endswith("int8") else None)
            image, P = test_frame("paper_resnet50_512")
            paired = paired_ms(lambda: pred([image], [P]), run_ref, args.warmup, args.paired)
            del pred
            print(f"  paired: {best['runtime']} paper pipeline {paired['a_ms']:.1f} ms, compiled backbone "
                  f"{paired['b_ms']:.1f} ms, ratio {paired['ratio']:.2f} (median of {paired['pairs']} pairs)", flush=True)
        e2e.append(bench_end_to_end("paper_resnet50_512", ckpts["paper_resnet50_512"], video, best["runtime"],
                                    args.paper_video_frames, work,
                                    int8.get("paper_resnet50_512") if best["runtime"].endswith("int8") else None))
    ref_ms = ref.get("network_latency_ms")
    ratio = None if paired is None else paired["ratio"]
    demo_e2e = [r for r in e2e if r["network"] == "demo" and "fps" in r]
    trained_e2e = [r for r in e2e if r["network"] == "demo (trained)" and "fps" in r]
    summary = {"best_runtime_paper": best["runtime"], "paper_pipeline_ms": best["pipeline_latency_ms"],
               "compiled_backbone_ms": ref_ms, "ratio_pipeline_over_compiled_backbone": ratio, "paired": paired,
               "demo_end_to_end_fps_best": max((r["fps"] for r in demo_e2e), default=None),
               "demo_end_to_end_fps": {r["runtime"] + ("" if r["overlap"] else " sequential"): r["fps"]
                                       for r in e2e if r["network"] == "demo" and "fps" in r},
               "demo_trained_checkpoint": None if trained is None else str(trained),
               "demo_trained_end_to_end_fps_best": max((r["fps"] for r in trained_e2e), default=None),
               "seconds": time.perf_counter() - t_start}

    print()
    print(f"{'network':<28}{'runtime':<18}{'input':>9}{'net ms':>9}{'pipe ms':>9}{'img/s@' + str(args.batch):>10}"
          f"{'RSS MB':>9}")
    for r in rows:
        print(f"{r['network']:<28}{r['runtime']:<18}{'x'.join(map(str, r['input_size'])):>9}{r['network_latency_ms']:>9.1f}"
              f"{r['pipeline_latency_ms']:>9.1f}{r['throughput_images_per_s']:>10.2f}{r['peak_rss_mb_so_far']:>9.0f}")
    print(f"{ref['network']:<28}{ref['runtime']:<18}{'512x512':>9}{ref.get('network_latency_ms', float('nan')):>9.1f}"
          f"{'':>9}{'':>10}{ref['peak_rss_mb_so_far']:>9.0f}")
    print("(latency: median, batch 1; pipeline = preprocessing + network + decoding + 3D; RSS: this process's peak so far)")
    print()
    print(f"{'end to end on a video':<46}{'frames':>7}{'frames/s':>10}{'net fps':>9}{'det/frame':>10}{'peak RSS':>11}")
    for r in e2e:
        label = f"{r['network']} / {r['runtime']}" + ("" if r["overlap"] else " / sequential")
        if "error" in r:
            print(f"{label:<46}  FAILED: {r['error']}")
        else:
            print(f"{label:<46}{r['frames']:>7}{r['fps']:>10.2f}{r['network_fps']:>9.2f}{r['detections_per_frame']:>10.1f}"
                  f"{r['peak_rss_mb']:>8.0f} MB")
    print(f"(predict() on {args.video_frames} generated demo_A frames, 384x224 mp4: decode + preprocessing + network + "
          "decoding + 3D + writing; reader/writer threads beside the network unless 'sequential')")
    print()
    if ratio is not None:
        print(f"paper network pipeline ({best['runtime']}) / compiled bare ResNet-50 backbone: {ratio:.2f}x, the median "
              f"of {paired['pairs']} pairs timed in alternation (target <= 1.0; the rows' medians, timed apart: "
              f"{best['pipeline_latency_ms'] / ref_ms:.2f}x)")
    if summary["demo_end_to_end_fps_best"] is not None:
        print(f"demo network end to end on a video, untrained weights (K detections a frame): "
              f"{summary['demo_end_to_end_fps_best']:.1f} frames/s")
    if summary["demo_trained_end_to_end_fps_best"] is not None:
        print(f"demo network end to end on a video, trained ({trained}): "
              f"{summary['demo_trained_end_to_end_fps_best']:.1f} frames/s (target >= 25)")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "results.json"
    path.write_text(json.dumps({"machine": machine, "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "rows": rows,
                                "reference": ref, "end_to_end": e2e, "summary": summary}, indent=2) + "\n")
    print(f"written {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path} ({summary['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

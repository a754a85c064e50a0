"""Writing a synthetic SVLD-3D dataset: atomic, resumable, shardable, in worker processes.

A frame is complete when its annotation XML exists: the image and the mask
are written first, the XML last, each atomically (temporary file, then
rename). Running the same command again skips complete frames, so a killed
run resumes and ends with exactly the dataset an uninterrupted run writes.
``shard = (K, N)`` takes the frame indices ``i`` with ``i % N == K``.
"""
from __future__ import annotations

import json
import os
import resource
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from centerloc3d.io.files import write_bytes_atomic, write_text_atomic
from centerloc3d.io.svld3d import DatasetLayout, write_annotation, write_calibration
from centerloc3d.scene import SceneConfig, load_scene

MANIFEST = "manifest.json"
MASKS = "Masks"


class DatasetConflict(ValueError):
    """The output folder holds a dataset of another scene or seed."""


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("centerloc3d")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


def split_of(index: int) -> str:
    """The deterministic 9:1 train/val split of frame ``index``."""
    return "val" if index % 10 == 9 else "train"


def parse_shard(text: str | None) -> tuple[int, int]:
    """``"K/N"`` (0 <= K < N) -> ``(K, N)``; None -> ``(0, 1)``."""
    if not text:
        return 0, 1
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise ValueError(f"--shard must be K/N with integers, got {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise ValueError(f"--shard K/N needs 0 <= K < N, got {text!r}")
    return k, n


@dataclass
class GenerateReport:
    written: int
    skipped: int
    seconds: float
    timings: dict
    peak_rss_mb: float


def _manifest_key(scene: SceneConfig, seed: int) -> dict:
    return {"scene": scene.name, "scene_hash": scene.config_hash(), "seed": int(seed)}


def prepare_output(scene: SceneConfig, out: Path, seed: int, overwrite: bool, masks: bool = False) -> DatasetLayout:
    """Create the layout, refuse a folder of another scene/seed (unless ``overwrite``), write Calib and the manifest."""
    layout = DatasetLayout(out)
    manifest_path = out / MANIFEST
    key = _manifest_key(scene, seed)
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except json.JSONDecodeError:
            old = {}
        datasets = old.get("datasets", [])
        same = [d for d in datasets if d.get("scene") == scene.name]
        if same and not overwrite and any((d.get("scene_hash"), d.get("seed")) != (key["scene_hash"], key["seed"]) for d in same):
            raise DatasetConflict(f"{out}: holds scene '{scene.name}' generated with another config or seed "
                                  f"(manifest {manifest_path}); use --overwrite or another --out")
    for sub in ("JPEGImages", "Annotations", "Calib", "ImageSets/Main") + ((MASKS,) if masks else ()):
        (out / sub).mkdir(parents=True, exist_ok=True)
        for stale in (out / sub).glob(".*.tmp*"):  # temporary files of a killed run
            stale.unlink(missing_ok=True)
    write_calibration(scene.camera_model(), layout.calibration(scene.name))
    return layout


def update_manifest(scene: SceneConfig, out: Path, seed: int) -> dict:
    """Rewrite the manifest and the splits from the complete frames on disk."""
    layout = DatasetLayout(out)
    manifest_path = out / MANIFEST
    try:
        old = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    except json.JSONDecodeError:
        old = {}
    datasets = [d for d in old.get("datasets", []) if d.get("scene") != scene.name]
    prefix = f"{scene.name}_"
    frames = sorted(i for i in layout.annotation_ids() if i.startswith(prefix) and i[len(prefix):].isdigit())
    entry = dict(_manifest_key(scene, seed), frames=len(frames), package_version=package_version(),
                 scene_file=str(scene.source))
    datasets.append(entry)
    datasets.sort(key=lambda d: d["scene"])
    all_ids = layout.annotation_ids()
    splits = {"train": [], "val": []}
    for i in all_ids:
        stem = i.rsplit("_", 1)[-1]
        splits[split_of(int(stem)) if stem.isdigit() else "train"].append(i)
    for name, ids in splits.items():
        layout.write_split(name, ids)
    layout.write_split("trainval", all_ids)
    manifest = {"format": "SVLD-3D", "generator": "simgen", "datasets": datasets,
                "counts": {"images": len(all_ids), **{k: len(v) for k, v in splits.items()}}}
    write_text_atomic(manifest_path, json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return manifest


def write_frame(frame, layout: DatasetLayout, masks: bool) -> float:
    """Write one frame: image, mask, then the XML (the completion marker). Returns seconds spent encoding."""
    from .frame import scratch

    t0 = time.perf_counter()
    bgr = cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR, dst=scratch(frame.image.shape, "bgr"))
    ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, frame.jpeg_quality])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {frame.image_id}")
    png = None
    if masks:
        ok, png = cv2.imencode(".png", frame.instances)
        if not ok:
            raise RuntimeError(f"PNG encoding failed for {frame.image_id}")
    encode = time.perf_counter() - t0
    write_bytes_atomic(layout.image(frame.image_id), jpg.tobytes())
    if png is not None:
        write_bytes_atomic(layout.root / MASKS / f"{frame.image_id}.png", png.tobytes())
    write_annotation(frame.annotation, layout.annotation(frame.image_id))
    return encode


# ---------------------------------------------------------------------------- workers
_WORKER: dict = {}
WRITE_DEPTH = 2  # rendered frames waiting for the writer thread (each 1080p frame holds ~10 MB)


def _init_worker(scene_path: str, backend: str, out: str, masks: bool) -> None:
    from .frame import prepare_noise_bank
    from .render import Renderer, select_backend

    select_backend(backend)
    scene = load_scene(scene_path)
    camera = scene.camera_model()
    w, h = camera.image_size
    bank = prepare_noise_bank(w * h * 3)  # built in a thread while the renderer starts and draws the first frame
    _WORKER.update(scene=scene, camera=camera, renderer=Renderer(camera.image_size, backend=backend),
                   layout=DatasetLayout(out), masks=masks, noise_bank=bank)


def one_blas_thread():
    """A context in which NumPy's BLAS runs in the calling thread only (``threadpoolctl``).

    The frame's small matrix products gain nothing from a second BLAS thread,
    and OpenBLAS's idle worker spins after each of them: measured here, 54-67
    ms of CPU a 1080p frame taken from the rasteriser's two threads on a
    2-core machine (the per-thread CPU times of ``generate``). Results are
    the same (each product is computed by one thread either way).
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _work(seed: int, indices, done=None) -> list[dict]:
    """Render frames ``indices`` in this thread while a writer thread encodes and writes the previous ones.

    Returns one result per frame written, in order; ``done()`` is called after each (in the writer thread).
    Every frame rendered is written before this returns, also when rendering a later one raised (that
    exception then propagates; a frame whose writing failed is incomplete, without its XML).
    """
    from centerloc3d.io.overlap import WriteBehind

    from .frame import make_frame

    w = _WORKER
    results = []

    def write(frame) -> None:
        t0 = time.perf_counter()
        encode = write_frame(frame, w["layout"], w["masks"])
        timings = dict(frame.timings, encode=encode, write=time.perf_counter() - t0 - encode)
        results.append({"index": frame.index, "timings": timings, "objects": len(frame.annotation.objects),
                        "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0})
        if done is not None:
            done()

    sink = WriteBehind(write, depth=WRITE_DEPTH, name="simgen-write")
    try:
        with one_blas_thread():
            for i in indices:
                sink.submit(make_frame(w["scene"], w["camera"], seed, i, w["renderer"]))
    except BaseException:
        try:
            sink.close()
        except Exception:  # the rendering's exception is the one to report
            pass
        raise
    sink.close()
    return results


def chunks(todo: list[int], workers: int) -> list[list[int]]:
    """``todo`` cut into consecutive runs for the worker processes: about 4 per worker, at most 8 frames each."""
    size = max(1, min(8, -(-len(todo) // (4 * workers))))
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def frames_to_do(scene: SceneConfig, layout: DatasetLayout, indices) -> tuple[list[int], int]:
    from .frame import image_id

    todo = [i for i in indices if not layout.annotation(image_id(scene, i)).exists()]
    return todo, len(list(indices)) - len(todo)


def generate(scene_path, num: int, out, seed: int = 0, workers: int = 1, shard=(0, 1), backend: str = "egl",
             masks: bool = False, start: int = 0, overwrite: bool = False, progress: bool = True) -> GenerateReport:
    """Generate frames ``start .. start + num - 1`` (this shard's part) of ``(scene, seed)`` into ``out``."""
    if num < 0 or start < 0:
        raise ValueError("--num and --start must be >= 0")
    if workers < 1:
        raise ValueError("--workers must be >= 1")
    scene = load_scene(scene_path)
    out = Path(out)
    layout = prepare_output(scene, out, seed, overwrite, masks)
    k, n = shard
    indices = [i for i in range(start, start + num) if i % n == k]
    todo, skipped = frames_to_do(scene, layout, indices)
    t0 = time.perf_counter()
    results = []
    bar = tqdm(total=len(todo), unit="frame", desc=f"simgen {scene.name}", disable=not progress, dynamic_ncols=True)
    if workers == 1:
        _init_worker(str(scene_path), backend, str(out), masks)
        try:
            results = _work(seed, todo, done=lambda: bar.update(1))
        finally:
            _WORKER["renderer"].close()
            _WORKER.clear()
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_init_worker,
                                 initargs=(str(scene_path), backend, str(out), masks)) as pool:
            futures = [pool.submit(_work, seed, chunk) for chunk in chunks(todo, workers)]
            for fut in as_completed(futures):
                results.extend(fut.result())
                bar.update(len(results) - bar.n)
    bar.close()
    seconds = time.perf_counter() - t0
    update_manifest(scene, out, seed)
    keys = ("scene", "render", "labels", "effects", "encode", "write")
    timings = {key: float(np.sum([r["timings"][key] for r in results])) for key in keys}
    peak = max([r["rss_mb"] for r in results], default=0.0)
    return GenerateReport(written=len(results), skipped=skipped, seconds=seconds, timings=timings, peak_rss_mb=peak)


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 2))

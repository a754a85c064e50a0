"""``make bench-simgen``: generator throughput for scene A at 1920x1080 and 512x512.

Prints end-to-end frames/s (with --workers 1 and 2), the split of the time
per frame (scene building, rendering, labels, camera effects in the rendering
thread; encoding and writing in each worker's writer thread, which overlaps
them with the rendering of the next frame) and the peak resident memory per
worker.

First, the generator against the renderer's limit at 1920x1080, all in the
same run (absolute rates move with the machine's load, ratios much less): a
bare pyrender scene (ground plane + 12 boxes, flat shader, one colour+depth
pass, ``OffscreenRenderer.render``) measured before and after the generator,
``generate(..., workers=1)`` end to end (its rate, and the start-up-free rate
from the difference of a short and a long run), and the frame loop with the
renderer's fast read-back off and on (``Renderer(fast=False/True)``). The
target's ratio is then timed in alternation (``--pairs``, 5): a bare pass, a
``generate`` of as many frames into a fresh folder (start-up included), the
next bare pass, ...; each ``generate`` is divided by the mean of the bare
passes on its two sides and the ratio printed is the median of these pairs
(the bare pass alone moves between 11 and 15.6 frames/s within a run here, so
one generator run set against bare passes timed a minute apart says 0.53x or
0.71x of the same code).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def scene_at(size: tuple[int, int], tmp: Path) -> Path:
    text = (ROOT / "scenes" / "A.yaml").read_text()
    if size != (1920, 1080):
        # same view: the focal scales with the image width
        w, h = size
        text = text.replace("focal: 2878.13", f"focal: {2878.13 * w / 1920:.4f}").replace("image_size: [1920, 1080]", f"image_size: [{w}, {h}]")
        text = text.replace("name: A", f"name: A_{w}x{h}")
    path = tmp / f"A_{size[0]}x{size[1]}.yaml"
    path.write_text(text)
    return path


def bare_pass_rate(camera, frames: int, backend: str = "egl") -> tuple[float, float]:
    """Frames/s of one colour+depth pass of a bare scene (a ground plane and 12 boxes, flat shader):
    ``(per wall second, per CPU second of this process)``."""
    import time

    import numpy as np
    import trimesh

    from simgen.render import _import_pyrender, camera_intrinsics_pose, select_backend

    select_backend(backend)
    pr = _import_pyrender()
    K, R, C = camera_intrinsics_pose(camera)
    w, h = camera.image_size
    scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
    # the ground under the camera's view: the rays through the bottom corners and well above the horizon
    ground = camera.backproject([[0.0, h - 1.0], [w - 1.0, h - 1.0]], 0.0)
    y0, y1 = float(ground[:, 1].min()), float(ground[:, 1].min()) + 400.0
    plane = trimesh.Trimesh(vertices=[[-300, y0, 0], [300, y0, 0], [300, y1, 0], [-300, y1, 0]], faces=[[0, 1, 2], [0, 2, 3]])
    plane.visual.vertex_colors = np.tile([90, 90, 90, 255], (4, 1))
    scene.add(pr.Mesh.from_trimesh(plane, smooth=False))
    centre = camera.backproject([[w / 2.0, h / 2.0]], 0.0)[0]
    for i in range(12):  # two rows of six cars along the view
        box = trimesh.creation.box(extents=(1.8, 4.5, 1.5))
        box.visual.vertex_colors = np.tile([200, 40 + 15 * i, 40, 255], (len(box.vertices), 1))
        pose = np.eye(4)
        pose[:3, 3] = [centre[0] + (-2.0 if i % 2 else 2.0), y0 + 8.0 + 9.0 * (i // 2) * (centre[1] - y0) / 30.0, 0.75]
        scene.add(pr.Mesh.from_trimesh(box, smooth=False), pose=pose)
    cam = pr.IntrinsicsCamera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2] + 0.5, cy=K[1, 2] + 0.5, znear=0.5, zfar=3000.0)
    pose = np.eye(4)
    pose[:3, :3] = R.T @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = C
    scene.add(cam, pose=pose)
    r = pr.OffscreenRenderer(w, h)
    try:
        r.render(scene, flags=pr.RenderFlags.FLAT)  # warm-up: shaders and buffers
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(frames):
            r.render(scene, flags=pr.RenderFlags.FLAT)
        return frames / (time.perf_counter() - t0), frames / (time.process_time() - c0)
    finally:
        r.delete()


def frame_loop_rate(scene_path: Path, frames: int, fast: bool, backend: str = "egl") -> tuple[float, float]:
    """Frames/s of ``make_frame`` in this process (no encoding or writing), after one warm-up frame:
    ``(per wall second, per CPU second)``."""
    import time

    from centerloc3d.scene import load_scene
    from simgen.dataset import one_blas_thread
    from simgen.frame import make_frame
    from simgen.render import Renderer

    scene = load_scene(scene_path)
    camera = scene.camera_model()
    with Renderer(camera.image_size, backend=backend, fast=fast) as renderer, one_blas_thread():  # as generate runs it
        make_frame(scene, camera, 0, 10_000, renderer)
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(frames):
            make_frame(scene, camera, 0, i, renderer)
        return frames / (time.perf_counter() - t0), frames / (time.process_time() - c0)


def paired_ratios(bare_rate, generate_rate, pairs: int) -> list[float]:
    """``pairs`` ratios ``generate_rate() / mean(bare before, bare after)``, the calls alternating
    (bare, generate, bare, generate, ..., bare: ``pairs + 1`` bare passes); each callable returns frames/s."""
    bare = [bare_rate()]
    ratios = []
    for _ in range(pairs):
        g = generate_rate()
        bare.append(bare_rate())
        ratios.append(g / (0.5 * (bare[-2] + bare[-1])))
    return ratios


def renderer_limit(scene_path: Path, tmp: Path, frames: int, backend: str, pairs: int = 5) -> dict:
    """The generator at 1920x1080 against the bare pass, measured in the same run (see the module doc).

    Rates per wall second and per CPU second of this process (every thread,
    the rasteriser's included; ``generate`` with 1 worker runs in this
    process): on a machine shared with another job the CPU-time rates move
    much less than the wall-clock ones.
    """
    import statistics
    import time

    from centerloc3d.scene import load_scene
    from simgen.dataset import generate

    camera = load_scene(scene_path).camera_model()
    short = max(2, frames // 6)
    bare = [bare_pass_rate(camera, frames, backend)]
    runs = {}
    for n in (short, frames):
        c0 = time.process_time()
        r = generate(scene_path, n, tmp / f"limit_{n}", seed=0, workers=1, backend=backend, progress=False)
        runs[n] = (r.written, r.seconds, time.process_time() - c0)
    bare.append(bare_pass_rate(camera, frames, backend))
    loop = {fast: frame_loop_rate(scene_path, max(2, frames // 3), fast, backend) for fast in (False, True)}
    bare.append(bare_pass_rate(camera, frames, backend))
    (n0, t0, c0), (n1, t1, c1) = runs[short], runs[frames]
    count = iter(range(pairs))

    def generate_rate() -> float:
        r = generate(scene_path, frames, tmp / f"pair_{next(count)}", seed=0, workers=1, backend=backend, progress=False)
        return r.written / r.seconds

    ratios = paired_ratios(lambda: bare_pass_rate(camera, frames, backend)[0], generate_rate, pairs) if pairs else []
    return {"paired_ratios": ratios, "paired": statistics.median(ratios) if ratios else float("nan"),
            "bare": sum(b[0] for b in bare) / len(bare), "bare_cpu": sum(b[1] for b in bare) / len(bare),
            "bare_runs": [b[0] for b in bare], "generate": n1 / t1, "generate_cpu": n1 / c1,
            "generate_startup_free": (n1 - n0) / (t1 - t0) if t1 > t0 else float("nan"),
            "generate_startup_free_cpu": (n1 - n0) / (c1 - c0) if c1 > c0 else float("nan"),
            "loop_fast_off": loop[False][0], "loop_fast_on": loop[True][0],
            "loop_fast_off_cpu": loop[False][1], "loop_fast_on_cpu": loop[True][1], "frames": frames}


def main() -> None:
    from simgen.dataset import generate

    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--limit-frames", type=int, default=24, help="frames of the generator-vs-bare-pass comparison")
    p.add_argument("--no-table", action="store_true", help="only the comparison with the bare pass")
    p.add_argument("--pairs", type=int, default=5, help="generator runs timed in alternation with bare passes (target's ratio)")
    p.add_argument("--backend", default="egl")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        m = renderer_limit(scene_at((1920, 1080), tmp), tmp, args.limit_frames, args.backend, args.pairs)
        bare, bare_cpu = m["bare"], m["bare_cpu"]
        print(f"1920x1080, same run: bare one-pass pyrender scene {bare:.2f} frames/s, {bare_cpu:.2f} per CPU second "
              f"(wall, before/between/after: {' '.join(f'{v:.2f}' for v in m['bare_runs'])})")
        print(f"  {'':<46}{'frames/s':>9}{'ratio':>8}{'per CPU s':>11}{'ratio':>8}")
        for label, key in ((f"generate, 1 worker, {m['frames']} frames", "generate"),
                           ("generate, start-up free", "generate_startup_free"),
                           ("frame loop (no encode/write), fast read-back off", "loop_fast_off"),
                           ("frame loop (no encode/write), fast read-back on", "loop_fast_on")):
            print(f"  {label:<46}{m[key]:>9.2f}{m[key] / bare:>7.2f}x{m[key + '_cpu']:>11.2f}"
                  f"{m[key + '_cpu'] / bare_cpu:>7.2f}x")
        print(f"generator / bare pass ratio, one run against the mean of the bare passes: {m['generate'] / bare:.2f}x wall, "
              f"{m['generate_cpu'] / bare_cpu:.2f}x CPU time")
        if m["paired_ratios"]:
            print(f"generator / bare pass ratio, timed in alternation ({m['frames']} frames each, start-up included): "
                  f"{m['paired']:.2f}x, the median of {len(m['paired_ratios'])} pairs "
                  f"({' '.join(f'{r:.2f}' for r in m['paired_ratios'])}) (target >= 0.6)")
    if args.no_table:
        return
    print(f"{'size':>10} {'workers':>7} {'frames/s':>9} | per frame (ms): scene render labels effects | encode write "
          f"(writer thread) | peak RSS/worker")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for size in ((1920, 1080), (512, 512)):
            scene = scene_at(size, tmp)
            for workers in (1, 2):
                out = tmp / f"out_{size[0]}_{workers}"
                r = generate(scene, args.frames, out, seed=0, workers=workers, backend=args.backend, progress=False)
                t = {k: 1000 * v / max(r.written, 1) for k, v in r.timings.items()}
                split = " ".join(f"{t[k]:6.0f}" for k in ("scene", "render", "labels", "effects"))
                written = " ".join(f"{t[k]:6.0f}" for k in ("encode", "write"))
                # encoding and writing run in each worker's writer thread, beside the rendering of the next frame:
                # the share that matters is that of the rendering thread's other stages
                main = sum(t[k] for k in ("scene", "render", "labels", "effects"))
                non_render = 100 * (main - t["render"]) / main
                print(f"{size[0]}x{size[1]:<5} {workers:>7} {r.written / r.seconds:9.2f} | {split}  (non-render {non_render:.1f} %) "
                      f"| {written} | {r.peak_rss_mb:.0f} MB")


if __name__ == "__main__":
    main()

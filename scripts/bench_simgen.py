"""``make bench-simgen``: generator throughput for scene A at 1920x1080 and 512x512.

Prints end-to-end frames/s (with --workers 1 and 2), the split of the time
per frame (scene building, rendering, labels, camera effects, encoding,
writing) and the peak resident memory per worker.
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


def main() -> None:
    from simgen.dataset import generate

    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--backend", default="egl")
    args = p.parse_args()
    print(f"{'size':>10} {'workers':>7} {'frames/s':>9} | per frame (ms): scene render labels effects encode write | peak RSS/worker")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for size in ((1920, 1080), (512, 512)):
            scene = scene_at(size, tmp)
            for workers in (1, 2):
                out = tmp / f"out_{size[0]}_{workers}"
                r = generate(scene, args.frames, out, seed=0, workers=workers, backend=args.backend, progress=False)
                t = {k: 1000 * v / max(r.written, 1) for k, v in r.timings.items()}
                total = sum(t.values())
                split = " ".join(f"{t[k]:6.0f}" for k in ("scene", "render", "labels", "effects", "encode", "write"))
                non_render = 100 * (total - t["render"]) / total
                print(f"{size[0]}x{size[1]:<5} {workers:>7} {r.written / r.seconds:9.2f} | {split}  (non-render {non_render:.1f} %) | {r.peak_rss_mb:.0f} MB")


if __name__ == "__main__":
    main()

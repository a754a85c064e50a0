"""The ``simgen`` command line: generate, preview, check."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="simgen", description="Synthetic roadside scenes with exact 3D labels, in the SVLD-3D format.")
    sub = p.add_subparsers(dest="command", required=True)

    g = sub.add_parser("generate", help="render frames of a scene into an SVLD-3D dataset folder (resumable)")
    g.add_argument("--scene", required=True, help="scene YAML (scenes/*.yaml)")
    g.add_argument("--num", type=int, required=True, help="number of frames (indices start .. start+num-1)")
    g.add_argument("--out", required=True, help="dataset root")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--workers", type=int, default=1, help="local worker processes")
    g.add_argument("--shard", default=None, help="K/N: take the frames i with i %% N == K (0 <= K < N)")
    g.add_argument("--backend", choices=("egl", "osmesa"), default="egl")
    g.add_argument("--masks", action="store_true", help="also write Masks/{id}.png (16-bit instance ids)")
    g.add_argument("--start", type=int, default=0, help="first frame index")
    g.add_argument("--overwrite", action="store_true", help="accept a folder holding this scene with another config/seed")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=run_generate)

    v = sub.add_parser("preview", help="render one frame with its ground truth drawn over it")
    v.add_argument("--scene", required=True)
    v.add_argument("--out", required=True, help="PNG or JPEG to write")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--index", type=int, default=0)
    v.add_argument("--backend", choices=("egl", "osmesa"), default="egl")
    v.set_defaults(func=run_preview)

    c = sub.add_parser("check", help="validate a dataset (files, reprojection, vertex order, masks)")
    c.add_argument("root")
    c.set_defaults(func=run_check)
    return p


def run_generate(args) -> int:
    from .dataset import generate, parse_shard

    report = generate(args.scene, args.num, args.out, seed=args.seed, workers=args.workers, shard=parse_shard(args.shard),
                      backend=args.backend, masks=args.masks, start=args.start, overwrite=args.overwrite,
                      progress=not args.quiet)
    fps = report.written / report.seconds if report.seconds > 0 else 0.0
    print(f"wrote {report.written} frames ({report.skipped} already complete) to {args.out} in {report.seconds:.1f} s ({fps:.2f} frames/s)")
    return 0


def run_preview(args) -> int:
    import cv2

    from centerloc3d.scene import load_scene
    from centerloc3d.viz import draw_objects

    from .frame import make_frame
    from .render import Renderer

    scene = load_scene(args.scene)
    camera = scene.camera_model()
    with Renderer(camera.image_size, backend=args.backend) as renderer:
        frame = make_frame(scene, camera, args.seed, args.index, renderer)
    image = draw_objects(frame.image, frame.annotation.objects)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise ValueError(f"{args.out}: cannot write this image format")
    print(f"wrote {args.out}: {len(frame.annotation.objects)} vehicles")
    return 0


def run_check(args) -> int:
    from .check import check_dataset

    report = check_dataset(args.root)
    types = ", ".join(f"{k} {v}" for k, v in sorted(report.objects.items())) or "none"
    print(f"{args.root}: {report.images} images, objects: {types}")
    print(f"max reprojection error {report.max_reprojection_px:.4f} px, max vertex-order error {report.max_order_error_m:.2e} m")
    for err in report.errors[:50]:
        print("ERROR", err)
    if len(report.errors) > 50:
        print(f"... and {len(report.errors) - 50} more errors")
    print("OK" if report.ok else f"{len(report.errors)} problems")
    return 0 if report.ok else 1


def main(argv=None) -> int:
    from centerloc3d.config_schema import ConfigError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"simgen: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

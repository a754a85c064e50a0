"""``centerloc3d data lift``: hand-drawn 2D boxes of real frames -> an SVLD-3D root of weak 3D labels."""
from __future__ import annotations


def add_lift_parser(ds) -> None:
    c = ds.add_parser(
        "lift", help="lift hand-drawn 2D boxes of real frames to 3D labels (an SVLD-3D root to fine-tune on)",
        description="Each rectangle of BOXES (YAML: frame: {vehicles: [[x1, y1, x2, y2, type], ...], ignore: [...]}, "
                    "as scenes/labels/A_real_frames_2d.yaml) becomes the road-aligned 3D box of its type's mean size "
                    "(trucks and buses: length fitted within the prior) standing on the road, placed so that its "
                    "projection fits the rectangle (centerloc3d.annotate.lift). The labels are exact projections of "
                    "these boxes; the boxes are as good as the rectangles (about 0.1-0.5 m at 100 m for scene A's "
                    "camera and a +-10 px rectangle). Ignore boxes are not written: a frame with ignored vehicles "
                    "teaches 'no vehicle' there, so keep such frames' weight low or draw every vehicle.")
    c.add_argument("boxes", help="YAML of hand-drawn rectangles")
    c.add_argument("--images", required=True, help="folder of the frames' images (<frame>.jpg or .png)")
    c.add_argument("--calib", required=True, help="the frames' camera: official calibration XML or BrnoCompSpeed JSON")
    c.add_argument("--frames", nargs="+", help="frames to take (default: all of BOXES)")
    c.add_argument("--out", required=True, help="SVLD-3D root to write (split 'all')")
    c.add_argument("--fit-scale", action="store_true",
                   help="scale each car's mean size (0.72-1.28) to fit its rectangle best, as official labels fit "
                        "boxes to the image (default: the mean size)")
    c.set_defaults(func=run_lift)


def run_lift(args) -> int:
    import sys
    from pathlib import Path

    import cv2

    from ..annotate.lift import write_lifted_root
    from ..io.calib_files import read_camera_file
    from ..io.files import DataFormatError

    images = sorted(p for p in Path(args.images).glob("*") if p.suffix.lower() in (".jpg", ".png"))
    first = cv2.imread(str(images[0]), cv2.IMREAD_COLOR) if images else None
    if first is None:
        print(f"error: {args.images}: no readable .jpg / .png image", file=sys.stderr)
        return 1
    try:
        camera = read_camera_file(args.calib, (first.shape[1], first.shape[0]))
        counts = write_lifted_root(args.boxes, args.images, camera, args.out, args.frames, args.fit_scale)
    except (DataFormatError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"{sum(counts.values())} labels in {len(counts)} frames -> {args.out} (split 'all')")
    return 0

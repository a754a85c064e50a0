"""``centerloc3d data convert``: KITTI / Rope3D <-> SVLD-3D."""
from __future__ import annotations

import sys

PAIRS = {("kitti", "svld3d"), ("rope3d", "svld3d"), ("svld3d", "kitti")}


def add_convert_parser(ds) -> None:
    c = ds.add_parser(
        "convert", help="convert KITTI / Rope3D labels to SVLD-3D, or SVLD-3D to KITTI files with Rope3D ground planes",
        description="--from kitti|rope3d --to svld3d SRC OUT: each frame's camera is its calib P2 over the ground plane "
                    "(Rope3D: denorm/{id}.txt; KITTI: the level plane y = H, H the median bottom-centre y of the frame's "
                    "objects or --camera-height), in the road-plane world frame (z up, y along the viewing direction "
                    "on the road, origin under the camera); Car/Van -> Car, Truck, Bus kept, other types skipped and "
                    "counted. --from svld3d --to kitti SRC OUT: OUT/training/{label_2,calib,denorm,image_2} in Rope3D's "
                    "box convention. Both print how far each label's 2D box is from the tightest rectangle of its "
                    "projected 3D box (median / max; per object in a CSV).")
    c.add_argument("--from", dest="source", choices=["kitti", "rope3d", "svld3d"], required=True, help="source format")
    c.add_argument("--to", dest="target", choices=["svld3d", "kitti"], required=True, help="target format")
    c.add_argument("src", help="source: KITTI/Rope3D folder (with training/label_2 or label_2) or an SVLD-3D root")
    c.add_argument("out", help="destination folder (not inside the source)")
    c.add_argument("--camera-height", type=float, default=None, metavar="H",
                   help="--from kitti: the ground plane y = H (m) for every frame instead of each frame's median "
                        "bottom-centre y (KITTI's cameras are 1.65 m above the road)")
    c.add_argument("--image-size", type=int, nargs=2, default=None, metavar=("W", "H"),
                   help="image size (px) for frames whose image is missing (their labels are converted without it)")
    c.add_argument("--report-csv", default=None, help="per-object 2D-box distances (default OUT/convert_box2d.csv)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=run_convert)


def run_convert(args) -> int:
    from ..io.files import DataFormatError

    if (args.source, args.target) not in PAIRS:
        print(f"error: --from {args.source} --to {args.target} is not a conversion (choose one of: "
              + ", ".join(f"--from {a} --to {b}" for a, b in sorted(PAIRS)) + ")", file=sys.stderr)
        return 2
    try:
        if args.target == "svld3d":
            from ..io.kitti_import import convert_to_svld3d, format_import_report

            report = convert_to_svld3d(args.src, args.out, source=args.source, camera_height=args.camera_height,
                                       image_size=args.image_size, report_csv=args.report_csv,
                                       progress=not args.no_progress)
            print(format_import_report(report))
        else:
            if args.camera_height is not None or args.image_size is not None:
                raise ValueError("--camera-height and --image-size are for --to svld3d")
            from ..io.kitti_export import convert_to_kitti, format_export_report

            report = convert_to_kitti(args.src, args.out, report_csv=args.report_csv, progress=not args.no_progress)
            print(format_export_report(report))
    except (DataFormatError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0

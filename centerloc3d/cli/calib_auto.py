"""``centerloc3d calib auto``: a calibration from one road image (lane markings), optionally refined with marks."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..io.files import DataFormatError
from ..io.svld3d import write_calibration


def add_parser(cs) -> None:
    a = cs.add_parser("auto", help="calibrate from one road image: lane markings, road vanishing point, VWL from priors",
                      description="Detect the lane markings inside the road mask, the road vanishing point and the lane "
                                  "lines, then VWL from the lane width and the dash pattern priors (roll 0, principal "
                                  "point at the image centre). Writes the calibration, a picture of what was found, and "
                                  "prints a confidence in [0, 1].")
    a.add_argument("--image", required=True, help="a frame of the camera (PNG/JPEG), ideally without traffic")
    a.add_argument("--mask", help="road mask (same size; non-zero = road): markings are searched inside it")
    a.add_argument("--lane-width", type=float, default=None,
                   help="lane width prior (m; default: the road standard's, 3.5 m with a stated --dash)")
    a.add_argument("--dash", nargs=2, type=float, default=None, metavar=("LENGTH", "GAP"),
                   help="dash pattern of the lane dividers (m): dash length and gap (default: try the Czech road "
                        "standards, 3 + 6 m with 3.5 m lanes and motorways' 6 + 12 m with 3.75 m lanes, and keep the "
                        "first unless the other is 3 times more likely by the fit and a camera height prior of "
                        "8 m within a factor 1.5)")
    a.add_argument("--marks", help="CSV u1,v1,u2,v2,metres: refine with these marks and the lane lines found")
    a.add_argument("--seed", type=int, default=0, help="seed of the vanishing-point RANSAC")
    a.add_argument("--picture", help="PNG of what was found (default: next to --out, *_found.png)")
    a.add_argument("--out", required=True, help="calibration XML to write (official format)")
    a.set_defaults(func=run_auto)


def _read_image(path):
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: image not found")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DataFormatError(path, "image", "not a readable image")
    return image


def refine_auto(camera, lines, marks):
    """``camera`` fitted to ``marks`` and the found lane lines (road-parallel), focal, tilt, pan, height free."""
    from ..calibration.robust import fit_camera

    return fit_camera(camera, marks, parallel_lines=np.array([ln.line for ln in lines]) if lines else None)


def run_auto(args) -> int:
    from ..calibration.auto_picture import draw_calibration
    from ..calibration.from_image import calibrate_image
    from ..calibration.marks import mark_errors
    from ..io.video import read_mask
    from .calib import describe, read_marks

    image = _read_image(args.image)
    mask = read_mask(args.mask, image.shape[:2]) if args.mask else None
    found = calibrate_image(image, mask, lane_width=args.lane_width, dash=None if args.dash is None else tuple(args.dash),
                            seed=args.seed)
    r = found.result
    vp = found.vanishing_point
    print(f"{len(found.segments)} marking segments, {int(found.inliers.sum())} toward the road vanishing point "
          f"({vp[0]:.1f}, {vp[1]:.1f}); {sum(found.dashed)} dashed and {len(found.dashed) - sum(found.dashed)} solid lane lines")
    if len(found.candidates) > 1:
        for c in found.candidates:
            cc = c.result.camera
            print(f"  road standard {c.name}: lane {c.lane_width:g} m, dashes {c.dash[0]:g} + {c.dash[1]:g} m -> "
                  f"f {cc.focal:.0f} px, h {cc.height:.2f} m, fit cost {c.result.cost:.2f}, likelihood {c.likelihood:.3g}"
                  + ("  <- chosen" if c.dash == found.dash and c.lane_width == found.lane_width else ""))
    print(f"priors: lane width {found.lane_width:g} m, dashes {found.dash[0]:g} m + gaps {found.dash[1]:g} m; {r.message}")
    print(f"confidence {r.confidence:.2f} (weighted share of measurements within 10 % of the priors x min(1, n / 4) "
          "x the height prior" + (" x the chosen road standard's share of the likelihood)" if len(found.candidates) > 1
                                  else ")"))
    cam = r.camera
    if args.marks:
        marks = read_marks(args.marks)
        before = mark_errors(cam, marks)
        cam = refine_auto(cam, found.lines, marks)
        after = mark_errors(cam, marks)
        print(f"{len(marks)} marks from {args.marks}: mean |relative error| {100 * np.nanmean(np.abs(before)):.2f} % "
              f"-> {100 * np.nanmean(np.abs(after)):.2f} % (joint soft_l1 fit with the lane lines found)")
    print(describe(cam))
    write_calibration(cam, args.out)
    picture = args.picture or str(Path(args.out).with_name(Path(args.out).stem + "_found.png"))
    draw_calibration(image, found, picture, title=_title(cam, r.confidence))
    print(f"wrote {args.out} and {picture}")
    return 0


def _title(cam, confidence: float) -> str:
    fov = math.degrees(2 * math.atan(cam.image_size[0] / (2 * cam.focal)))
    return (f"f {cam.focal:.0f} px (fov {fov:.1f} deg), tilt {math.degrees(cam.tilt):.1f} deg, pan {math.degrees(cam.pan):.1f} deg, "
            f"h {cam.height:.2f} m; confidence {confidence:.2f}; cyan grid 5 m on the road")

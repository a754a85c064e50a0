"""How large real cars look under a camera's calibration, per carriageway, from hand-drawn 2D boxes.

Each car's rectangle is lifted (``centerloc3d data lift``'s least-squares box standing on the road) with the
mean car of the size priors scaled by s, for s from 0.72 to 1.28 in steps of 0.02; the s whose projection fits
the rectangle best is the car's apparent scale (:func:`centerloc3d.annotate.lift.apparent_scale`). Printed: one
row per car (world x, y of the lifted box, s, the fit's rms in px against the mean car's) and the median s per
carriageway of the scene. A median on one side of the road far from the other side's says that the calibration
shrinks (or stretches) that side: see ``size_scale`` of a carriageway (:class:`centerloc3d.scene.Carriageway`).

    .venv/bin/python scripts/apparent_size.py                     # scene A's real frames (the defaults)
    .venv/bin/python scripts/apparent_size.py --boxes B.yaml --calib C.xml --scene S.yaml
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    from centerloc3d.annotate.lift import apparent_scale, lift_rectangle
    from centerloc3d.io.svld3d import read_calibration
    from centerloc3d.metrics.hand_boxes import read_hand_boxes
    from centerloc3d.scene import load_scene
    from vehicle_meshes.types import SIZE_PRIORS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boxes", default=str(ROOT / "scenes" / "labels" / "A_real_frames_2d.yaml"))
    ap.add_argument("--calib", default=str(ROOT.parent / "shared" / "reference" / "svld3d" / "Calib"
                                          / "session0_centre_calibParams.xml"))
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "A_real.yaml"), help="its road gives the carriageways")
    ap.add_argument("--image-size", nargs=2, type=int, default=(1920, 1080))
    args = ap.parse_args(argv)
    camera = read_calibration(args.calib, tuple(args.image_size))
    road = load_scene(args.scene).road
    mean = np.array([p.truncated_mean for p in SIZE_PRIORS["Car"]])
    groups: dict[str, list[float]] = {}
    print("frame                      x (m)   y (m)   scale   rms (px)   rms at 1.0")
    for frame, boxes in read_hand_boxes(args.boxes).items():
        cars = [r for r, t in zip(boxes["vehicles"], boxes["types"]) if t == "Car"]
        for rect in cars:
            s, centre, _, rms = apparent_scale(camera, rect, mean)
            rms1 = lift_rectangle(camera, rect, mean)[2]
            x = float(centre[0])
            direction = road.direction_at(x)
            way = "off the road" if direction == "parked" else f"{direction} carriageway"
            groups.setdefault(way, []).append(s)
            print(f"{frame:24s} {x:7.1f} {centre[1]:7.1f}   {s:5.2f}   {rms:7.1f}   {rms1:9.1f}   {way}")
    for way, s in groups.items():
        print(f"median apparent scale, {way}: {np.median(s):.2f} ({len(s)} cars)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

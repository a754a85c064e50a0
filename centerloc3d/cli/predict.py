"""``centerloc3d predict``: run a checkpoint over an image, a folder of images or a video."""
from __future__ import annotations


def add_parser(sub) -> None:
    from ..constants import DRAWN_BOXES

    p = sub.add_parser("predict", help="detect vehicles in an image, a folder of images or a video (SVLD-3D XML, "
                                       "annotated frames or video, BEV plot, JSON lines)")
    p.add_argument("input", metavar="INPUT", help="an image (.jpg/.jpeg/.png/.bmp), a folder of images or a video")
    p.add_argument("--checkpoint", required=True, help="checkpoint written by 'centerloc3d train' (best.pt / last.pt)")
    add_camera_arguments(p)
    p.add_argument("--out", required=True, help="output folder (an SVLD-3D root LabelImg-3D opens)")
    p.add_argument("--score-threshold", type=float, default=None, help="drop detections below this score "
                                                                       "(default: the checkpoint's eval.predict_threshold, its "
                                                                       "operating point, else its eval.score_threshold)")
    p.add_argument("--K", type=int, default=None, help="at most K detections per frame (default: the checkpoint's)")
    add_decoding_arguments(p)
    p.add_argument("--stride", type=int, default=1, help="every N-th frame (or image of a folder)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--batch", type=int, default=1, help="frames per network call")
    p.add_argument("--draw", choices=DRAWN_BOXES, default="box",
                   help="what the annotated pictures draw of each detection: box (its 3D box projected through the "
                        "frame's camera: the box its x, y and size describe; default), vertices (the vertex head's "
                        "eight points, the paper's 2D output and the XML's vertex2d) or both")
    p.add_argument("--no-video", action="store_true", help="for a video: write vis/{frame}.jpg instead of annotated.mp4")
    p.add_argument("--device", default=None, help="torch device (default: cuda when present, else cpu)")
    p.add_argument("--brno-json", default=None, metavar="OUT.json",
                   help="for a video: also write a BrnoCompSpeed system output (camera_calibration and cars with frames, "
                        "posX, posY, id); UNTRACKED for now: every detection is its own one-frame car, posX/posY the "
                        "projected bottom centre of its 3D box")
    p.add_argument("--runtime", choices=("torch", "onnxruntime"), default="torch",
                   help="network runtime (default torch; onnxruntime: CPU, the same preprocessing and decoding)")
    p.add_argument("--onnx", default=None, metavar="MODEL.onnx",
                   help="with --runtime onnxruntime: a model written by 'centerloc3d export' of this checkpoint, "
                        "float32 or INT8 (export --int8) (default: export the checkpoint into a cache file next to it)")
    p.add_argument("--sequential", action="store_true",
                   help="one stage after the other in one thread (default: the next frames are decoded and the "
                        "outputs drawn and written in two helper threads while the network runs; the same files)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def add_decoding_arguments(p) -> None:
    """``--placement centroid|base``, ``--raw-sizes``, ``--size-anchor bottom|centroid``, ``--far-view`` and
    ``--max-distance`` (default None: the checkpoint's ``eval`` settings), for predict and eval."""
    from ..constants import PLACEMENTS, SIZE_ANCHORS

    p.add_argument("--placement", choices=PLACEMENTS, default=None,
                   help="where a box stands: centroid (the paper's, at half its height) or base (the base head's "
                        "bottom-face point on the road; a model trained with model.base_head); default: the checkpoint's")
    p.add_argument("--raw-sizes", action="store_true",
                   help="the network's own sizes, without the checkpoint's size calibration (eval.size_scale, written "
                        "by 'centerloc3d calibrate-sizes')")
    p.add_argument("--size-anchor", choices=SIZE_ANCHORS, default=None,
                   help="what the size calibration keeps of a box: bottom (its bottom face's centre) or centroid (its "
                        "2D centroid, back-projected at the calibrated half height); default: the checkpoint's "
                        "(eval.size_anchor)")
    p.add_argument("--far-view", type=far_view_argument, default=None, metavar="JSON|none",
                   help="the zoomed second view of the image's far part (eval.far_view): 'none' for the main view "
                        "alone, or a mapping such as '{\"crop\": [0.03125, 0.1111, 0.6979, 0.7037], \"from_m\": 90}' "
                        "(keys: crop, from_m, margin_m, overlap_iou); "
                        "default: the checkpoint's")
    p.add_argument("--max-distance", type=max_distance_argument, default=None, metavar="M|none",
                   help="the reporting range: drop boxes whose centre stands farther than M metres from the camera's "
                        "foot (eval.max_distance); 'none' for no limit; default: the checkpoint's")


def max_distance_argument(text: str):
    """``--max-distance``: False for ``none``, else a finite distance > 0 (m)."""
    import argparse
    import math

    if text.strip().lower() == "none":
        return False
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"a distance > 0 in metres or 'none', got {text!r}")
    return value


def far_view_argument(text: str):
    """``--far-view``: False for ``none``, else the :class:`~centerloc3d.engine.far_view.FarView` of a JSON mapping."""
    import argparse
    import json

    from ..engine.far_view import FarView

    if text.strip().lower() == "none":
        return False
    try:
        return FarView.from_config(json.loads(text))
    except (json.JSONDecodeError, TypeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"--far-view: {exc}") from None


def add_camera_arguments(p) -> None:
    """The frames' camera: ``--calib`` | ``--scene`` | ``--kitti-calib`` (with ``--denorm`` | ``--camera-height``)."""
    cam = p.add_mutually_exclusive_group(required=True)
    cam.add_argument("--calib", help="camera: official calibration XML or BrnoCompSpeed system JSON")
    cam.add_argument("--scene", help="camera: the camera of a scene YAML (the frames must have its image size)")
    cam.add_argument("--kitti-calib", metavar="CALIB.txt",
                     help="camera: a KITTI / Rope3D calib file (its P2) over the ground plane of --denorm or --camera-height")
    ground = p.add_mutually_exclusive_group()
    ground.add_argument("--denorm", metavar="DENORM.txt", help="with --kitti-calib: Rope3D ground plane file (a b c d, "
                                                               "a x + b y + c z + d = 0 in camera coordinates)")
    ground.add_argument("--camera-height", type=float, metavar="H", help="with --kitti-calib: the road is the level "
                                                                         "plane y = H (m) in camera coordinates (KITTI: 1.65)")


def camera_kwargs(args) -> dict:
    """``calib``, ``scene`` and ``ground`` of :func:`~centerloc3d.engine.predict.predict` from :func:`add_camera_arguments`."""
    ground = args.denorm if args.denorm is not None else args.camera_height
    if (args.kitti_calib is not None) != (ground is not None):
        raise ValueError("--kitti-calib needs --denorm or --camera-height, and they go only with --kitti-calib")
    return {"calib": args.calib or args.kitti_calib, "scene": args.scene, "ground": ground}


def run(args) -> int:
    from ..engine.predict import predict

    result = predict(args.checkpoint, args.input, args.out, **camera_kwargs(args), batch=args.batch,
                     stride=args.stride, max_frames=args.max_frames, video_out=not args.no_video,
                     progress=not args.quiet, score_threshold=args.score_threshold, K=args.K, device=args.device,
                     brno_json=args.brno_json, runtime=args.runtime, onnx=args.onnx,
                     overlap=not args.sequential, placement=args.placement, raw_sizes=args.raw_sizes,
                     far_view=args.far_view, size_anchor=args.size_anchor, max_distance=args.max_distance,
                     draw=args.draw)
    print(result.summary())
    return 130 if result.interrupted else 0

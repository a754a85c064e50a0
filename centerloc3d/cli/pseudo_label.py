"""``centerloc3d pseudo-label``: confident, geometrically checked detections on unlabelled frames, as SVLD-3D labels."""
from __future__ import annotations


from .predict import add_camera_arguments, camera_kwargs

IGNORE_THRESHOLD = 0.1  # least score of a removed detection kept as an ignore region (the decoding's usual 0.1)


def add_parser(sub) -> None:
    p = sub.add_parser("pseudo-label", help="label unlabelled frames with a checkpoint's confident detections that pass "
                                            "geometric checks (SVLD-3D root for training)")
    p.add_argument("input", metavar="INPUT", help="an image, a folder of images or a video")
    p.add_argument("--checkpoint", required=True, help="checkpoint written by 'centerloc3d train'")
    add_camera_arguments(p)
    p.add_argument("--out", required=True, help="output SVLD-3D root (JPEGImages, Annotations, Calib, vis, pseudo_labels.json)")
    p.add_argument("--road-scene", default=None, metavar="SCENE",
                   help="scene YAML whose road extent (across) and region (along) a base point must lie in "
                        "(default: the --scene of the camera, when given)")
    p.add_argument("--road-mask", default=None, help="road mask image of the frames' size (white = road): base points "
                                                     "must project on it")
    p.add_argument("--score-threshold", type=float, default=0.5, help="least score kept (default 0.5)")
    p.add_argument("--size-tolerance", type=float, default=0.1,
                   help="size within the type's prior range widened by this fraction (default 0.1)")
    p.add_argument("--max-reprojection", type=float, default=0.15,
                   help="regressed vs projected vertices, mean distance / 2D box diagonal (default 0.15)")
    p.add_argument("--max-overlap", type=float, default=0.3, help="largest footprint IoU with a kept detection (default 0.3)")
    p.add_argument("--ignore-threshold", type=float, default=None,
                   help="a detection the checks remove that scores at least this (at most --score-threshold) becomes an "
                        f"ignore region of its frame (no 'no vehicle here' is trained there; default {IGNORE_THRESHOLD}, "
                        "or the --score-threshold when lower)")
    p.add_argument("--no-ignore-regions", action="store_true",
                   help="write no ignore regions: removed detections are background in training")
    p.add_argument("--no-scene-sizes", action="store_true",
                   help="check sizes against the type's prior alone, not times the road scene's size factors "
                        "(its carriageways' size_scale and the traffic's size_jitter)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def checks_from_args(args, image_size=None):
    """The :class:`~centerloc3d.engine.pseudo_label.PseudoLabelChecks` of the command line."""
    from ..engine.pseudo_label import PseudoLabelChecks

    road_x = road_y = mask = road = None
    jitter = 0.0
    road_scene = args.road_scene or args.scene
    if road_scene is not None:
        from ..scene import load_scene

        scene = load_scene(road_scene)
        road_x = scene.road.extent_x
        _, _, y0, y1 = scene.region_bounds()
        road_y = (y0, y1)
        if not args.no_scene_sizes:
            road, jitter = scene.road, float(scene.traffic.size_jitter)
    if args.road_mask is not None:
        import cv2

        from ..io.plates import read_road_mask

        probe = cv2.imread(str(args.road_mask), cv2.IMREAD_GRAYSCALE)
        mask = read_road_mask(args.road_mask, (probe.shape[1], probe.shape[0]) if probe is not None else (0, 0))
    return PseudoLabelChecks(score_threshold=args.score_threshold, size_tolerance=args.size_tolerance,
                             max_reprojection=args.max_reprojection, road_mask=mask, road_x=road_x, road_y=road_y,
                             max_overlap=args.max_overlap, road=road, size_jitter=jitter,
                             ignore_threshold=None if args.no_ignore_regions else ignore_threshold(args))


def ignore_threshold(args) -> float:
    """``--ignore-threshold`` as given (checked against the score threshold by the checks), else the default
    :data:`IGNORE_THRESHOLD`, or the ``--score-threshold`` when that is lower."""
    if args.ignore_threshold is not None:
        return args.ignore_threshold
    return min(IGNORE_THRESHOLD, args.score_threshold)


def run(args) -> int:
    from ..engine.pseudo_label import pseudo_label

    report = pseudo_label(args.checkpoint, args.input, args.out, checks_from_args(args), **camera_kwargs(args),
                          progress=not args.quiet)
    removed = ", ".join(f"{k} {v}" for k, v in report["removed"].items())
    print(f"pseudo-labels: {report['kept']} kept on {report['frames']} frames (removed by check: {removed}; "
          f"{report['ignore_regions']} ignore regions) -> {args.out}")
    return 0

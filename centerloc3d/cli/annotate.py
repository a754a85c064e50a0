"""``centerloc3d annotate``: a local web page to label the frames of an SVLD-3D folder in 3D."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("annotate", help="label the frames of an SVLD-3D folder in 3D in a local web page "
                                        "(boxes on the road with the camera's perspective; writes the official XML)")
    p.add_argument("root", metavar="ROOT", help="SVLD-3D folder: JPEGImages/ (frames), Calib/ (camera), "
                                                "Annotations/ (read, and written on save; the previous file kept as .bak)")
    p.add_argument("--checkpoint", default=None, help="pre-annotate frames without labels with this checkpoint "
                                                      "(written by 'centerloc3d train'): correct instead of drawing")
    p.add_argument("--score-threshold", type=float, default=None,
                   help="with --checkpoint: keep detections above this score (default: the checkpoint's)")
    p.add_argument("--K", type=int, default=None, help="with --checkpoint: at most K detections a frame")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; another address lets other "
                        "machines read the frames and write the labels)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..annotate import create_app, make_server
    from ..annotate.server import _is_loopback

    root = Path(args.root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder (ROOT must be an SVLD-3D folder)")
    if args.checkpoint is not None and not Path(args.checkpoint).is_file():
        raise FileNotFoundError(f"--checkpoint {args.checkpoint}: no such file")
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in 0..65535, got {args.port}")
    app = create_app(root, checkpoint=args.checkpoint, score_threshold=args.score_threshold, K=args.K,
                     bind_host=args.host)
    store = app.extensions["centerloc3d_store"]
    if store.problem:
        print(f"centerloc3d annotate: warning: {store.problem} (the page says so)", file=sys.stderr)
    if not _is_loopback(args.host):
        print(f"centerloc3d annotate: warning: listening on {args.host}: other machines can read the frames and "
              "write the labels", file=sys.stderr)
    try:
        server = make_server(app, args.host, args.port)
    except OSError as exc:
        raise ValueError(f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc})") from None
    host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"centerloc3d annotate: {len(store.frames)} frame(s) of {store.root} at http://{host}:{server.server_port}/ "
          "(Ctrl+C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0

"""Picture of what ``calib auto`` found: segments, lane lines, dashes, vanishing point, horizon, a metric road grid."""
from __future__ import annotations

import numpy as np

GRID_STEP_M = 5.0


def _road_grid(camera, step: float = GRID_STEP_M, half_width: float = 20.0, depth: float = 150.0):
    """Polylines ``[(K, 2)]`` px of a metric grid on the road: world lines of constant x (along the road) and
    constant y (across), ``step`` m apart, ``half_width`` m either side of the camera's foot, up to ``depth`` m."""
    out = []
    xs = np.arange(-half_width, half_width + 1e-9, step)
    ys = np.arange(step, depth + 1e-9, step)
    for x in xs:
        out.append(np.column_stack([np.full_like(ys, x), ys, np.zeros_like(ys)]))
    for y in ys:
        out.append(np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)]))
    polylines = []
    for pts in out:
        uv, s = _project(camera, pts)
        polylines.append(uv[s > 0])
    return polylines


def _project(camera, pts):
    """Pixels ``(N, 2)`` and signed depths ``(N,)`` (> 0 in front) of world points ``(N, 3)``."""
    h = pts @ camera.P[:, :3].T + camera.P[:, 3]
    s = h[:, 2] * np.sign(np.linalg.det(camera.P[:, :3]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[:, :2] / h[:, 2:3], s


def draw_calibration(image_bgr: np.ndarray, found, path, title: str = "") -> None:
    """Write a PNG of ``found`` (:class:`~centerloc3d.calibration.from_image.ImageCalibration`) over ``image_bgr``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = image_bgr.shape[:2]
    fig, ax = plt.subplots(figsize=(w / 120.0, h / 120.0), dpi=120)
    ax.imshow(image_bgr[..., ::-1] if image_bgr.ndim == 3 else image_bgr, cmap="gray")
    cam = found.result.camera
    for poly in _road_grid(cam):
        if len(poly) >= 2:
            ax.plot(poly[:, 0], poly[:, 1], color="cyan", lw=0.6, alpha=0.7)
    for (a, b), ok in zip(found.segments.ends, found.inliers):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="yellow" if ok else "grey", lw=1.0)
    vp = found.vanishing_point
    for line, dashed in zip(found.lines, found.dashed):
        far = line.segments.ends.reshape(-1, 2)
        k = np.argmax(np.linalg.norm(far - vp, axis=1))
        ax.plot([vp[0], far[k, 0]], [vp[1], far[k, 1]], color="lime" if dashed else "orange", lw=1.2, ls="--")
        if dashed:
            for a, b in line.segments.ends:
                ax.plot([a[0], b[0]], [a[1], b[1]], color="red", lw=3.0)
    a, b, c = cam.horizon()
    us = np.array([0.0, w - 1.0])
    if abs(b) > 1e-12:
        ax.plot(us, -(a * us + c) / b, color="magenta", lw=1.5, label="horizon")
    ax.plot([vp[0]], [vp[1]], marker="x", color="magenta", ms=12, mew=3, label="road vanishing point")
    ax.set_xlim(min(0, vp[0] - 20), max(w, vp[0] + 20))
    ax.set_ylim(max(h, vp[1] + 20), min(0, vp[1] - 20))
    r = found.result
    ax.set_title(title or (f"f {cam.focal:.0f} px, tilt {np.degrees(cam.tilt):.1f} deg, pan {np.degrees(cam.pan):.1f} deg, "
                           f"h {cam.height:.2f} m, confidence {r.confidence:.2f}; grid {GRID_STEP_M:g} m"), fontsize=9)
    ax.legend(loc="lower right", fontsize=7)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(str(path))
    plt.close(fig)

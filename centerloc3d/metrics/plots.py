"""Report plots (matplotlib's Agg canvas directly: no pyplot, no global backend switch)."""
from __future__ import annotations

import io

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..constants import OTHER_TYPE_COLOR, TYPE_COLORS
from ..geometry import box_corners_bev
from ..io.files import write_bytes_atomic


def _color(name: str) -> tuple[float, float, float]:
    """Matplotlib RGB (0-1) of vehicle type ``name``: its boxes' colour in images (:data:`centerloc3d.constants.TYPE_COLORS`)."""
    return tuple(c / 255.0 for c in TYPE_COLORS.get(name, OTHER_TYPE_COLOR))


def _save(fig: Figure, path) -> None:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    write_bytes_atomic(path, buf.getvalue())


def _binned_mean(x, y, width: float = 10.0):
    """Mean of ``y`` in ``width``-metre bins of ``x`` -> (bin centres, means) of non-empty bins."""
    if len(x) == 0:
        return np.zeros(0), np.zeros(0)
    b = np.floor(x / width).astype(int)
    keys = np.unique(b)
    return (keys + 0.5) * width, np.array([y[b == k].mean() for k in keys])


def _errors_vs_distance(rows, path, panels, title):
    fig = Figure(figsize=(4 * len(panels), 3.6), layout="constrained")
    dist = np.array([r["distance"] for r in rows], dtype=np.float64)
    names = np.array([r["cls_name"] for r in rows]) if rows else np.zeros(0, str)
    for k, (label, fn) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        err = np.array([fn(r) for r in rows], dtype=np.float64)
        for name in dict.fromkeys(names.tolist()):
            sel = names == name
            ax.scatter(dist[sel], err[sel], s=6, alpha=0.5, color=_color(name), label=name)
        cx, cy = _binned_mean(dist, err)
        if len(cx):
            ax.plot(cx, cy, "k.-", lw=1, label="mean (10 m bins)")
        else:
            ax.text(0.5, 0.5, "no matched objects", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("distance from camera (m)")
        ax.set_ylabel(f"{label} (m)")
        ax.grid(alpha=0.3)
        if k == 0 and len(cx):
            ax.legend(fontsize=7)
    fig.suptitle(title)
    _save(fig, path)


def plot_location_errors(rows, path) -> None:
    """Absolute x, y, z errors and E_loc of matched objects against the truth's distance hypot(x, y)."""
    _errors_vs_distance(rows, path, [("|x error|", lambda r: abs(r["dx"])), ("|y error|", lambda r: abs(r["dy"])),
                                     ("|z error|", lambda r: abs(r["dz"])), ("E_loc = |dx| + |dy|", lambda r: r["e_loc"])],
                        "Localisation error vs distance from the camera")


def plot_dimension_errors(rows, path) -> None:
    """Absolute l, w, h errors and E_dim of matched objects against the truth's distance."""
    _errors_vs_distance(rows, path, [("|l error|", lambda r: abs(r["dl"])), ("|w error|", lambda r: abs(r["dw"])),
                                     ("|h error|", lambda r: abs(r["dh"])), ("E_dim", lambda r: r["e_dim"])],
                        "Dimension error vs distance from the camera")


def _top_view(ax, feet, points=None, pad: float = 5.0, adjustable=None, marker_size: float = 8, label=None) -> None:
    """World top view: the cameras' feet ``(M, 2)`` as black triangles; with ``points (N, 2)``, limits ``pad`` m
    beyond them and the feet; equal scales, x across and y along the road (m), a light grid.

    Shared by the evaluation report's :func:`plot_bev` and the detections' :func:`plot_detections_bev`.
    """
    feet = np.asarray(feet, dtype=np.float64).reshape(-1, 2)
    ax.plot(feet[:, 0], feet[:, 1], "k^", ms=marker_size, **({} if label is None else {"label": label}))
    if points is not None:
        span = np.concatenate([np.asarray(points, dtype=np.float64).reshape(-1, 2), feet])
        ax.set_xlim(span[:, 0].min() - pad, span[:, 0].max() + pad)
        ax.set_ylim(span[:, 1].min() - pad, span[:, 1].max() + pad)
    ax.set_aspect("equal", adjustable=adjustable)
    ax.set_xlabel("x across the road (m)")
    ax.set_ylabel("y along the road (m)")
    ax.grid(alpha=0.3)


def _footprints(ax, boxes, color, fill, label):
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    for k, corners in enumerate(box_corners_bev(boxes) if len(boxes) else []):
        ax.add_patch(Polygon(corners, closed=True, fill=fill, alpha=0.35 if fill else 1.0, facecolor=color if fill else "none",
                             edgecolor=color, lw=1.2, label=label if k == 0 else None))
        head = np.array([-np.sin(boxes[k, 6]), np.cos(boxes[k, 6])]) * boxes[k, 3] / 2
        ax.plot([boxes[k, 0], boxes[k, 0] + head[0]], [boxes[k, 1], boxes[k, 1] + head[1]], color=color, lw=0.8)


def plot_bev(bev, rows, path) -> None:
    """Top view: footprints of one image's truths and predictions; matched centres of all images."""
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    if bev is not None:
        _footprints(ax, bev["true_boxes3d"], "tab:green", True, "truth")
        _footprints(ax, bev["pred_boxes3d"], "tab:red", False, "prediction")
        pts = np.concatenate([np.asarray(bev["true_boxes3d"]).reshape(-1, 7), np.asarray(bev["pred_boxes3d"]).reshape(-1, 7)])
        ax.set_title(f"image {bev['image']} (scene {bev['scene']})")
        if len(pts):
            ax.legend(fontsize=8)
    else:
        pts = np.zeros((0, 7))
    _top_view(ax, [[0.0, 0.0]], pts[:, :2], pad=5.0 + (pts[:, 3].max() if len(pts) else 0.0))  # the camera's foot
    ax2 = fig.add_subplot(1, 2, 2)
    if rows:
        g = np.array([[r["x_gt"], r["y_gt"]] for r in rows])
        p = g + np.array([[r["dx"], r["dy"]] for r in rows])
        ax2.plot(np.stack([g[:, 0], p[:, 0]]), np.stack([g[:, 1], p[:, 1]]), color="0.6", lw=0.6)
        ax2.scatter(g[:, 0], g[:, 1], s=6, color="tab:green", label="truth")
        ax2.scatter(p[:, 0], p[:, 1], s=6, color="tab:red", label="prediction")
        ax2.legend(fontsize=8)
    else:
        ax2.text(0.5, 0.5, "no matched objects", ha="center", va="center", transform=ax2.transAxes)
    ax2.set_title("matched centres, all images")
    _top_view(ax2, [[0.0, 0.0]], adjustable="datalim")
    _save(fig, path)


def plot_detections_bev(footprints: list[tuple[str, np.ndarray]], cameras: list[np.ndarray], path, title: str = "") -> None:
    """Top view (world x, y) of detections without truth (``centerloc3d predict``'s ``bev.png``).

    Args:
        footprints: ``[(type, (4, 2) corners (m))]``, coloured by type (:data:`centerloc3d.constants.TYPE_COLORS`).
        cameras: ``(3,)`` camera centres (m); their feet are drawn as triangles.
        path: the PNG written.
        title: the plot's title (default ``'detections, top view'``).
    """
    from matplotlib.collections import PolyCollection

    fig = Figure(figsize=(6, 8), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    alpha = float(np.clip(30.0 / max(len(footprints), 1), 0.05, 0.6))
    pts = [np.zeros((0, 2))]
    for name in dict.fromkeys(n for n, _ in footprints):
        polys = np.stack([c for n, c in footprints if n == name])
        rgb = _color(name)
        ax.add_collection(PolyCollection(polys, facecolors=[(*rgb, alpha)], edgecolors=[(*rgb, min(1.0, 2 * alpha))],
                                         linewidths=0.6, label=f"{name} ({len(polys)})"))
        pts.append(polys.reshape(-1, 2))
    cams = np.array([c[:2] for c in cameras]).reshape(-1, 2) if cameras else np.zeros((1, 2))
    _top_view(ax, cams, np.concatenate(pts), pad=5.0, adjustable="datalim", marker_size=9, label="camera")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "detections, top view")
    _save(fig, path)


def plot_pr_curves(curves, path) -> None:
    """Precision/recall curves, one panel per AP metric, one line per class."""
    metrics = list(curves)
    fig = Figure(figsize=(3.6 * max(len(metrics), 1), 3.4), layout="constrained")
    for k, metric in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), k + 1)
        for name, c in curves[metric].items():
            if len(c["recall"]):
                ax.plot(c["recall"], c["precision"], lw=1.2, color=_color(name), label=name)
        ax.set_xlim(0, 1.02)
        ax.set_ylim(0, 1.02)
        ax.set_title(metric)
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    _save(fig, path)

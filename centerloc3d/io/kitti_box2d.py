"""How far a label's 2D box is from the tightest rectangle of its projected 3D box, and the CSV of it."""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import write_text_atomic

CSV_FIELDS = ("frame", "line", "source_type", "type", "label_x1", "label_y1", "label_x2", "label_y2",
              "proj_x1", "proj_y1", "proj_x2", "proj_y2", "d_left", "d_top", "d_right", "d_bottom", "max_px")


def tight_rectangle(vertices2d, image_size) -> np.ndarray:
    """``(N, 4)`` ``x1 y1 x2 y2`` (px) of projected vertices ``(N, M, 2)``, clipped to ``[0, W-1] x [0, H-1]``
    as KITTI's 2D boxes are."""
    v = np.asarray(vertices2d, dtype=np.float64)
    lim = np.asarray(image_size, dtype=np.float64) - 1.0
    lo = np.clip(v.min(axis=-2), 0.0, lim)
    hi = np.clip(v.max(axis=-2), 0.0, lim)
    return np.concatenate([lo, hi], axis=-1)


def side_distances(label_boxes, projected_boxes) -> np.ndarray:
    """``(N, 4)`` absolute differences (px) of the left, top, right and bottom sides of two ``(N, 4)`` ``x1 y1 x2 y2``."""
    return np.abs(np.asarray(label_boxes, dtype=np.float64) - np.asarray(projected_boxes, dtype=np.float64))


@dataclass
class Box2dRow:
    """One object of the report: its frame, label line, types and both rectangles ``(4,)`` (x1 y1 x2 y2, px)."""

    frame: str
    line: int
    source_type: str
    type: str
    label: np.ndarray
    projected: np.ndarray

    @property
    def sides(self) -> np.ndarray:
        return side_distances(self.label[None], self.projected[None])[0]

    @property
    def max_px(self) -> float:
        return float(self.sides.max())


def summary(rows) -> dict:
    """``{"n", "median_px", "max_px", "worst"}`` of the per-object largest side distance (worst: frame and line)."""
    if not rows:
        return {"n": 0}
    d = np.array([r.max_px for r in rows])
    worst = rows[int(np.argmax(d))]
    return {"n": len(rows), "median_px": float(np.median(d)), "max_px": float(d.max()),
            "worst": f"{worst.frame} line {worst.line}"}


def vehicles_text(counts) -> str:
    """``'4 vehicles (Bus 1, Car 3)'`` from a ``{type: count}`` mapping (types sorted; ``'0 vehicles (none)'``)."""
    types = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"
    return f"{sum(counts.values())} vehicles ({types})"


def report_lines(rows, csv_path, compared: str) -> list[str]:
    """The summary lines of a conversion's 2D box distances: median and largest over the rows
    (``compared``: which two rectangles), then where the per-object CSV is."""
    s = summary(rows)
    lines = []
    if s["n"]:
        lines.append(f"2D box distance ({compared}; largest side, px) over {s['n']} vehicles: "
                     f"median {s['median_px']:.2f}, max {s['max_px']:.2f} ({s['worst']})")
    lines.append(f"per-object distances: {csv_path}")
    return lines


def write_report_csv(rows, path, default) -> Path:
    """:func:`write_csv` of ``rows`` at ``path``, or at ``default`` when ``path`` is None; returns the file's path."""
    path = Path(path) if path is not None else Path(default)
    write_csv(path, rows)
    return path


def write_csv(path, rows) -> None:
    """The per-object report (:data:`CSV_FIELDS`), written atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in rows:
        w.writerow([r.frame, r.line, r.source_type, r.type, *(f"{v:.2f}" for v in r.label),
                    *(f"{v:.2f}" for v in r.projected), *(f"{v:.3f}" for v in r.sides), f"{r.max_px:.3f}"])
    write_text_atomic(path, buf.getvalue())

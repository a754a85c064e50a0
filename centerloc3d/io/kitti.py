"""KITTI / Rope3D text files: object labels, calibration (``P2``), ground plane (``denorm``).

Label line (one object, space separated; KITTI object devkit)::

    type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y [score]

``x1 y1 x2 y2`` is the 2D box (px), ``h w l`` the dimensions (m), ``x y z``
the bottom centre in camera coordinates (m; x right, y down, z forward),
``rotation_y`` (rad) about camera +y. Calibration: ``key: numbers`` lines;
``P2`` (3x4, row-major) projects camera coordinates to the image. KITTI also
writes ``P0 P1 P3 R0_rect Tr_velo_to_cam Tr_imu_to_velo``; Rope3D only ``P2``.
Rope3D's ``denorm``: one line ``a b c d``, the ground plane
``a x + b y + c z + d = 0`` in camera coordinates.

Every error names the file, the line and the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import DataFormatError, write_text_atomic

LABEL_FIELDS = ("type", "truncated", "occluded", "alpha", "x1", "y1", "x2", "y2", "h", "w", "l", "x", "y", "z", "rotation_y")


@dataclass
class KittiObject:
    """One label line.

    Attributes:
        type: class name as written (``Car``, ``Van``, ``car``, ``DontCare``, ...).
        truncated: fraction outside the image (0..1; -1 for DontCare).
        occluded: 0 visible, 1 partly, 2 largely occluded, 3 unknown (-1 for DontCare).
        alpha: observation angle (rad).
        bbox: ``(4,)`` ``x1 y1 x2 y2`` (px).
        dims: ``(3,)`` ``h w l`` (m).
        location: ``(3,)`` bottom centre, camera coordinates (m).
        rotation_y: rad.
        score: detection score (results files), else None.
        line: 1-based line number in its file (0 when built in memory).
    """

    type: str
    truncated: float
    occluded: int
    alpha: float
    bbox: np.ndarray
    dims: np.ndarray
    location: np.ndarray
    rotation_y: float
    score: float | None = None
    line: int = 0


def _floats(path, lineno: int, names, tokens) -> list[float]:
    out = []
    for name, token in zip(names, tokens):
        try:
            value = float(token)
        except ValueError:
            raise DataFormatError(path, f"line {lineno} {name}", f"not a number: {token!r}") from None
        if not math.isfinite(value):
            raise DataFormatError(path, f"line {lineno} {name}", f"not finite: {token!r}")
        out.append(value)
    return out


def parse_label_line(path, lineno: int, text: str) -> KittiObject | None:
    """One label line (None for a blank line); errors name ``path``, the line and the field."""
    tokens = text.split()
    if not tokens:
        return None
    if len(tokens) not in (15, 16):
        raise DataFormatError(path, f"line {lineno}", f"expected 15 fields ({' '.join(LABEL_FIELDS)}) or 16 "
                                                      f"(with score), got {len(tokens)}")
    v = _floats(path, lineno, LABEL_FIELDS[1:] + ("score",), tokens[1:])
    occluded = v[1]
    if occluded != int(occluded):
        raise DataFormatError(path, f"line {lineno} occluded", f"must be an integer, got {tokens[2]!r}")
    return KittiObject(type=tokens[0], truncated=v[0], occluded=int(occluded), alpha=v[2], bbox=np.array(v[3:7]),
                       dims=np.array(v[7:10]), location=np.array(v[10:13]), rotation_y=v[13],
                       score=v[14] if len(v) == 15 else None, line=lineno)


def read_labels(path) -> list[KittiObject]:
    """All objects of a ``label_2/{id}.txt`` file (blank lines skipped)."""
    path = Path(path)
    objects = []
    with open(path, encoding="utf-8") as fh:
        for lineno, text in enumerate(fh, 1):
            obj = parse_label_line(path, lineno, text)
            if obj is not None:
                objects.append(obj)
    return objects


def _num(x: float, digits: int) -> str:
    text = f"{float(x):.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text


def label_line(obj: KittiObject) -> str:
    """One label line: 2D values with 2 decimals, angles and 3D values with 6 (KITTI writes 2)."""
    parts = [obj.type, _num(obj.truncated, 2), str(int(obj.occluded)), _num(obj.alpha, 6),
             *(_num(v, 2) for v in obj.bbox), *(_num(v, 6) for v in obj.dims), *(_num(v, 6) for v in obj.location),
             _num(obj.rotation_y, 6)]
    if obj.score is not None:
        parts.append(_num(obj.score, 6))
    return " ".join(parts)


def write_labels(path, objects) -> None:
    """Write a label file atomically (an empty file for no objects, as KITTI has)."""
    write_text_atomic(path, "".join(label_line(o) + "\n" for o in objects))


def read_calib(path) -> dict[str, np.ndarray]:
    """``{key: values}`` of a calibration file (``P2`` reshaped to 3x4; others flat). Requires ``P2``."""
    path = Path(path)
    entries: dict[str, np.ndarray] = {}
    with open(path, encoding="utf-8") as fh:
        for lineno, text in enumerate(fh, 1):
            if not text.strip():
                continue
            key, sep, rest = text.partition(":")
            key = key.strip()
            if not sep or not key or " " in key:
                raise DataFormatError(path, f"line {lineno}", f"expected 'KEY: numbers', got {text.strip()[:60]!r}")
            tokens = rest.split()
            entries[key] = np.array(_floats(path, lineno, [key] * len(tokens), tokens))
            if key == "P2":
                if len(tokens) != 12:
                    raise DataFormatError(path, f"line {lineno} P2", f"expected 12 numbers (3x4), got {len(tokens)}")
                entries[key] = entries[key].reshape(3, 4)
                if abs(np.linalg.det(entries[key][:, :3])) < 1e-12:
                    raise DataFormatError(path, f"line {lineno} P2", "its left 3x3 block is singular")
    if "P2" not in entries:
        raise DataFormatError(path, "P2", "missing (the camera of image_2)")
    return entries


def _row(values) -> str:
    return " ".join(f"{float(v):.12e}" for v in np.asarray(values, dtype=np.float64).ravel())


def calib_text(P2) -> str:
    """A KITTI calibration file holding ``P2`` (also as P0, P1, P3), identity ``R0_rect`` and identity
    ``Tr_velo_to_cam`` / ``Tr_imu_to_velo`` (no LiDAR: KITTI readers that require the keys find them)."""
    P2 = np.asarray(P2, dtype=np.float64).reshape(3, 4)
    eye34 = np.hstack([np.eye(3), np.zeros((3, 1))])
    lines = [f"P{i}: {_row(P2)}" for i in range(4)]
    lines += [f"R0_rect: {_row(np.eye(3))}", f"Tr_velo_to_cam: {_row(eye34)}", f"Tr_imu_to_velo: {_row(eye34)}"]
    return "\n".join(lines) + "\n"


def write_calib(path, P2) -> None:
    write_text_atomic(path, calib_text(P2))


def read_denorm(path) -> np.ndarray:
    """``(4,)`` ground plane ``a b c d`` of a Rope3D ``denorm/{id}.txt`` (first non-blank line)."""
    path = Path(path)
    lines = [(i, t) for i, t in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if t.strip()]
    if not lines:
        raise DataFormatError(path, "denorm", "empty file (expected one line 'a b c d')")
    lineno, text = lines[0]
    tokens = text.split()
    if len(tokens) != 4:
        raise DataFormatError(path, f"line {lineno} denorm", f"expected 4 numbers a b c d, got {len(tokens)}")
    plane = np.array(_floats(path, lineno, ("a", "b", "c", "d"), tokens))
    if not np.any(plane[:3]):
        raise DataFormatError(path, f"line {lineno} denorm", "the plane's normal (a, b, c) is zero")
    return plane


def write_denorm(path, plane) -> None:
    write_text_atomic(path, _row(plane) + "\n")

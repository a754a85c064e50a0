"""One training sample in memory: the image, its projection matrix and its objects as arrays.

Every image transform acts on a :class:`Sample` through a 3x3 pixel transform
``A`` (and, for a horizontal flip, the world mirror ``x -> -x``), so that the
projection matrix always stays consistent with the labels:
``project(sample.P, sample.vertex3d) == sample.vertex2d`` before and after.
NumPy only (no torch).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..io.svld3d import TYPES, ObjectLabel

CLASS_INDEX = {name: i for i, name in enumerate(TYPES)}


@dataclass
class Sample:
    """An image with its camera and objects.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB.
        P: ``(3, 4)`` world-to-image matrix of THIS image (after every transform).
        A: ``(3, 3)`` map from the ORIGINAL image's pixels to this image's pixels.
        cls: ``(N,)`` int class indices (Car 0, Truck 1, Bus 2).
        vertex2d: ``(N, 8, 2)`` pixels, official order.
        centroid2d: ``(N, 2)`` pixels: the training centroid (see ``centroid`` of :func:`sample_from_labels`).
        dims: ``(N, 3)`` l, w, h (m).
        perspective: ``(N,)`` +1 right, -1 left.
        vertex3d: ``(N, 8, 3)`` metres, or None (flat lists carry no 3D).
        center3d: ``(N, 3)`` metres (box centres), or None.
        image_id: identifier (file stem).
        visibility: ``(N,)`` the fraction of each object's pixels not hidden (the generator's ``visibility``
            tag, in [0, 1]), or None where a label lacks it (real labels, pseudo-labels).
        ignore2d: ``(M, 4)`` rectangles ``(x0, y0, x1, y1)`` in the ORIGINAL image's pixels where vehicles may stand
            unlabelled (the annotation's ignore regions), or None; mapped through ``A`` when the targets are made,
            so every transform carries them without touching them.
    """

    image: np.ndarray
    P: np.ndarray
    A: np.ndarray
    cls: np.ndarray
    vertex2d: np.ndarray
    centroid2d: np.ndarray
    dims: np.ndarray
    perspective: np.ndarray
    vertex3d: np.ndarray | None
    center3d: np.ndarray | None
    image_id: str = ""
    visibility: np.ndarray | None = None
    ignore2d: np.ndarray | None = None

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def base_point(self) -> np.ndarray:
        """``(N, 2)`` vertex 1 of every object."""
        return self.vertex2d[:, 1]

    def __len__(self) -> int:
        return len(self.cls)

    def select(self, keep: np.ndarray) -> "Sample":
        """The sample with only the objects where ``keep`` (``(N,)`` bool) is True."""
        pick = lambda a: None if a is None else a[keep]
        return replace(self, cls=self.cls[keep], vertex2d=self.vertex2d[keep], centroid2d=self.centroid2d[keep],
                       dims=self.dims[keep], perspective=self.perspective[keep], vertex3d=pick(self.vertex3d),
                       center3d=pick(self.center3d), visibility=pick(self.visibility))


def sample_from_labels(image: np.ndarray, P: np.ndarray, objects: list[ObjectLabel], image_id: str = "",
                       centroid: str = "projected_center", ignore2d: np.ndarray | None = None) -> Sample:
    """Build a :class:`Sample` from official labels.

    Args:
        centroid: ``'projected_center'`` (default): the 2D centroid is
            computed, :func:`~centerloc3d.geometry.projected_center` of the
            label's ``vertex3d`` through ``P``, so that back-projecting it at
            z = h/2 returns the centre exactly (labels without 3D fall back to
            the label's); ``'label'``: the file's ``veh_loc_2d``, the same
            point as written (exact up to the file's rounding for simgen
            labels; whole pixels, within about 1.2 px, for real labels).
        ignore2d: ``(M, 4)`` ignore regions (px of ``image``), or None.
    """
    from ..geometry import projected_center

    if centroid not in ("projected_center", "label"):
        raise ValueError(f"centroid must be 'projected_center' or 'label', got {centroid!r}")
    n = len(objects)
    cls = np.array([CLASS_INDEX[o.type] for o in objects], dtype=np.int64)
    vertex2d = np.array([o.vertex2d for o in objects], dtype=np.float64).reshape(n, 8, 2)
    centroid2d = np.array([o.centroid2d for o in objects], dtype=np.float64).reshape(n, 2)
    dims = np.array([o.dims for o in objects], dtype=np.float64).reshape(n, 3)
    persp = np.array([1.0 if o.perspective == "right" else -1.0 for o in objects]).reshape(n)
    has3d = n > 0 and all(o.vertex3d is not None for o in objects)
    vertex3d = np.array([o.vertex3d for o in objects], dtype=np.float64).reshape(n, 8, 3) if has3d else None
    center3d = vertex3d.mean(axis=1) if has3d else None
    if has3d and centroid == "projected_center":
        centroid2d = projected_center(P, vertex3d)
    return Sample(image=image, P=np.asarray(P, dtype=np.float64), A=np.eye(3), cls=cls, vertex2d=vertex2d,
                  centroid2d=centroid2d, dims=dims, perspective=persp, vertex3d=vertex3d, center3d=center3d,
                  image_id=image_id, visibility=_visibility(objects, image_id),
                  ignore2d=None if ignore2d is None else np.asarray(ignore2d, dtype=np.float64).reshape(-1, 4))


def _visibility(objects: list[ObjectLabel], image_id: str) -> np.ndarray | None:
    """``(N,)`` the objects' ``visibility`` tags, or None unless every object has one."""
    if not objects or any("visibility" not in o.extra for o in objects):
        return None
    values = []
    for i, o in enumerate(objects):
        try:
            v = float(o.extra["visibility"])
        except ValueError:
            v = float("nan")
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{image_id or 'sample'}: object {i}: field 'visibility' must be a number in [0, 1], "
                             f"got {o.extra['visibility']!r}")
        values.append(v)
    return np.array(values, dtype=np.float64)

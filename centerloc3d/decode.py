"""From CenterLoc3D head outputs to 3D boxes in the original image (paper section 3.3, inference).

Peaks of the class heatmaps (3x3 max-pool NMS, one top-K over all classes and
cells, score threshold) give the objects; at each peak the heads give the
sub-cell offset of the 2D centroid, the 8 projected vertices and the
dimensions. The 3D centroid is the back-projection of the 2D centroid onto the
horizontal plane at half the predicted height (paper eq. 6), with the input
image's matrix (equivalently the original matrix and the original pixels).

``placement='base'`` (a model with the optional ``base`` head; not the
paper's): the box stands where the image point centroid + base
back-projects onto the road (z = 0), its centre h / 2 above. Back-projected
at z = h / 2, a height error dh moves a box along the road by about
(dh / 2) y / (H - h / 2) (H the camera height, y the distance: 3-6 dh at
60-120 m for a 10 m mast); on the road plane it does not move it.

``size_scale`` (a camera's size calibration, ``eval.size_scale``; not the
paper's): each class's decoded ``(l, w, h)`` times its factors. With
``size_anchor='bottom'`` (the default) the box is scaled about the centre of
its bottom face (where it stands on the road stays put, its centre rises to
the new h / 2). With ``size_anchor='centroid'`` its 2D centroid stays put
and is back-projected at the calibrated h / 2 instead: eq. 6 with the
calibrated height, so a box calibrated taller stands nearer the camera, by
the same (dh / 2) y / (H - h / 2) as above. See
:mod:`centerloc3d.engine.size_calibration`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from .constants import CLASS_NAMES, OUTPUT_STRIDE, PLACEMENTS, SIZE_ANCHORS
from .geometry import (backproject_points, box_2d, box_vertices, perspective_from_center, project_points,
                       projected_center, scale_boxes)
from .io.svld3d import Annotation, ObjectLabel
from .losses.regression import gather_feature

STRIDE = OUTPUT_STRIDE  # the name this module has always exported


@dataclass
class Detections:
    """The detections of one image (NumPy, float64); pixels of the ORIGINAL image, metres.

    Attributes:
        cls: ``(N,)`` int64 class indices into ``class_names``.
        score: ``(N,)`` heatmap peak values, descending.
        centroid2d: ``(N, 2)`` 2D centroid (px).
        vertex2d: ``(N, 8, 2)`` projected vertices in the official order (px).
        dims: ``(N, 3)`` ``(l, w, h)`` (m).
        center3d: ``(N, 3)`` box centre (m), z = h / 2.
        box3d: ``(N, 7)`` ``(x, y, z_centre, l, w, h, yaw = 0)``.
        class_names: names of the class indices.
    """

    cls: np.ndarray
    score: np.ndarray
    centroid2d: np.ndarray
    vertex2d: np.ndarray
    dims: np.ndarray
    center3d: np.ndarray
    box3d: np.ndarray
    class_names: tuple = field(default=CLASS_NAMES)

    def __len__(self) -> int:
        return len(self.score)

    @property
    def names(self) -> list[str]:
        """Class names of the detections."""
        return [self.class_names[int(c)] for c in self.cls]

    def select(self, keep) -> "Detections":
        """The detections where ``keep`` (``(N,)`` bool mask or integer indices) holds, in that order."""
        keep = np.asarray(keep)
        if keep.dtype == bool and keep.shape != (len(self),):
            raise ValueError(f"select: a mask of shape {keep.shape} for {len(self)} detections")
        return Detections(cls=self.cls[keep], score=self.score[keep], centroid2d=self.centroid2d[keep],
                          vertex2d=self.vertex2d[keep], dims=self.dims[keep], center3d=self.center3d[keep],
                          box3d=self.box3d[keep], class_names=self.class_names)

    def projected_vertices(self, P) -> np.ndarray:
        """``(N, 8, 2)``: the 8 vertices of each decoded 3D box (``center3d``, ``dims``, yaw 0, the official order)
        projected through ``P (3, 4)`` (the original image's pixels). ``vertex2d`` is the vertex head's own
        regression of them (the paper's 2D output), which may stand apart from the box the detection reports."""
        if not len(self):
            return np.zeros((0, 8, 2))
        vertices = box_vertices(self.center3d, self.dims, 0.0, perspective_from_center(self.center3d))
        return project_points(np.asarray(P, dtype=np.float64), vertices.reshape(-1, 3)).reshape(len(self), 8, 2)


def _apply_homography(A: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """``A (B, 3, 3)`` applied to ``points (B, M, 2)`` (homogeneous, then dehomogenised)."""
    hom = torch.cat([points, torch.ones_like(points[..., :1])], -1) @ A.transpose(-1, -2)
    return hom[..., :2] / hom[..., 2:]


@torch.no_grad()
def decode(outputs, P_input, A_to_input, K: int = 100, score_threshold: float = 0.1,
           class_names=CLASS_NAMES, stride: int = STRIDE, min_dim: float = 1e-2,
           drop_above_horizon: bool = True, one_class_per_peak: bool = False,
           placement: str = "centroid", size_scale=None, size_anchor: str = "bottom") -> list[Detections]:
    """Decode a batch of head outputs into per-image detections in original-image pixels.

    Args:
        outputs: ``{heatmap (B, C, h, w) probabilities, offset (B, 2, h, w) cells,
            vertex (B, 16, h, w) normalised by the input size (W_in, H_in) = stride * (w, h),
            size (B, 3, h, w) metres}``; optionally ``pooled (B, C, h, w)``, the 3x3 max-pool of the heatmap
            computed by the runtime (an ONNX export's extra output), used instead of pooling here, and
            ``base (B, 2, h, w)`` cells (the optional head: bottom face's centre minus centroid).
        P_input: ``(B, 3, 4)`` (or ``(3, 4)``) projection matrix of the INPUT image.
        A_to_input: ``(B, 3, 3)`` (or ``(3, 3)``) homogeneous map from original pixels
            to input pixels (letterbox: scale and shift).
        K: at most this many peaks per image (over all classes).
        score_threshold: peaks with a score below it are dropped.
        class_names: names of the heatmap channels.
        stride: output stride (input pixels per output cell).
        min_dim: predicted dimensions are clamped to at least this (m), so that
            every detection is a valid box.
        drop_above_horizon: drop detections whose centroid back-projects behind
            the camera (at or above the horizon of the plane z = h / 2).
        one_class_per_peak: find the peaks on the best class's score of each cell and
            keep that class alone (a vehicle between two classes, e.g. a truck that
            also scores as a bus, gives one detection instead of one per class);
            False: CenterNet's peaks per class channel.
        placement: ``'centroid'`` (the paper's: the 2D centroid back-projected at z = h / 2) or ``'base'``
            (the image point centroid + ``base`` back-projected at z = 0, the centre h / 2 above it; needs the
            ``base`` output). Either way ``centroid2d`` is the projection of the returned centre.
        size_scale: ``(C, 3)`` multipliers of the decoded ``(l, w, h)`` per class (:func:`size_scale_matrix`), applied
            after the placement, or None.
        size_anchor: what ``size_scale`` keeps of each box: ``'bottom'``, its bottom face's centre (x, y kept,
            z = the new h / 2), or ``'centroid'``, its 2D centroid (back-projected again at the new h / 2).

    Returns:
        One :class:`Detections` per image, sorted by descending score.
    """
    if placement not in PLACEMENTS:
        raise ValueError(f"decode: placement must be one of {', '.join(PLACEMENTS)}, got {placement!r}")
    if size_anchor not in SIZE_ANCHORS:
        raise ValueError(f"decode: size_anchor must be one of {', '.join(SIZE_ANCHORS)}, got {size_anchor!r}")
    if placement == "base" and "base" not in outputs:
        raise ValueError("decode: placement 'base' needs a model with the base head (model.base_head: true)")
    heat = outputs["heatmap"]
    b, c, h, w = heat.shape
    if len(class_names) != c:
        raise ValueError(f"decode: {len(class_names)} class names for a heatmap of {c} channels")
    dev = heat.device
    P = torch.as_tensor(P_input, device=dev, dtype=torch.float64)
    A = torch.as_tensor(A_to_input, device=dev, dtype=torch.float64)
    P = P.expand(b, 3, 4) if P.shape == (3, 4) else P
    A = A.expand(b, 3, 3) if A.shape == (3, 3) else A
    if P.shape != (b, 3, 4) or A.shape != (b, 3, 3):
        raise ValueError(f"decode expects P_input (B, 3, 4) and A_to_input (B, 3, 3) with B={b}; "
                         f"got {tuple(P.shape)} and {tuple(A.shape)}")

    # peaks: 3x3 max-pool NMS, then one top-K over classes x cells (or over cells, of the best class)
    if one_class_per_peak:
        best, best_cls = heat.max(dim=1, keepdim=True)                             # (B, 1, h, w)
        # the pool of the best class's map is the best of the per-class pools (both: the max over classes x window)
        pooled = (outputs["pooled"].max(dim=1, keepdim=True).values if "pooled" in outputs
                  else F.max_pool2d(best, kernel_size=3, stride=1, padding=1))
        peaks = best * (pooled == best).to(heat.dtype)
        k = min(int(K), h * w)
        score, cell = peaks.reshape(b, -1).topk(k, dim=1)
        cls = best_cls.reshape(b, -1).gather(1, cell)
    else:
        pooled = outputs["pooled"] if "pooled" in outputs else F.max_pool2d(heat, kernel_size=3, stride=1, padding=1)
        peaks = heat * (pooled == heat).to(heat.dtype)
        k = min(int(K), c * h * w)
        score, index = peaks.reshape(b, -1).topk(k, dim=1)
        cls = index // (h * w)
        cell = index % (h * w)
    ys, xs = (cell // w).to(torch.float64), (cell % w).to(torch.float64)

    offset = gather_feature(outputs["offset"], cell).to(torch.float64)            # (B, k, 2)
    vertex = gather_feature(outputs["vertex"], cell).to(torch.float64)            # (B, k, 16)
    dims = gather_feature(outputs["size"], cell).to(torch.float64).clamp_min(min_dim)
    input_size = torch.tensor([stride * w, stride * h], dtype=torch.float64, device=dev)

    centroid_in = (torch.stack([xs, ys], -1) + offset) * stride                   # (B, k, 2) input px
    vertex_in = vertex.reshape(b, k, 8, 2) * input_size                          # (B, k, 8, 2) input px
    if placement == "base":
        base_in = centroid_in + gather_feature(outputs["base"], cell).to(torch.float64) * stride
        foot, depth = backproject_points(P, base_in, 0.0, return_depth=True)
        center3d = torch.cat([foot[..., :2], dims[..., 2:] / 2.0], -1)
        centroid_in = project_points(P, center3d)
    else:
        center3d, depth = backproject_points(P, centroid_in, dims[..., 2] / 2.0, return_depth=True)
    if size_scale is not None:
        factors = torch.as_tensor(np.asarray(size_scale, dtype=np.float64), device=dev)
        if factors.shape != (c, 3):
            raise ValueError(f"decode: size_scale must be ({c}, 3) factors (one row per class), got {tuple(factors.shape)}")
        center3d, dims, centroid_in, depth = scale_boxes(P, centroid_in, center3d, dims, factors[cls], size_anchor)

    A_inv = torch.linalg.inv(A)
    centroid = _apply_homography(A_inv, centroid_in)
    vertex2d = _apply_homography(A_inv, vertex_in.reshape(b, k * 8, 2)).reshape(b, k, 8, 2)
    box3d = torch.cat([center3d, dims, torch.zeros_like(dims[..., :1])], -1)

    keep = score >= score_threshold
    if drop_above_horizon:
        keep &= depth > 0
    arrays = {"cls": cls, "score": score.to(torch.float64), "centroid2d": centroid, "vertex2d": vertex2d,
              "dims": dims, "center3d": center3d, "box3d": box3d}
    arrays = {name: a.cpu().numpy() for name, a in arrays.items()}
    keep = keep.cpu().numpy()
    names = tuple(class_names)
    return [Detections(**{name: a[i][keep[i]] for name, a in arrays.items()}, class_names=names) for i in range(b)]


def size_scale_matrix(size_scale: dict | None, class_names=CLASS_NAMES) -> np.ndarray | None:
    """``(C, 3)`` factors of :func:`decode` from ``{class name: (l, w, h) factors}`` (the classes left out: 1), or None.

    Raises ValueError for an unknown class name or a factor that is not a finite number > 0.
    """
    if size_scale is None:
        return None
    names = tuple(class_names)
    out = np.ones((len(names), 3))
    for name, factors in size_scale.items():
        if name not in names:
            raise ValueError(f"size_scale: unknown class {name!r} (classes: {', '.join(names)})")
        f = np.asarray(factors, dtype=np.float64)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ValueError(f"size_scale: {name} needs three finite factors > 0 for (l, w, h), got {factors!r}")
        out[names.index(name)] = f
    return out


def detections_to_annotation(det: Detections, image_filename: str, calibfile: str, image_size, P=None) -> Annotation:
    """An SVLD-3D :class:`~centerloc3d.io.svld3d.Annotation` of the detections of one image.

    Write it with :func:`centerloc3d.io.svld3d.write_annotation` to open the
    predictions in LabelImg-3D. Per object: ``bbox2d`` = enclosing rectangle of
    the predicted vertices (not clipped), ``base_point`` = vertex 1,
    ``perspective`` from the sign of the 3D centre's x
    (:func:`~centerloc3d.geometry.perspective_from_center`), ``vertex3d`` =
    :func:`~centerloc3d.geometry.box_vertices` of the 3D centre and dimensions
    (yaw 0), ``veh_loc_2d`` = the projection of that box's centre
    (:func:`~centerloc3d.geometry.projected_center`, as in the official labels),
    extra tag ``score``. The decoded centroid is that point already (the
    centre is its back-projection at z = h / 2), so without ``P`` it is
    written as decoded; with ``P`` it is recomputed through the camera.

    Args:
        det: detections of the image (original pixels).
        image_filename: recorded ``filename`` string.
        calibfile: recorded ``calibfile`` string.
        image_size: ``(width, height)`` or ``(width, height, depth)`` of the original image.
        P: ``(3, 4)`` matrix (or camera) of the original image, or None.
    """
    size = tuple(int(s) for s in image_size)
    if len(size) == 2:
        size = (*size, 3)
    if len(size) != 3:
        raise ValueError(f"image_size must be (width, height) or (width, height, depth), got {image_size!r}")
    objects = []
    if len(det):
        perspective = perspective_from_center(det.center3d)
        vertex3d = box_vertices(det.center3d, det.dims, 0.0, perspective)
        bbox = box_2d(det.vertex2d)
        centre2d = det.centroid2d if P is None else projected_center(P, vertex3d)
        for i in range(len(det)):
            objects.append(ObjectLabel(
                type=det.class_names[int(det.cls[i])], bbox2d=bbox[i], vertex2d=det.vertex2d[i].copy(),
                dims=det.dims[i].copy(), perspective=str(perspective[i]), base_point=det.vertex2d[i, 1].copy(),
                vertex3d=vertex3d[i], centroid2d=centre2d[i].copy(), extra={"score": repr(float(det.score[i]))}))
    return Annotation(filename=image_filename, calibfile=calibfile, size=size, objects=objects)

"""Geometric image transforms as 3x3 pixel maps, applied to images, labels and the projection matrix.

Convention: pixel centres at integer coordinates (OpenCV's, the camera
model's); ``A`` maps a homogeneous pixel of the source to the destination.
``cv2.warpPerspective`` with the same ``A`` moves the image content exactly
as ``A`` moves the labels, and the new projection matrix is ``A P``.
A horizontal flip also mirrors the world (``x -> -x``, the 4x4 ``M``), so
that the flipped camera is a proper camera again: ``P' = A P M``, 3D labels
get ``x -> -x`` and ``perspective`` swaps, while the vertex indices stay (the
base corner is still vertex 1).
"""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from .sample import Sample

WORLD_MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


def apply_homography(A: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(..., 2)`` pixels mapped by ``A (3, 3)``."""
    p = np.asarray(points, dtype=np.float64)
    h = p @ A[:, :2].T + A[:, 2]
    return h[..., :2] / h[..., 2:3]


def letterbox_matrix(src_size, dst_size) -> np.ndarray:
    """Uniform scale that fits ``src_size (w, h)`` into ``dst_size (W, H)``, centred (padding split evenly)."""
    (w, h), (W, H) = src_size, dst_size
    s = min(W / w, H / h)
    tx = (W - s * w) / 2.0
    ty = (H - s * h) / 2.0
    # pixel centres: u' + 0.5 = s (u + 0.5) + t
    return np.array([[s, 0.0, s * 0.5 - 0.5 + tx], [0.0, s, s * 0.5 - 0.5 + ty], [0.0, 0.0, 1.0]])


def resize_matrix(src_size, dst_size) -> np.ndarray:
    """Anisotropic scale from ``src_size (w, h)`` to ``dst_size (W, H)``."""
    (w, h), (W, H) = src_size, dst_size
    sx, sy = W / w, H / h
    return np.array([[sx, 0.0, sx * 0.5 - 0.5], [0.0, sy, sy * 0.5 - 0.5], [0.0, 0.0, 1.0]])


def hflip_matrix(width: int) -> np.ndarray:
    """Horizontal flip of an image ``width`` pixels wide: ``u' = width - 1 - u``."""
    return np.array([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def random_perspective_matrix(size, strength: float, rng: np.random.Generator) -> np.ndarray:
    """A homography moving each image corner by up to ``strength`` x the image size (a change of view)."""
    w, h = size
    src = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float32)
    jitter = rng.uniform(-strength, strength, size=(4, 2)) * np.array([w, h])
    dst = (src + jitter).astype(np.float32)
    return cv2.getPerspectiveTransform(src, dst).astype(np.float64)


def local_scales(A: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N,)`` local linear scale ``sqrt|det J|`` of the pixel map ``A (3, 3)`` at source pixels ``points (N, 2)``
    (J the map's 2x2 Jacobian there; one number for an affine map)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    w = p @ A[2, :2] + A[2, 2]                                             # (N,)
    out = apply_homography(A, p)                                           # (N, 2)
    J = (A[None, :2, :2] - out[:, :, None] * A[None, 2:3, :2]) / w[:, None, None]
    return np.sqrt(np.abs(np.linalg.det(J)))


def _reduce_first(image: np.ndarray, A: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``image`` reduced by ``scale`` with ``INTER_AREA`` and the rest of the map ``A`` (``A`` = rest @ reduction)."""
    h, w = image.shape[:2]
    sw, sh = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
    small = cv2.resize(image, (sw, sh), interpolation=cv2.INTER_AREA)
    return small, A @ np.linalg.inv(resize_matrix((w, h), (sw, sh)))


def warp_image(image: np.ndarray, A: np.ndarray, out_size, border_value=(0, 0, 0)) -> np.ndarray:
    """Resample ``image`` by the pixel map ``A`` into ``out_size (W, H)``.

    A strong reduction is first done with ``INTER_AREA`` (no aliasing); the
    rest of the map is applied by ``warpPerspective``. The composition is
    exact: the content moves by ``A``. A projective map that reduces strongly
    (``data.far_stretch``: a scale that changes across the image) is
    warped at twice the output size (after an ``INTER_AREA`` reduction where
    even its largest scale reduces), then halved with ``INTER_AREA``, so that
    where it reduces most it still averages instead of skipping pixels.
    """
    W, H = (int(v) for v in out_size)

    def warp(img, M, size):
        return cv2.warpPerspective(img, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=border_value)

    if abs(A[2, 0]) < 1e-12 and abs(A[2, 1]) < 1e-12:  # affine: one scale everywhere
        scale = float(np.sqrt(abs(np.linalg.det(A[:2, :2])) / max(A[2, 2] ** 2, 1e-12)))
        if scale < 0.7:
            image, A = _reduce_first(image, A, scale)
        return warp(image, A, (W, H))
    corners = apply_homography(np.linalg.inv(A), np.array([[0, 0], [W - 1, 0], [0, H - 1], [W - 1, H - 1]], float))
    scales = local_scales(A, corners)
    if scales.min() >= 0.7:
        return warp(image, A, (W, H))
    A = resize_matrix((W, H), (2 * W, 2 * H)) @ A  # into an image twice the output size: largest scale 2 x scales.max()
    if 2.0 * scales.max() < 0.7:
        image, A = _reduce_first(image, A, 2.0 * float(scales.max()))
    return cv2.resize(warp(image, A, (2 * W, 2 * H)), (W, H), interpolation=cv2.INTER_AREA)


def warp_sample(sample: Sample, A: np.ndarray, out_size, border_value=(0, 0, 0), mirror: bool = False) -> Sample:
    """Apply the pixel map ``A`` to a sample: image (resampled to ``out_size (W, H)``), labels and ``P``.

    With ``mirror`` (a horizontal flip) the world is mirrored too, see the module doc.
    """
    image = warp_image(sample.image, A, out_size, border_value)
    P = A @ sample.P
    vertex3d, center3d, persp = sample.vertex3d, sample.center3d, sample.perspective
    if mirror:
        P = P @ WORLD_MIRROR
        if vertex3d is not None:
            vertex3d = vertex3d * np.array([-1.0, 1.0, 1.0])
            center3d = center3d * np.array([-1.0, 1.0, 1.0])
        persp = -persp
    return replace(sample, image=image, P=P, A=A @ sample.A, vertex2d=apply_homography(A, sample.vertex2d),
                   centroid2d=apply_homography(A, sample.centroid2d), perspective=persp,
                   vertex3d=vertex3d, center3d=center3d)


def crop_box(size, crop) -> tuple[float, float, float, float]:
    """The pixel box ``(x0, y0, x1, y1)`` (edges, px) of ``crop = (left, top, right, bottom)``, fractions of
    ``size (w, h)`` (``(0, 0, 1, 1)`` is the whole image)."""
    left, top, right, bottom = (float(v) for v in crop)
    if not (0.0 <= left < right <= 1.0 and 0.0 <= top < bottom <= 1.0):
        raise ValueError(f"crop must be (left, top, right, bottom) with 0 <= left < right <= 1 and "
                         f"0 <= top < bottom <= 1 (fractions of the image), got {tuple(crop)}")
    w, h = size
    return left * w, top * h, right * w, bottom * h


def far_stretch_matrix(input_size, top: float, center: float) -> np.ndarray:
    """A projective stretch of an image of ``input_size (W, H)`` onto itself that gives its far (top) rows more pixels.

    In edge coordinates (x, y) in [0, W] x [0, H], with ``D(y) = (1 + (top - 1) y / H) / top``:
    ``x' = (x - c) / D(y) + c`` (``c = center * W``) and ``y' = y / D(y)``. The bottom row keeps its place and
    width (D = 1) and is compressed vertically ``top`` times; the top row is magnified ``top`` times in both
    directions about the column ``c`` (what lies beyond the frame's edges there is cut); lines stay lines. On a
    roadside view whose road runs up to its horizon the far vehicles get ``top / (1 + (top - 1) t)^2`` times
    the rows (t = y / H: 1.3x at t = 0.16 for ``top`` 1.5) and the near ones fewer. ``top = 1`` is the identity.

    Returns:
        ``(3, 3)`` pixel map (pixel centres at integers, like every map here).
    """
    W, H = (float(v) for v in input_size)
    a, c = float(top) - 1.0, float(center) * W
    edges = np.array([[1.0, c * a / (top * H), c / top - c], [0.0, 1.0, 0.0], [0.0, a / (top * H), 1.0 / top]])
    to_edges = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    return np.linalg.inv(to_edges) @ edges @ to_edges


def input_matrix(size, input_size, mode: str = "letterbox", crop=None, far_stretch=None) -> np.ndarray:
    """The pixel map ``(3, 3)`` from an image of ``size (w, h)`` to the network input ``input_size (W, H)``.

    ``crop`` (fractions ``(left, top, right, bottom)``, see :func:`crop_box`) first keeps only that part of
    the image (e.g. the rows above the region's far end, which hold no vehicle, are cut); ``mode`` then
    fits it in by ``letterbox`` (official; uniform scale, padding) or ``resize`` (anisotropic scale);
    ``far_stretch`` ``(top, center)`` (``data.far_stretch``, or None) then applies :func:`far_stretch_matrix`.
    """
    if mode not in ("letterbox", "resize"):
        raise ValueError(f"resize mode must be 'letterbox' or 'resize', got {mode!r}")
    x0, y0, x1, y1 = crop_box(size, crop if crop is not None else (0.0, 0.0, 1.0, 1.0))
    shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])  # a shift moves edges and centres alike
    fit = letterbox_matrix if mode == "letterbox" else resize_matrix
    A = fit((x1 - x0, y1 - y0), input_size) @ shift
    if far_stretch is not None:
        top, center = (float(v) for v in far_stretch)
        if not (1.0 <= top <= 4.0 and 0.0 <= center <= 1.0):
            raise ValueError(f"far_stretch must be (top, center) with 1 <= top <= 4 and 0 <= center <= 1, "
                             f"got {tuple(far_stretch)}")
        A = far_stretch_matrix(input_size, top, center) @ A
    return A


def to_input_size(sample: Sample, input_size, mode: str = "letterbox", crop=None, far_stretch=None) -> Sample:
    """Bring a sample to the network's input size by ``letterbox`` (official; grey padding) or ``resize``,
    after an optional ``crop`` (fractions ``(left, top, right, bottom)`` of the image) and before an optional
    ``far_stretch`` (see :func:`input_matrix`)."""
    A = input_matrix(sample.size, input_size, mode, crop, far_stretch)
    return warp_sample(sample, A, input_size, border_value=(128, 128, 128) if mode == "letterbox" else (0, 0, 0))

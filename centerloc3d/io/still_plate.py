"""A background plate from a few still frames of one fixed camera: registration, exposure match, per-pixel consensus.

With a video, a temporal median over many frames removes the traffic
(:func:`centerloc3d.io.video.temporal_median`). With only a handful of stills
(scene A: three real frames and BrnoCompSpeed's snapshot) a plain median of 4
values averages the two middle ones, so a vehicle present in two frames at a
pixel still bleeds into the plate. Here instead, per pixel, the largest set of
frames that agree with each other (every channel within ``tolerance`` grey
levels of one member) is taken as the background and the plate is the median
of that set: a vehicle seen in one or two of four frames is dropped as long as
the other frames agree on the road. Static things (parked vehicles, signs,
trees) agree in every frame and are kept as they are.

Before the vote, every frame is registered to the reference frame (a
sub-pixel translation found by phase correlation: the stills of one camera
differ by up to about a pixel) and its exposure matched to it (one gain per
channel fitted where the frames agree). Pure NumPy + OpenCV (imported on use).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import DataFormatError


@dataclass(frozen=True)
class StillPlate:
    """The plate of :func:`consensus_plate` and what it was built from.

    Attributes:
        plate: ``(H, W, 3)`` uint8, the channel order of the input frames.
        support: ``(H, W)`` uint8, how many frames agree with the plate at each pixel
            (within the tolerance). 1 = no two frames agreed: the plate there is
            the median of all frames.
        deviation: ``(H, W)`` float32 grey levels: the largest per-channel
            difference between the plate and a frame of its agreeing set.
        shifts: ``(N, 2)`` float64 px, the translation ``(dx, dy)`` that was
            undone in each frame (0 for the reference).
        gains: ``(N, 3)`` float64, the per-channel gain applied to each frame.
    """

    plate: np.ndarray
    support: np.ndarray
    deviation: np.ndarray
    shifts: np.ndarray
    gains: np.ndarray


def _cv2():
    import cv2

    return cv2


def register_translation(reference: np.ndarray, image: np.ndarray) -> tuple[float, float]:
    """Sub-pixel translation ``(dx, dy)`` px of ``image`` against ``reference`` (both ``(H, W[, 3])``), phase correlation.

    Shifting ``image`` by ``(-dx, -dy)`` aligns it with ``reference``.
    """
    cv2 = _cv2()

    def grey(a):
        a = np.asarray(a)
        return (cv2.cvtColor(a, cv2.COLOR_BGR2GRAY) if a.ndim == 3 else a).astype(np.float32)

    a, b = grey(reference), grey(image)
    if a.shape != b.shape:
        raise ValueError(f"register_translation: images of shapes {a.shape} and {b.shape}")
    window = cv2.createHanningWindow((a.shape[1], a.shape[0]), cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(a, b, window)
    return float(dx), float(dy)


def _shift(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``image`` moved by ``(dx, dy)`` px (bilinear, borders replicated), float32."""
    cv2 = _cv2()
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(image.astype(np.float32), m, (image.shape[1], image.shape[0]),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def masked_median(values: np.ndarray, members: np.ndarray) -> np.ndarray:
    """Median over axis 0 of ``values (N, ..., C)`` among ``members (N, ...)`` bool -> ``(..., C)``; NaN where none.

    An even count averages the two middle values (as :func:`numpy.median`).
    """
    v = np.sort(np.where(members[..., None], values, np.inf), axis=0)
    m = members.sum(axis=0)[None, ..., None]
    lo = np.take_along_axis(v, np.maximum(m - 1, 0) // 2, axis=0)[0]
    hi = np.take_along_axis(v, np.maximum(m, 1) // 2 - (m == 0), axis=0)[0]
    with np.errstate(invalid="ignore"):
        return np.where(m[0] > 0, 0.5 * (lo + hi), np.nan).astype(values.dtype)


def _vote(stack: np.ndarray, tolerance: float, avail: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel consensus over ``stack (N, h, W, 3)`` float32 where ``avail (N, h, W)`` bool.

    Returns ``(plate (h, W, 3), support (h, W) uint8, deviation (h, W))``; a pixel where no frame
    is available gets NaN and support 0, one where no two available frames agree the median of
    the available frames and support 1.
    """
    dist = np.abs(stack[:, None] - stack[None]).max(axis=-1)  # (N, N, h, W): largest channel difference
    agree = (dist <= tolerance) & avail[:, None] & avail[None]
    support = agree.sum(axis=1)  # (N, h, W) available frames within tolerance of frame k (itself included)
    spread = np.where(agree, dist, 0.0).sum(axis=1)
    score = support * 1e6 - spread  # the largest agreeing set; between sets of one size, the tightest
    best = np.argmax(score, axis=0)  # (h, W)
    members = np.take_along_axis(agree, best[None, None], axis=0)[0]  # (N, h, W)
    size = members.sum(axis=0)
    alone = size < 2  # no two frames agree: the median of the available ones
    members[:, alone] = avail[:, alone]
    plate = masked_median(stack, members)
    dev = np.where(members, np.abs(stack - plate[None]).max(axis=-1), 0.0).max(axis=0)
    support = np.where(alone, np.minimum(avail.sum(axis=0), 1), size).astype(np.uint8)
    return plate, support, np.nan_to_num(dev).astype(np.float32)


def _vote_all(work: np.ndarray, tolerance: float, avail: np.ndarray, rows_per_chunk: int):
    """:func:`_vote` over the whole image in row chunks (bounded memory)."""
    n, h, w = work.shape[:3]
    plate = np.empty((h, w, 3), np.float32)
    support = np.empty((h, w), np.uint8)
    deviation = np.empty((h, w), np.float32)
    step = max(1, int(rows_per_chunk))
    for r in range(0, h, step):
        plate[r:r + step], support[r:r + step], deviation[r:r + step] = _vote(work[:, r:r + step], tolerance,
                                                                            avail[:, r:r + step])
    return plate, support, deviation


def vehicle_blobs(frame: np.ndarray, plate: np.ndarray, tolerance: float, close_px: int = 15,
                  grow_px: int = 3) -> np.ndarray:
    """``(H, W)`` bool: where ``frame`` shows something the plate does not (a moving vehicle), as filled blobs.

    The pixels differing from ``plate`` by more than ``tolerance`` (any channel), closed
    (``close_px`` ellipse), holes filled and grown by ``grow_px``: a car whose glass or roof
    happens to match the road is covered whole, not only its differing pixels.
    """
    cv2 = _cv2()
    diff = (np.abs(frame.astype(np.float32) - plate.astype(np.float32)).max(axis=-1) > tolerance).astype(np.uint8)
    diff = cv2.morphologyEx(diff, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))  # JPEG specks and edges are not vehicles
    blobs = cv2.morphologyEx(diff, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px)))
    contours, _ = cv2.findContours(blobs, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(blobs)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    if grow_px > 0:
        filled = cv2.dilate(filled, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow_px + 1, 2 * grow_px + 1)))
    return filled.astype(bool)


def consensus_plate(frames, reference: int = 0, tolerance: float = 24.0, register: bool = True,
                    match_exposure: bool = True, rows_per_chunk: int = 90) -> StillPlate:
    """Background plate of ``frames`` ``(N, H, W, 3)`` uint8 (N >= 2) by per-pixel consensus.

    Args:
        frames: stills of one fixed camera, one channel order (e.g. OpenCV's BGR).
        reference: index of the frame the others are registered and exposure-matched to
            (the frame the calibration belongs to).
        tolerance: grey levels (per channel, after the exposure match) within which two
            frames agree at a pixel; JPEG noise between stills is a few levels, a vehicle
            against the road tens.
        register: undo the sub-pixel translation of each frame against the reference.
        match_exposure: scale each frame's channels to the reference where the frames agree.
        rows_per_chunk: rows voted at once (memory: about ``N * N * rows * W * 4`` bytes).

    Returns:
        A :class:`StillPlate`.
    """
    stack = np.asarray(frames)
    if stack.ndim != 4 or stack.shape[-1] != 3 or stack.shape[0] < 2 or stack.dtype != np.uint8:
        raise ValueError(f"frames must be (N, H, W, 3) uint8 with N >= 2, got {stack.shape} {stack.dtype}")
    n = stack.shape[0]
    if not 0 <= reference < n:
        raise ValueError(f"reference {reference} is not a frame index (0..{n - 1})")
    if tolerance <= 0:
        raise ValueError(f"tolerance must be > 0 grey levels, got {tolerance}")
    shifts = np.zeros((n, 2))
    work = np.empty(stack.shape, np.float32)
    for k in range(n):
        if register and k != reference:
            shifts[k] = register_translation(stack[reference], stack[k])
            work[k] = _shift(stack[k], -shifts[k, 0], -shifts[k, 1])
        else:
            work[k] = stack[k]
    gains = np.ones((n, 3))
    if match_exposure:
        med = np.median(work[:, ::4, ::4], axis=0)  # a subsample is plenty for 3 gains a frame
        for k in range(n):
            sub = work[k, ::4, ::4]
            calm = (np.abs(sub - med).max(axis=-1) <= tolerance) & (med.min(axis=-1) > 20) & (med.max(axis=-1) < 235)
            ref = work[reference, ::4, ::4]
            calm &= np.abs(ref - med).max(axis=-1) <= tolerance
            if calm.sum() < 1000:
                continue
            gains[k] = [np.median(ref[..., c][calm] / np.maximum(sub[..., c][calm], 1.0)) for c in range(3)]
        work *= gains[:, None, None, :].astype(np.float32)
    everywhere = np.ones(work.shape[:3], bool)
    first, s1, d1 = _vote_all(work, tolerance, everywhere, rows_per_chunk)
    _resolve_without_majority(work, everywhere, first, s1, d1, tolerance)
    # second vote: each frame leaves out its vehicles (filled blobs against the first plate), so that glass or
    # roof pixels of a car that match the road do not outvote the frames that show the road there
    avail = np.stack([~vehicle_blobs(work[k], first, tolerance) for k in range(n)])
    plate, support, deviation = _vote_all(work, tolerance, avail, rows_per_chunk)
    empty = support == 0  # a vehicle at this pixel in every frame: the first vote stands
    plate[empty] = first[empty]
    _resolve_without_majority(work, avail, plate, support, deviation, tolerance)
    out = np.clip(np.rint(plate), 0, 255).astype(np.uint8)
    return StillPlate(out, support, deviation, shifts, gains)


def _resolve_without_majority(work: np.ndarray, avail: np.ndarray, plate: np.ndarray, support: np.ndarray, deviation: np.ndarray,
                              tolerance: float, sigma: float = 12.0) -> None:
    """Revote, in place, the pixels where no strict majority of the available frames (``avail (N, H, W)``) agreed.

    There the largest agreeing set can be vehicles (two frames with a car of
    one colour at that pixel, the road seen in one frame only). The spatial
    prior decides: the plate of the confidently voted pixels around (majority
    support), smoothed (Gaussian, ``sigma`` px, normalised over those pixels);
    the frame closest to it and the frames agreeing with that frame make the
    plate there. Road around a car is road, so a car seen in two of four
    frames loses against the road seen in one.
    """
    cv2 = _cv2()
    count = avail.sum(axis=0)
    weak = (count >= 2) & (support <= count // 2)
    if not weak.any():
        return
    weight = (~weak & (count > 0)).astype(np.float32)
    prior = np.empty_like(plate)
    norm = cv2.GaussianBlur(weight, (0, 0), sigma)
    for c in range(3):
        prior[..., c] = cv2.GaussianBlur(plate[..., c] * weight, (0, 0), sigma) / np.maximum(norm, 1e-6)
    rows, cols = np.nonzero(weak & (norm > 1e-3))
    if len(rows) == 0:
        return
    values, ok = work[:, rows, cols], avail[:, rows, cols]  # (N, M, 3), (N, M)
    gap = np.where(ok, np.abs(values - prior[rows, cols][None]).max(axis=-1), np.inf)
    nearest = np.argmin(gap, axis=0)  # (M,)
    chosen = values[nearest, np.arange(len(rows))]  # (M, 3)
    members = ok & (np.abs(values - chosen[None]).max(axis=-1) <= tolerance)  # (N, M)
    new = masked_median(values, members)
    plate[rows, cols] = new
    support[rows, cols] = members.sum(axis=0)
    deviation[rows, cols] = np.where(members, np.abs(values - new[None]).max(axis=-1), 0.0).max(axis=0)


def read_stills(paths, progress=None) -> np.ndarray:
    """``(N, H, W, 3)`` uint8 BGR stack of the images at ``paths`` (one size); errors name the file.

    ``progress``: optional callable ``(index, path)`` called before each file is read.
    """
    cv2 = _cv2()
    images, size = [], None
    for i, p in enumerate(paths):
        p = Path(p)
        if progress is not None:
            progress(i, p)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: image not found")
        im = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if im is None:
            raise DataFormatError(p, "image", "not a readable image")
        if size is not None and im.shape != size[1]:
            raise DataFormatError(p, "size", f"image is {im.shape[1]}x{im.shape[0]}, {size[0]} is "
                                  f"{size[1][1]}x{size[1][0]}: the stills must come from one camera")
        size = size or (p, im.shape)
        images.append(im)
    if len(images) < 2:
        raise ValueError(f"a plate needs at least 2 stills, got {len(images)}")
    return np.stack(images)

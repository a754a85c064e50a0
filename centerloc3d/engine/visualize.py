"""Pictures for TensorBoard and reports: predicted vs true boxes on the network's input image."""
from __future__ import annotations

import numpy as np

from ..data.dataset import MEAN, STD
from ..viz import draw_box3d

TRUTH_COLOR = (40, 220, 40)
PREDICTION_COLOR = (255, 60, 60)


def denormalize(image) -> np.ndarray:
    """``(3, H, W)`` normalised tensor -> ``(H, W, 3)`` uint8 RGB."""
    x = image.detach().cpu().numpy().transpose(1, 2, 0) * STD + MEAN
    return np.clip(x * 255.0, 0, 255).astype(np.uint8)


def draw_prediction_vs_truth(image, targets: dict, index: int, detections, input_size) -> np.ndarray:
    """Truth (green) and predictions (red) of batch item ``index``; detections in input pixels."""
    out = np.ascontiguousarray(denormalize(image))
    mask = targets["mask"][index].numpy() > 0
    verts = targets["vertex"][index].numpy()[mask].reshape(-1, 8, 2) * np.asarray(input_size, dtype=np.float64)
    for v in verts:
        draw_box3d(out, v, TRUTH_COLOR, 1)
    for v, score in zip(detections.vertex2d, detections.score):
        draw_box3d(out, v, PREDICTION_COLOR, 1, text=f"{score:.2f}")
    return out

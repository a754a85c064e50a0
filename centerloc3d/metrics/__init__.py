"""Evaluation metrics of CenterLoc3D (paper section 5.2; pure NumPy, no torch).

- :mod:`.iou`: exact yawed 3D IoU, bird's-eye-view IoU, 2D rectangle IoU;
- :mod:`.ap`: VOC matching, precision/recall and 11-point / all-point AP;
- :mod:`.localization`: P_loc / E_loc and P_dim / E_dim of matched pairs;
- :mod:`.operating_point`: what a model finds at one score threshold, by distance;
- :mod:`.report`: the whole evaluation of a dataset and its report files.
"""
from .ap import average_precision, evaluate_ap, match_detections
from .iou import bev_intersection, iou2d, iou3d, iou_bev
from .localization import (
    dimension_abs_errors,
    dimension_error,
    dimension_precision,
    localization_abs_errors,
    localization_error,
    localization_precision,
)
from .report import evaluate, write_report

__all__ = [
    "iou3d", "iou_bev", "iou2d", "bev_intersection",
    "average_precision", "match_detections", "evaluate_ap",
    "localization_precision", "localization_error", "localization_abs_errors",
    "dimension_precision", "dimension_error", "dimension_abs_errors",
    "evaluate", "write_report",
]

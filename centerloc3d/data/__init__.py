"""Datasets, training targets and augmentations (the geometric parts are NumPy; the Dataset is torch)."""
from .augment import AugmentConfig, augment, color_jitter, hflip
from .sample import CLASS_INDEX, Sample, sample_from_labels
from .targets import STRIDE, draw_gaussian, encode_targets, gaussian_radius
from .transforms import (
    apply_homography,
    hflip_matrix,
    letterbox_matrix,
    random_perspective_matrix,
    resize_matrix,
    to_input_size,
    warp_sample,
)

__all__ = ["AugmentConfig", "augment", "color_jitter", "hflip", "CLASS_INDEX", "Sample", "sample_from_labels",
           "STRIDE", "draw_gaussian", "encode_targets", "gaussian_radius", "apply_homography", "hflip_matrix",
           "letterbox_matrix", "random_perspective_matrix", "resize_matrix", "to_input_size", "warp_sample"]

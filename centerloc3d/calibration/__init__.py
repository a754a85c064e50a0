"""Camera calibration: VWL from one vanishing point, refinement with road marks."""
from .marks import as_marks, mark_errors, mark_lengths, refine_with_marks
from .vwl import calibrate_vwl, intersect_lines, line_through, vwl_focal_roots

__all__ = ["calibrate_vwl", "refine_with_marks", "mark_errors", "mark_lengths", "as_marks",
           "vwl_focal_roots", "line_through", "intersect_lines"]

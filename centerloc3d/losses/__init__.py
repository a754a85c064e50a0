"""CenterLoc3D losses (paper section 3.3): focal heatmap loss, masked L1, reprojection, CIoU, and the criterion.

Every function is vectorised over objects and documents its shapes; the
criterion :class:`CenterLoc3DLoss` combines them with the paper's weights.
"""
from .ciou import ciou_loss, vertices_to_rect
from .criterion import LOSS_NAMES, PAPER_WEIGHTS, CenterLoc3DLoss
from .focal import focal_loss
from .regression import gather_feature, masked_l1
from .reprojection import reprojection_loss

__all__ = ["focal_loss", "gather_feature", "masked_l1", "ciou_loss", "vertices_to_rect", "reprojection_loss",
           "CenterLoc3DLoss", "PAPER_WEIGHTS", "LOSS_NAMES"]

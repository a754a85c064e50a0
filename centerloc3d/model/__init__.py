"""The CenterLoc3D network (paper §3.3, docs/architecture.md "The network").

    from centerloc3d.model import CenterLoc3D
    model = CenterLoc3D(backbone="resnet50")              # or CenterLoc3D.from_config(cfg["model"])
    out = model(images)                                   # images (B, 3, H, W), H, W % 32 == 0
    out["heatmap"]  (B, 3, H/4, W/4) in [1e-4, 1 - 1e-4]
    out["offset"]   (B, 2, H/4, W/4)
    out["vertex"]   (B, 16, H/4, W/4)
    out["size"]     (B, 3, H/4, W/4)   metres

Files: backbone (ResNet, torchvision names), weights (load a local torchvision
state_dict), freeze (backbone freezing), neck (RetinaNet FPN P3-P7), fusion
(stride-4 weighted fusion), heads (SE heatmap + regressions), network,
complexity (parameter / MAC counts).
"""
from .complexity import count_macs, count_macs_by_part, count_parameters
from .freeze import freeze_backbone
from .network import CenterLoc3D
from .weights import LoadReport, load_backbone_weights

__all__ = ["CenterLoc3D", "load_backbone_weights", "LoadReport", "freeze_backbone", "count_parameters", "count_macs",
           "count_macs_by_part"]

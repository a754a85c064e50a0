"""Constants shared by the whole project, defined once (pure Python: no numpy, no torch).

- :data:`CLASS_NAMES`: the vehicle types, in class-index order. The index is
  the official one (``DATA2021_*.txt`` lists: 0 Car, 1 Truck, 2 Bus), the
  heatmap channel of the network and the ``type`` tag of the SVLD-3D XML.
- :data:`OUTPUT_STRIDE`: input pixels per cell of the network's output maps
  (a 512 x 512 input gives 128 x 128 maps).
- :data:`VEHICLE_STYLES`: the mesh styles of :mod:`vehicle_meshes` a scene's
  ``traffic.style`` may name.
- :data:`PLACEMENTS`: where a decoded box stands (``eval.placement``, ``--placement``): ``centroid`` (the
  paper's) or ``base`` (the optional base head's point on the road; :mod:`centerloc3d.decode`).
- :data:`SIZE_ANCHORS`: what a size calibration keeps of a decoded box (``eval.size_anchor``,
  ``--size-anchor``): ``bottom`` (its bottom face's centre; the default) or ``centroid`` (its 2D centroid,
  re-placed at the calibrated height; :mod:`centerloc3d.decode`).
- :data:`DRAWN_BOXES`: what the annotated pictures of ``predict`` draw of each detection (``--draw``): ``box``
  (its 3D box projected through the frame's camera: the box its position and size describe; the default),
  ``vertices`` (the vertex head's eight regressed points, the paper's 2D output and the XML's ``vertex2d``)
  or ``both`` (the vertices thin and white under the box).
- :data:`TYPE_COLORS`: the drawing colour of each vehicle type (RGB, 0-255),
  :data:`OTHER_TYPE_COLOR` for any other type: the boxes drawn over images
  (:mod:`centerloc3d.viz`) and the report and top-view plots
  (:mod:`centerloc3d.metrics.plots`).

See ``docs/architecture.md`` for where each is used.
"""
from __future__ import annotations

CLASS_NAMES: tuple[str, ...] = ("Car", "Truck", "Bus")
OUTPUT_STRIDE: int = 4
VEHICLE_STYLES: tuple[str, ...] = ("box", "shaped", "detailed")
PLACEMENTS: tuple[str, ...] = ("centroid", "base")
SIZE_ANCHORS: tuple[str, ...] = ("bottom", "centroid")
DRAWN_BOXES: tuple[str, ...] = ("box", "vertices", "both")
TYPE_COLORS: dict[str, tuple[int, int, int]] = {"Car": (0, 200, 255), "Truck": (255, 120, 0), "Bus": (60, 220, 60)}
OTHER_TYPE_COLOR: tuple[int, int, int] = (255, 255, 0)

__all__ = ["CLASS_NAMES", "OUTPUT_STRIDE", "VEHICLE_STYLES", "PLACEMENTS", "SIZE_ANCHORS", "DRAWN_BOXES",
           "TYPE_COLORS", "OTHER_TYPE_COLOR"]

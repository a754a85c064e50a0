"""``centerloc3d annotate``: a local web tool to label frames of an SVLD-3D folder in 3D (the web LabelImg-3D)."""
from .server import create_app, make_server
from .store import AnnotateError, Store, box_world_vertices, label_from_box

__all__ = ["create_app", "make_server", "Store", "AnnotateError", "label_from_box", "box_world_vertices"]

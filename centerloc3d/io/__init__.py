"""Readers and writers of the official formats (no torch, no pyrender here)."""
from .files import DataFormatError, atomic_path, resolve_in_root, write_bytes_atomic, write_text_atomic
from .svld3d import (
    TYPES,
    Annotation,
    DatasetLayout,
    ObjectLabel,
    read_annotation,
    read_calibration,
    read_flat_list,
    write_annotation,
    write_calibration,
)

__all__ = ["DataFormatError", "atomic_path", "resolve_in_root", "write_bytes_atomic", "write_text_atomic",
           "TYPES", "Annotation", "DatasetLayout", "ObjectLabel", "read_annotation", "read_calibration",
           "read_flat_list", "write_annotation", "write_calibration"]

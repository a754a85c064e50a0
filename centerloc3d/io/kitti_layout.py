"""Where the files of a KITTI or Rope3D frame are.

Accepted layouts (``SRC`` given on the command line)::

    KITTI:   SRC/training/{label_2,calib,image_2}/{id}.{txt,txt,png}
    Rope3D:  SRC/training/{label_2,calib,denorm}/{id}.txt  and  SRC/training-image_2/{id}.jpg

``validation/`` and ``testing/`` beside ``training/`` are read too (splits
val and test), and ``SRC`` may be one such folder itself (``SRC/label_2``:
split train; the dataset root is then its parent, where Rope3D keeps the
images). An image may be ``.png``, ``.jpg`` or ``.jpeg`` in either place.
Every file found lies inside the dataset root (symbolic links included).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .files import DataFormatError

SPLIT_FOLDERS = (("training", "train"), ("validation", "val"), ("testing", "test"))
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class KittiFrame:
    """The files of one frame; ``denorm`` and ``image`` are None where absent."""

    split: str
    frame_id: str
    label: Path
    calib: Path
    denorm: Path | None
    image: Path | None


def _inside(path: Path, root: Path, what: str) -> Path:
    resolved = path.resolve()
    if resolved != root and root not in resolved.parents:
        raise DataFormatError(path, what, f"resolves outside the source root {root}")
    return path


def _first(candidates, root: Path, what: str) -> Path | None:
    for c in candidates:
        if c.is_file():
            return _inside(c, root, what)
    return None


def split_folders(src) -> list[tuple[Path, str]]:
    """``(folder, split)`` pairs of ``src`` holding a ``label_2`` folder."""
    src = Path(src)
    if (src / "label_2").is_dir():
        return [(src, "train")]
    found = [(src / name, split) for name, split in SPLIT_FOLDERS if (src / name / "label_2").is_dir()]
    if not found:
        raise FileNotFoundError(f"{src}: no label_2 folder (expected {src}/training/label_2 or {src}/label_2)")
    return found


def find_frames(src) -> list[KittiFrame]:
    """Every labelled frame under ``src``, split by split, sorted by id.

    Raises:
        FileNotFoundError: no ``label_2`` folder.
        DataFormatError: a frame without its calibration file, or a file outside the dataset root.
    """
    root = Path(src).resolve()
    if (root / "label_2").is_dir():
        root = root.parent  # a split folder given directly: Rope3D's images are beside it
    frames = []
    for folder, split in split_folders(src):
        image_dirs = [folder / "image_2", folder.parent / f"{folder.name}-image_2"]
        for label in sorted((folder / "label_2").glob("*.txt")):
            _inside(label, root, "label")
            fid = label.stem
            calib = _first([folder / "calib" / f"{fid}.txt"], root, "calib")
            if calib is None:
                raise DataFormatError(label, "calib", f"no calibration file {folder / 'calib' / (fid + '.txt')}")
            denorm = _first([folder / "denorm" / f"{fid}.txt"], root, "denorm")
            image = _first([d / f"{fid}{s}" for d in image_dirs for s in IMAGE_SUFFIXES], root, "image")
            frames.append(KittiFrame(split, fid, label, calib, denorm, image))
    return frames

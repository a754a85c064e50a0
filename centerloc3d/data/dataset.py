"""A torch Dataset over SVLD-3D roots (synthetic and real), read from the official XML or flat lists.

Each item is ``(image (3, H, W) float tensor, targets dict, meta dict)``:
the image normalised with CenterNet's mean/std, the targets of
:mod:`centerloc3d.data.targets` as tensors plus ``P (3, 4)`` (the projection
matrix of the INPUT image, after every transform) and ``A (3, 3)`` (original
pixels -> input pixels), and meta (image id, source, original size).

Bad files are found when the index is built (annotations parsed, images and
calibrations looked up) and at load time (images that cannot be decoded,
JPEGs cut short, a size other than the annotation's); they are skipped and
reported once through :mod:`logging` and :attr:`~SVLD3DDataset.skipped`; an
epoch never stops for them. An item whose image fails at load time is
replaced by the next readable image (training keeps its batch sizes); the
failed images are listed in :attr:`~SVLD3DDataset.unreadable` and in the
item's ``meta["skipped"]``, from which :meth:`~SVLD3DDataset.note_skipped`
brings what DataLoader worker processes found back into the main process's
dataset (workers do not log: the main process logs each file once).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, get_worker_info

from ..io.files import DataFormatError, require_complete_jpeg, resolve_in_root
from ..io.svld3d import CALIB, IMAGES, DatasetLayout, read_annotation, read_calibration, read_flat_list
from .augment import AugmentConfig, augment, zoom_window
from .sample import Sample, sample_from_labels
from .targets import encode_targets
from .transforms import crop_box, to_input_size

log = logging.getLogger(__name__)

# CenterNet's normalisation (applied to RGB channels in this order)
MEAN = np.array([0.40789654, 0.44719302, 0.47026115], dtype=np.float32)
STD = np.array([0.28863828, 0.27408164, 0.27809835], dtype=np.float32)


@dataclass(frozen=True)
class Source:
    """One dataset root: a split of its ImageSets (or every annotation), or an official flat list.

    Attributes:
        root: dataset root (JPEGImages, Annotations, Calib, ImageSets/Main).
        split: split name (``train``, ``val``, ...) or None for every annotation.
        flat_list: path of an official ``DATA2021_*.txt`` list (then ``split`` is ignored).
        weight: sampling weight of this source when mixing (see :func:`centerloc3d.engine.train.epoch_order`).
    """

    root: str
    split: str | None = None
    flat_list: str | None = None
    weight: float = 1.0


@dataclass(frozen=True)
class _Entry:
    source: int
    image: Path
    calib: Path
    image_size: tuple[int, int]
    objects: tuple
    image_id: str
    ignore: np.ndarray | None = None  # (M, 4) the annotation's ignore regions (original px), or None


def _index_source(k: int, src: Source, report) -> list[_Entry]:
    root = Path(src.root)
    entries = []
    if src.flat_list:
        for image, calib, objects in read_flat_list(src.flat_list):
            try:
                ip = resolve_in_root(image, root, IMAGES, source=src.flat_list, field="image_path", by_name=True)
                cp = resolve_in_root(calib, root, CALIB, source=src.flat_list, field="calib_path", by_name=True)
            except DataFormatError as exc:
                report(str(exc))
                continue
            if not ip.exists():
                report(f"{src.flat_list}: image {ip} not found")
                continue
            entries.append(_Entry(k, ip, cp, None, tuple(objects), ip.stem))
        return entries
    layout = DatasetLayout(root)
    ids = layout.read_split(src.split) if src.split else layout.annotation_ids()
    for iid in ids:
        path = layout.annotation(iid)
        try:
            ann = read_annotation(path)
            ip, cp = layout.resolve_image(ann), layout.resolve_calibration(ann)
        except (DataFormatError, OSError) as exc:
            report(str(exc))
            continue
        if not ip.exists():
            report(f"{path}: image {ip.name} not found in {ip.parent}")
            continue
        if not cp.exists():
            report(f"{path}: calibration {cp.name} not found in {cp.parent}")
            continue
        entries.append(_Entry(k, ip, cp, tuple(ann.size[:2]), tuple(ann.objects), iid,
                              ann.ignore if len(ann.ignore) else None))
    return entries


class SVLD3DDataset(Dataset):
    """CenterLoc3D training/evaluation samples from one or several SVLD-3D sources.

    Args:
        sources: :class:`Source` list (or dicts with its fields).
        input_size: network input ``(W, H)``, multiples of 32.
        resize: ``'letterbox'`` (official) or ``'resize'``.
        crop: ``(left, top, right, bottom)`` fractions of each image kept before the resize, or None (all).
        far_stretch: ``(top, center)`` of the stretch after the resize that gives the far rows more pixels
            (:func:`~centerloc3d.data.transforms.far_stretch_matrix`), or None.
        augment: :class:`AugmentConfig` or None (evaluation).
        max_objects: objects per image in the targets.
        centroid: ``'projected_center'`` or ``'label'`` (see :func:`sample_from_labels`).
        seed: seed of the augmentation streams (item ``i`` of epoch ``e`` uses ``(seed, e, i)``).

    Attributes:
        skipped: one message per file left out (naming it and why), at indexing or load time, each once.
        unreadable: ``{image path: message}`` of the indexed images that failed to load (not decodable, a JPEG
            cut short, another size than annotated); an item asked for one of them is the next readable image.
    """

    def __init__(self, sources, input_size=(512, 512), resize: str = "letterbox", augment: AugmentConfig | None = None,
                 max_objects: int = 128, centroid: str = "projected_center", seed: int = 0, num_classes: int = 3,
                 crop=None, far_stretch=None):
        self.sources = [s if isinstance(s, Source) else Source(**s) for s in sources]
        self.input_size = tuple(int(v) for v in input_size)
        if any(v % 32 for v in self.input_size):
            raise ValueError(f"input_size {self.input_size} must be multiples of 32")
        self.resize, self.augment_cfg, self.max_objects = resize, augment, max_objects
        self.crop = None if crop is None else crop_box((1.0, 1.0), crop)  # checked: fractions
        self.far_stretch = None if far_stretch is None else tuple(float(v) for v in far_stretch)
        self.centroid, self.seed, self.num_classes = centroid, seed, num_classes
        self.epoch = 0
        self.skipped: list[str] = []
        self.unreadable: dict[str, str] = {}
        self._reported: set[str] = set()
        self._cameras: dict = {}
        self.entries: list[_Entry] = []
        for k, src in enumerate(self.sources):
            self.entries += _index_source(k, src, self._report)
        if not self.entries:
            raise ValueError(f"no usable images in {[s.root for s in self.sources]} ({len(self.skipped)} skipped)")

    def _report(self, message: str) -> None:
        if message not in self._reported:
            self._reported.add(message)
            self.skipped.append(message)
            if get_worker_info() is None:  # in a DataLoader worker: the main process logs it (note_skipped)
                log.warning("skipped: %s", message)

    def report_unreadable(self, image, message: str) -> None:
        """Record that ``image`` (an indexed image's path) failed to load with ``message`` (logged once)."""
        self.unreadable.setdefault(str(image), str(message))
        self._report(str(message))

    def note_skipped(self, metas) -> None:
        """Record the images skipped to make the items of ``metas`` (their ``meta["skipped"]``): brings what
        DataLoader worker processes found into this dataset (no-op for what it knows already)."""
        for meta in metas:
            for image, message in meta.get("skipped", ()):
                self.report_unreadable(image, message)

    def __len__(self) -> int:
        return len(self.entries)

    def set_epoch(self, epoch: int) -> None:
        """Change the augmentation streams (call once per epoch)."""
        self.epoch = int(epoch)

    def camera(self, entry: _Entry, image_size):
        key = (entry.calib, tuple(image_size))
        if key not in self._cameras:
            self._cameras[key] = read_calibration(entry.calib, image_size)
        return self._cameras[key]

    def load_sample(self, index: int) -> Sample:
        """The original-size sample of entry ``index`` (raises on unreadable files)."""
        e = self.entries[index]
        data = require_complete_jpeg(e.image, e.image.read_bytes())
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DataFormatError(e.image, "image", "cannot be decoded")
        image = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        size = (image.shape[1], image.shape[0])
        if e.image_size is not None and tuple(e.image_size) != size:
            raise DataFormatError(e.image, "size", f"annotation says {e.image_size}, the image is {size}")
        cam = self.camera(e, size)
        return sample_from_labels(image, cam.P, list(e.objects), e.image_id, self.centroid, ignore2d=e.ignore)

    def prepare(self, sample: Sample, index: int) -> Sample:
        """Augment (when configured) and bring to the input size (the crop, or with ``augment.zoom`` a random window
        of it)."""
        crop = self.crop
        if self.augment_cfg is not None:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch, index]))
            sample = augment(sample, self.augment_cfg, rng)
            if self.augment_cfg.zoom > 0 and rng.random() < self.augment_cfg.zoom:  # no draw when off: runs unchanged
                crop = zoom_window(crop if crop is not None else (0.0, 0.0, 1.0, 1.0), self.augment_cfg.zoom_scale, rng)
        return to_input_size(sample, self.input_size, self.resize, crop, self.far_stretch)

    def __getitem__(self, index: int):
        """Item ``index``; when its image fails to load, the next readable one (recorded in :attr:`unreadable`
        and ``meta["skipped"]``, ``[(image path, message)]``)."""
        skipped = []
        for attempt in range(len(self.entries)):
            i = (index + attempt) % len(self.entries)
            try:
                sample = self.prepare(self.load_sample(i), i)
                break
            except (DataFormatError, OSError, ValueError) as exc:
                message = f"{exc} (replaced by the next readable image)"
                skipped.append((str(self.entries[i].image), message))
                self.report_unreadable(self.entries[i].image, message)
        else:  # pragma: no cover - every file is bad
            raise RuntimeError("every image of the dataset failed to load")
        image, targets, meta = to_tensors(sample, self.num_classes, self.max_objects, source=self.entries[i].source)
        meta["skipped"] = skipped
        return image, targets, meta



_MEAN_T = torch.from_numpy(MEAN.reshape(3, 1, 1).copy())
_STD_T = torch.from_numpy(STD.reshape(3, 1, 1).copy())


def normalize_image(image: np.ndarray) -> torch.Tensor:
    """uint8 RGB ``(H, W, 3)`` -> contiguous ``(3, H, W)`` float32 tensor ``(x / 255 - MEAN) / STD`` (CenterNet's).

    The channels are moved first while still uint8 and the three float32
    operations run in place, in that order, so every value is the one the
    plain NumPy expression gives, bit for bit, in about half the time.
    """
    x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).contiguous().float()
    return x.div_(255.0).sub_(_MEAN_T).div_(_STD_T)


def to_tensors(sample: Sample, num_classes: int, max_objects: int, source: int = 0):
    """``(image, targets, meta)`` of a sample at the input size."""
    t = {k: torch.from_numpy(v) for k, v in encode_targets(sample, num_classes, max_objects).items()}
    t["P"] = torch.from_numpy(sample.P.astype(np.float64))
    t["A"] = torch.from_numpy(sample.A.astype(np.float64))
    meta = {"image_id": sample.image_id, "source": source, "input_size": sample.size}
    return normalize_image(sample.image), t, meta


def collate(batch):
    """Stack images and targets (per-image matrices ``P (B, 3, 4)``, ``A (B, 3, 3)`` kept); meta as a list."""
    images = torch.stack([b[0] for b in batch])
    targets = {k: torch.stack([b[1][k] for b in batch]) for k in batch[0][1]}
    return images, targets, [b[2] for b in batch]

"""The torch Dataset: items, batches, bad files skipped and reported once (source mixing: tests/engine/test_epoch_order.py)."""
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from centerloc3d.data import AugmentConfig
from centerloc3d.data.dataset import Source, SVLD3DDataset, collate
from centerloc3d.io.files import jpeg_complete
from centerloc3d.io.files import DataFormatError


def test_items_and_collate(tiny_dataset):
    ds = SVLD3DDataset([Source(str(tiny_dataset), "train")], input_size=(256, 256), augment=AugmentConfig(), max_objects=32)
    img, t, meta = ds[0]
    assert img.shape == (3, 256, 256) and img.dtype == torch.float32
    assert t["heatmap"].shape == (3, 64, 64) and t["P"].shape == (3, 4) and t["A"].shape == (3, 3)
    images, targets, metas = collate([ds[0], ds[1]])
    assert images.shape == (2, 3, 256, 256) and targets["P"].shape == (2, 3, 4) and targets["vertex"].shape == (2, 32, 16)
    assert len(metas) == 2
    # same epoch and index: the same augmentation; another epoch: another one
    a = ds[0][0]
    assert torch.equal(a, ds[0][0])
    ds.set_epoch(1)
    assert not torch.equal(a, ds[0][0])


def test_bad_files_are_skipped_and_reported_once(tiny_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(tiny_dataset, root)
    (root / "Annotations" / "tiny_000001.xml").write_text("<annotation><filename>x")  # truncated
    (root / "JPEGImages" / "tiny_000002.jpg").write_bytes(b"not a jpeg")               # undecodable
    (root / "JPEGImages" / "tiny_000003.jpg").unlink()                                 # missing
    ds = SVLD3DDataset([Source(str(root))], input_size=(128, 128))
    assert len(ds) == 4  # 6 - truncated XML - missing image
    assert any("tiny_000001.xml" in m for m in ds.skipped) and any("tiny_000003" in m for m in ds.skipped)
    for _ in range(2):  # a whole epoch, twice: never crashes, reported once
        for i in range(len(ds)):
            ds[i]
    assert sum("tiny_000002.jpg" in m for m in ds.skipped) == 1


def cut_short_copy(tiny_dataset, tmp_path, name="tiny_000002.jpg"):
    """A copy of the dataset whose image ``name`` lost its second half (OpenCV still decodes it, grey below)."""
    root = tmp_path / "copy"
    shutil.copytree(tiny_dataset, root)
    jpg = root / "JPEGImages" / name
    data = jpg.read_bytes()
    assert jpeg_complete(data)
    jpg.write_bytes(data[: len(data) // 2])
    assert cv2.imdecode(np.frombuffer(jpg.read_bytes(), np.uint8), cv2.IMREAD_COLOR) is not None  # silently
    return root


def test_jpeg_complete_on_real_and_cut_files(tiny_dataset):
    data = (tiny_dataset / "JPEGImages" / "tiny_000000.jpg").read_bytes()
    assert jpeg_complete(data) and jpeg_complete(data + b"\0" * 64)  # bytes after the end marker are allowed
    assert not any(jpeg_complete(data[:n]) for n in (4, 200, len(data) // 3, len(data) - 2))
    ok, png = cv2.imencode(".png", np.zeros((4, 4), np.uint8))
    assert jpeg_complete(png.tobytes())  # not a JPEG: left to the decoder


def test_an_image_cut_short_is_replaced_in_training_and_reported_once(tiny_dataset, tmp_path, caplog):
    ds = SVLD3DDataset([Source(str(cut_short_copy(tiny_dataset, tmp_path)))], input_size=(128, 128))
    assert len(ds) == 6 and ds.unreadable == {} and ds.skipped == []  # the header is fine: found at load time
    i = next(k for k, e in enumerate(ds.entries) if e.image.name == "tiny_000002.jpg")
    bad = str(ds.entries[i].image)
    with pytest.raises(DataFormatError, match="cut short"):
        ds.load_sample(i)
    with caplog.at_level(logging.WARNING, logger="centerloc3d.data.dataset"):
        for _ in range(3):
            _, _, meta = ds[i]
    assert meta["image_id"] == ds.entries[i + 1].image_id  # the next readable image took its place
    assert list(ds.unreadable) == [bad] and "cut short" in ds.unreadable[bad] and "replaced" in ds.unreadable[bad]
    assert meta["skipped"] == [(bad, ds.unreadable[bad])]
    assert ds[i + 1][2]["skipped"] == []
    assert sum("tiny_000002.jpg" in r.getMessage() for r in caplog.records) == 1
    assert sum("tiny_000002.jpg" in m for m in ds.skipped) == 1


def test_what_loader_workers_skip_reaches_the_main_process_dataset(tiny_dataset, tmp_path, caplog):
    from torch.utils.data import DataLoader

    ds = SVLD3DDataset([Source(str(cut_short_copy(tiny_dataset, tmp_path)))], input_size=(128, 128))
    loader = DataLoader(ds, batch_size=2, num_workers=2, collate_fn=collate)
    with caplog.at_level(logging.WARNING, logger="centerloc3d.data.dataset"):
        for _ in range(2):  # two epochs: fresh workers each time
            ids = []
            for _, _, metas in loader:
                ds.note_skipped(metas)
                ids += [m["image_id"] for m in metas]
            assert len(ids) == 6 and "tiny_000002" not in ids and ids.count("tiny_000003") == 2
    assert [Path(p).name for p in ds.unreadable] == ["tiny_000002.jpg"]  # known here, not only in a worker
    assert sum("tiny_000002.jpg" in r.getMessage() for r in caplog.records) == 1


def test_flat_list_source(svld3d_dir, tmp_path):
    root = tmp_path / "svld"
    shutil.copytree(svld3d_dir, root)
    import cv2

    # the excerpt lists images that are not in the reference folder: give them the reference image
    from centerloc3d.io.svld3d import read_flat_list

    src = cv2.imread(str(root / "JPEGImages" / "session0_center_000000.jpg"))
    for image, _, _ in read_flat_list(root / "DATA2021_val_excerpt.txt"):
        name = image.replace("\\", "/").rsplit("/", 1)[-1]
        cv2.imwrite(str(root / "JPEGImages" / name), src)
    ds = SVLD3DDataset([Source(str(root), flat_list=str(root / "DATA2021_val_excerpt.txt"))], input_size=(512, 512))
    assert len(ds) == 5
    img, t, _ = ds[0]
    assert t["mask"].sum() == 6  # the first line has 6 objects


def test_dataset_check_reports_an_image_cut_short(tiny_dataset, tmp_path):
    from centerloc3d.io.check import check_dataset

    report = check_dataset(cut_short_copy(tiny_dataset, tmp_path), tolerance_px=0.01)
    assert len(report.errors) == 1 and "tiny_000002.jpg" in report.errors[0] and "cut short" in report.errors[0]
    assert check_dataset(tiny_dataset, tolerance_px=0.01).errors == []

"""The torch Dataset: items, batches, bad files skipped and reported once, mixing by weights."""
import shutil

import numpy as np
import pytest
import torch

from centerloc3d.data import AugmentConfig
from centerloc3d.data.dataset import Source, SVLD3DDataset, collate, mixing_sampler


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


def test_mixing_sampler_follows_the_weights(tiny_dataset):
    ds = SVLD3DDataset([Source(str(tiny_dataset), "train", weight=3.0), Source(str(tiny_dataset), None, weight=1.0)],
                       input_size=(128, 128))
    picks = list(mixing_sampler(ds, num_samples=4000, seed=0))
    share = np.mean([ds.entries[i].source == 0 for i in picks])
    assert share == pytest.approx(0.75, abs=0.03)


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

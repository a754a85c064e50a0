"""What the trainer draws: ``epoch_order``'s source weighting, and unreadable training images made visible."""
import logging
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from torch.utils.data import Subset

from centerloc3d.data.dataset import Source, SVLD3DDataset
from centerloc3d.engine.train import epoch_order

EPOCHS = 400


@pytest.fixture(scope="module")
def two_sources(engine_data):
    """Factory: engine_data's 6 frames as two sources (entries 0-5 and 6-11) with the given weights."""
    def make(w0: float, w1: float) -> SVLD3DDataset:
        return SVLD3DDataset([Source(str(engine_data), weight=w0), Source(str(engine_data), weight=w1)],
                             input_size=(128, 96))

    return make


def picks(ds, epochs=EPOCHS, seed=0) -> list[int]:
    return [i for e in range(epochs) for i in epoch_order(ds, e, seed)]


def test_weights_3_to_1_draw_the_sources_3_to_1(two_sources):
    ds = two_sources(3.0, 1.0)
    assert len(ds) == 12
    orders = [epoch_order(ds, e, 0) for e in range(EPOCHS)]
    assert all(len(o) == 12 for o in orders)
    assert any(len(set(o)) < 12 for o in orders)  # drawn with replacement: not a permutation
    drawn = [i for o in orders for i in o]
    share = np.mean([ds.entries[i].source == 0 for i in drawn])
    # 4800 draws: the binomial standard deviation of the share is sqrt(0.75 * 0.25 / 4800) = 0.006
    assert share == pytest.approx(0.75, abs=0.03)
    counts = Counter(drawn)  # within a source every image alike: 3600 / 6 = 600 and 1200 / 6 = 200 expected
    assert all(abs(counts[i] - 600) < 0.2 * 600 for i in range(6))
    assert all(abs(counts[i] - 200) < 0.3 * 200 for i in range(6, 12))


def test_the_share_follows_the_weights_not_the_source_sizes(two_sources):
    # the trainer gets a Subset (the 9:1 split): 6 images of source 0 and 2 of source 1, weights 3:1 -> still 3:1
    ds = two_sources(3.0, 1.0)
    sub = Subset(ds, [0, 1, 2, 3, 4, 5, 7, 10])
    drawn = picks(sub)
    assert set(drawn) <= set(range(8))  # positions in the subset, as the DataLoader over it takes them
    share = np.mean([ds.entries[sub.indices[j]].source == 0 for j in drawn])
    assert share == pytest.approx(0.75, abs=0.03)  # by size alone it would be 6 / 8 = 0.75 too: see the next check
    sub = Subset(ds, [0, 1, 6, 7, 8, 9, 10, 11])   # 2 images of source 0, 6 of source 1: by size 0.25, by weight 0.75
    share = np.mean([ds.entries[sub.indices[j]].source == 0 for j in picks(sub)])
    assert share == pytest.approx(0.75, abs=0.03)


def test_equal_weights_give_a_permutation_per_epoch(two_sources):
    ds = two_sources(1.0, 1.0)
    orders = [epoch_order(ds, e, 0) for e in range(5)]
    assert all(sorted(o) == list(range(12)) for o in orders)
    assert len({tuple(o) for o in orders}) == 5                         # another order every epoch
    assert epoch_order(ds, 3, 0) == orders[3]                           # (seed, epoch) fixes it: resumable
    assert epoch_order(ds, 3, 1) != orders[3]
    sub = Subset(ds, [2, 3, 5, 8, 11])
    assert sorted(epoch_order(sub, 0, 0)) == list(range(5))


def test_training_replaces_an_unreadable_image_and_says_so_once(engine_data, tmp_path, train_config_text, caplog):
    """With a DataLoader worker process, the main process's dataset learns of the replaced image and logs it once."""
    from centerloc3d.engine.config import load_train_config
    from centerloc3d.engine.train import Trainer, _base

    root = tmp_path / "data"
    shutil.copytree(engine_data, root)
    bad = sorted((root / "JPEGImages").glob("*.jpg"))[2]
    bad.write_bytes(bad.read_bytes()[:1500])  # cut short
    text = train_config_text(root, epochs=1, frozen=0, steps=5).replace("batch_size: 2", "batch_size: 1")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(text.replace("workers: 0", "workers: 1"))
    trainer = Trainer(load_train_config(cfg), tmp_path / "run", progress=False)
    assert len(trainer.train_ds) == 5 and len(trainer.val_ds) == 1  # one epoch loads every image once
    with caplog.at_level(logging.WARNING):
        trainer.run()
    found = {**_base(trainer.train_ds).unreadable, **_base(trainer.val_ds).unreadable}
    assert [Path(p).name for p in found] == [bad.name]
    assert "cut short" in next(iter(found.values())) and "replaced" in next(iter(found.values()))
    assert sum(bad.name in r.getMessage() for r in caplog.records) == 1

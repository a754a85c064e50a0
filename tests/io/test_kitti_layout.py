"""Finding KITTI and Rope3D frames: both image places, the splits, a split folder given directly."""
import pytest

from centerloc3d.io.kitti_layout import find_frames


def _touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("")
    return path


def test_kitti_and_rope3d_layouts(tmp_path):
    k = tmp_path / "kitti"
    _touch(k / "training" / "label_2" / "000001.txt")
    _touch(k / "training" / "calib" / "000001.txt")
    img = _touch(k / "training" / "image_2" / "000001.png")
    (f,) = find_frames(k)
    assert (f.split, f.frame_id, f.image, f.denorm) == ("train", "000001", img, None)
    r = tmp_path / "rope"
    for split, fid in (("training", "a"), ("validation", "b")):
        _touch(r / split / "label_2" / f"{fid}.txt")
        _touch(r / split / "calib" / f"{fid}.txt")
        _touch(r / split / "denorm" / f"{fid}.txt")
        _touch(r / f"{split}-image_2" / f"{fid}.jpg")
    a, b = find_frames(r)
    assert (a.split, b.split) == ("train", "val")
    assert a.image == r / "training-image_2" / "a.jpg" and b.denorm == r / "validation" / "denorm" / "b.txt"
    (direct,) = find_frames(r / "training")  # a split folder itself: its images beside it, training-image_2
    assert direct.split == "train" and direct.image == a.image


def test_a_frame_without_image_has_none_and_one_without_calib_is_an_error(tmp_path):
    _touch(tmp_path / "training" / "label_2" / "x.txt")
    _touch(tmp_path / "training" / "calib" / "x.txt")
    assert find_frames(tmp_path)[0].image is None
    _touch(tmp_path / "training" / "label_2" / "y.txt")
    with pytest.raises(ValueError, match=r"y.txt: field 'calib'"):
        find_frames(tmp_path)

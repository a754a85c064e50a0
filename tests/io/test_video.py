"""Video frames and plates (videos made here with OpenCV's FFV1, a lossless codec)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from centerloc3d.io.video import iter_video_frames, read_mask, temporal_median, video_frame_count


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "ramp.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25.0, (32, 24))
    assert writer.isOpened()
    for i in range(20):
        writer.write(np.full((24, 32, 3), i * 10, np.uint8))  # frame i has grey level 10 i
    writer.release()
    return path


@pytest.mark.parametrize("seek", [False, True])
def test_iter_video_frames_indices(video, seek):
    got = [(i, int(f[0, 0, 0])) for i, f in iter_video_frames(video, stride=4, start=2, seek=seek)]
    assert got == [(i, 10 * i) for i in (2, 6, 10, 14, 18)]
    assert [i for i, _ in iter_video_frames(video, stride=3, max_frames=2, seek=seek)] == [0, 3]
    assert video_frame_count(video) == 20


def test_temporal_median_and_errors(tmp_path, video):
    frames = np.zeros((5, 4, 6, 3), np.uint8)
    frames[1:3] = 200  # covered in 2 of 5 frames
    assert temporal_median(frames).max() == 0
    with pytest.raises(ValueError, match="shape"):
        temporal_median(np.zeros((0, 4, 4), np.uint8))
    with pytest.raises(ValueError, match="stride"):
        next(iter_video_frames(video, stride=0))
    with pytest.raises(FileNotFoundError):
        next(iter_video_frames(tmp_path / "none.avi"))
    (tmp_path / "bad.avi").write_bytes(b"not a video")
    with pytest.raises(ValueError, match="bad.avi"):
        next(iter_video_frames(tmp_path / "bad.avi"))
    cv2.imwrite(str(tmp_path / "m.png"), np.full((24, 32), 255, np.uint8))
    assert read_mask(tmp_path / "m.png", (24, 32)).all()

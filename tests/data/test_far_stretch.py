"""``data.far_stretch``: the projective stretch after the resize that gives the far rows more pixels."""
import numpy as np
import pytest

from centerloc3d.data import to_input_size
from centerloc3d.data.sample import Sample
from centerloc3d.data.transforms import apply_homography, far_stretch_matrix, input_matrix, local_scales, warp_image

EDGE = np.array([0.5, 0.5])  # pixel centre -> edge coordinates


def test_far_stretch_by_hand():
    """In edge coordinates, W 640, H 320, top 1.5, centre column c = 160: D(y) = (1 + 0.5 y / 320) / 1.5."""
    A = far_stretch_matrix((640, 320), 1.5, 0.25)
    edges = lambda p: apply_homography(A, np.asarray(p, float) - EDGE) + EDGE
    # the bottom row keeps its place and width; the top row's centre column stays, the rest spreads 1.5x about it
    np.testing.assert_allclose(edges([[0, 320], [640, 320], [333, 320]]), [[0, 320], [640, 320], [333, 320]], atol=1e-9)
    np.testing.assert_allclose(edges([[160, 0], [170, 0], [0, 0]]), [[160, 0], [175, 0], [-80, 0]], atol=1e-9)
    # mid height: D(160) = 1.25 / 1.5, so x' = (x - 160) * 1.2 + 160 and y' = 160 * 1.2
    np.testing.assert_allclose(edges([[260, 160]]), [[280, 192]], atol=1e-9)
    # local scales: 1.5 x 1.5 at the top, 1 x 1 / 1.5 at the bottom (sqrt of the determinant)
    np.testing.assert_allclose(local_scales(A, np.array([[160 - 0.5, -0.5], [300, 319.5]])), [1.5, np.sqrt(1 / 1.5)],
                               rtol=1e-9)
    np.testing.assert_allclose(far_stretch_matrix((640, 320), 1.0, 0.3), np.eye(3), atol=1e-12)


def test_input_matrix_composes_crop_resize_and_stretch_and_refuses_bad_values():
    plain = input_matrix((1920, 1080), (640, 320), "resize", crop=(0, 0.1111, 1, 1))
    both = input_matrix((1920, 1080), (640, 320), "resize", crop=(0, 0.1111, 1, 1), far_stretch=(2.0, 0.1))
    np.testing.assert_allclose(both, far_stretch_matrix((640, 320), 2.0, 0.1) @ plain)
    for bad in ((0.9, 0.1), (5.0, 0.1), (1.5, 1.2), (1.5, -0.1)):
        with pytest.raises(ValueError, match="far_stretch"):
            input_matrix((1920, 1080), (640, 320), "resize", far_stretch=bad)


@pytest.mark.parametrize("size", [(960, 540), (1920, 1080)])
def test_stretched_content_moves_like_its_labels(size):
    """White squares at the top, the middle and the bottom of a frame land where the map sends their labels, for a
    frame that the stretch reduces everywhere (1920x1080 -> 640x320: first reduced, warped at twice the size,
    halved) and one it magnifies at the top (960x540)."""
    w, h = size
    k = w // 480  # squares of 11 px on 960x540, 21 px on 1920x1080
    image = np.zeros((h, w, 3), np.uint8)
    centres = np.array([[200.0, 140.0], [500.0, 300.0], [700.0, 500.0]]) * k / 2
    for u, v in centres:
        image[int(v) - 5 * k:int(v) + 5 * k + 1, int(u) - 5 * k:int(u) + 5 * k + 1] = 255
    s = Sample(image, np.eye(3, 4), np.eye(3), np.zeros(3, int), np.repeat(centres[:, None], 8, 1), centres,
               np.ones((3, 3)), np.ones(3), None, None)
    out = to_input_size(s, (640, 320), "resize", crop=(0, 0.1111, 1, 1), far_stretch=(1.5, 0.085))
    assert out.image.shape == (320, 640, 3)
    np.testing.assert_allclose(out.centroid2d, apply_homography(out.A, centres), atol=1e-9)
    for c in out.centroid2d:
        x0, y0 = int(c[0]) - 12, int(c[1]) - 12
        patch = out.image[y0:y0 + 25, x0:x0 + 25, 0].astype(float)
        ys, xs = np.mgrid[y0:y0 + 25, x0:x0 + 25]
        np.testing.assert_allclose([(xs * patch).sum() / patch.sum(), (ys * patch).sum() / patch.sum()], c, atol=0.25)


def test_a_strong_projective_reduction_averages_instead_of_skipping_pixels():
    """A one-pixel checkerboard reduced about 3-6x by the stretched map comes out an even grey (aliasing would leave
    stripes and specks of black and white)."""
    board = ((np.indices((1080, 1920)).sum(0) % 2) * 255).astype(np.uint8)
    image = np.repeat(board[..., None], 3, 2)
    A = input_matrix((1920, 1080), (640, 320), "resize", far_stretch=(1.5, 0.085))
    out = warp_image(image, A, (640, 320))[5:-5, 5:-5, 0].astype(float)  # the image's own edges aside
    assert abs(out.mean() - 127.5) < 3 and out.std() < 12, (out.mean(), out.std())


def test_stretch_scan_script_on_generated_frames(tiny_dataset, tmp_path):
    """scripts/stretch_scan.py, a real process on generated frames: the identity changes nothing; a stretch gives the
    vehicles at the top of the frame (the farthest) more rows than those at the bottom; a bad root is named."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).parents[2]
    run = lambda *a: subprocess.run([sys.executable, str(repo / "scripts" / "stretch_scan.py"), *map(str, a)],
                                    capture_output=True, text=True, timeout=120, cwd=repo)
    r = run("--data", tiny_dataset, "--split", "all", "--config", repo / "configs" / "demo_real.yaml",
            "--stretch", 1, 0, "--stretch", 1.5, 0.5)
    assert r.returncode == 0, r.stderr
    identity, stretched = [line for line in r.stdout.splitlines() if line.startswith("far_stretch")]
    assert set(re.findall(r"rows x([\d.]+)", identity)) == {"1.00"}
    cuts = re.findall(r"cut (\d+) % \(plain (\d+) %\)", identity)
    assert cuts and all(a == b for a, b in cuts)
    rows = [float(v) for v in re.findall(r"rows x([\d.]+)", stretched)]
    assert len(rows) >= 2 and rows[-1] > rows[0]  # the far band gains against the near one
    bad = run("--data", tmp_path / "nowhere", "--config", repo / "configs" / "demo_real.yaml")
    assert bad.returncode == 2 and "nowhere" in bad.stderr

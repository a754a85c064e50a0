"""``predict``'s camera from a KITTI calib and a ground plane (no network run: the camera and the argument checks)."""
import numpy as np
import pytest

from centerloc3d.cli import main
from centerloc3d.engine.predict import FrameCameras
from centerloc3d.geometry import CameraModel
from centerloc3d.io.kitti import write_calib, write_denorm

CAM = CameraModel(900.0, 0.25, 0.0, 6.0, (1280, 720), roll=0.01)


@pytest.fixture
def files(tmp_path):
    write_calib(tmp_path / "calib.txt", np.hstack([CAM.K, np.zeros((3, 1))]))
    write_denorm(tmp_path / "denorm.txt", [*CAM.R[:, 2], CAM.height])
    return tmp_path / "calib.txt", tmp_path / "denorm.txt"


def test_the_camera_of_a_kitti_calib_over_its_denorm_is_the_camera_it_was_written_from(files):
    calib, denorm = files
    cam, name = FrameCameras(calib=calib, ground=denorm).get((1280, 720), "frame")
    assert name == "calib" and cam.image_size == (1280, 720)
    pts = np.array([[0.0, 15.0, 0.0], [-4.0, 40.0, 1.5]])
    assert np.allclose(cam.project(pts), CAM.project(pts), atol=1e-6)
    level, _ = FrameCameras(calib=calib, ground=1.65).get((1280, 720), "frame")
    assert level.height == pytest.approx(1.65) and level.tilt == pytest.approx(0.0, abs=1e-12)


def test_a_kitti_calib_needs_a_ground_plane_and_only_it_takes_one(files, tmp_path, capsys):
    calib, denorm = files
    with pytest.raises(ValueError, match="ground plane"):
        FrameCameras(calib=calib)
    with pytest.raises(ValueError, match="only a KITTI calib"):
        FrameCameras(calib=tmp_path / "x.xml", ground=denorm)
    args = ["predict", str(tmp_path), "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path / "o")]
    assert main(args + ["--kitti-calib", str(calib)]) == 2
    assert "--kitti-calib needs --denorm or --camera-height" in capsys.readouterr().err
    assert main(args + ["--calib", str(calib), "--denorm", str(denorm)]) == 2
    assert "they go only with --kitti-calib" in capsys.readouterr().err


def test_predict_with_a_kitti_camera_runs_the_network_and_places_the_boxes_like_the_scene_camera(one_step_checkpoint, tmp_path):
    """A real run: the small scene's frames predicted once with the scene's camera and once with the same camera
    written as a KITTI calib (P2 = [K|0]) over its ground plane (denorm): the same detections, their centres
    projected to the same pixels, at the same distances from the camera (the world frames differ by a rotation
    about the vertical and a shift, nothing else)."""
    from centerloc3d.io.svld3d import read_annotation
    from centerloc3d.scene import load_scene

    scene, root, ckpt = one_step_checkpoint("kitticam")
    cam = load_scene(scene).camera_model()
    write_calib(tmp_path / "calib.txt", np.hstack([cam.K, np.zeros((3, 1))]))
    write_denorm(tmp_path / "denorm.txt", [*cam.R[:, 2], cam.height])
    frames = root / "JPEGImages"
    common = ["--checkpoint", str(ckpt), "--score-threshold", "0.0", "--K", "10", "--quiet"]
    assert main(["predict", str(frames), "--scene", str(scene), "--out", str(tmp_path / "a"), *common]) == 0
    assert main(["predict", str(frames), "--kitti-calib", str(tmp_path / "calib.txt"), "--denorm",
                 str(tmp_path / "denorm.txt"), "--out", str(tmp_path / "b"), *common]) == 0
    xmls = sorted((tmp_path / "a" / "Annotations").glob("*.xml"))
    assert len(xmls) == 4
    for xml in xmls:
        a, b = read_annotation(xml).objects, read_annotation(tmp_path / "b" / "Annotations" / xml.name).objects
        assert len(a) == len(b) == 10
        for oa, ob in zip(a, b):
            assert oa.type == ob.type and oa.extra["score"] == ob.extra["score"]
            assert np.allclose(oa.centroid2d, ob.centroid2d, atol=1e-3)
            ca, cb = oa.vertex3d.mean(0), ob.vertex3d.mean(0)
            assert np.isclose(np.linalg.norm(ca - cam.center), np.linalg.norm(cb - np.array([0, 0, cam.height])), atol=1e-3)
            assert np.isclose(ca[2], cb[2], atol=1e-6)

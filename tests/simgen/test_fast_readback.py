"""The renderer's fast read-back (no depth read, an instance pass scissored and drawn into a single-sample
framebuffer) gives the bytes of pyrender's own path.

The reference is ``Renderer(fast=False)``: pyrender's ``OffscreenRenderer.render``
with its depth read and linearisation and a full-image instance pass.
"""
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]


def _frames(scene, indices, fast: bool, **renderer):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    cam = scene.camera_model()
    with Renderer(cam.image_size, fast=fast, **renderer) as r:  # one offscreen context at a time (EGL)
        assert r.fast is fast
        frames = [make_frame(scene, cam, 0, i, r) for i in indices]
        assert (r._instance_fb is not None) is fast  # the instance pass drew into its single-sample framebuffer
        return frames


def _assert_same_frames(ref, new):
    for a, b in zip(ref, new, strict=True):
        assert a.image.dtype == b.image.dtype and a.instances.dtype == b.instances.dtype
        assert np.array_equal(a.image, b.image), a.image_id
        assert np.array_equal(a.instances, b.instances), a.image_id
        for oa, ob in zip(a.annotation.objects, b.annotation.objects, strict=True):  # labels read the masks
            assert oa.type == ob.type and oa.extra == ob.extra
            assert np.array_equal(oa.bbox2d, ob.bbox2d) and np.array_equal(oa.vertex2d, ob.vertex2d)


def test_fast_readback_gives_the_same_images_and_masks_on_the_small_scene(tmp_path, small_scene_yaml):
    path = tmp_path / "s.yaml"
    path.write_text(small_scene_yaml("s", traffic="{vehicles: [8, 14], congestion: [0.5, 1.0]}"))
    scene = load_scene(path)
    indices = range(5)
    ref, new = _frames(scene, indices, fast=False), _frames(scene, indices, fast=True)
    assert sum(len(f.annotation.objects) for f in ref) >= 20
    assert any(f.instances[:, [0, -1]].any() or f.instances[[0, -1], :].any() for f in ref)  # vehicles at the border
    _assert_same_frames(ref, new)


def test_fast_readback_gives_the_same_bytes_at_1080p_on_scene_A():
    scene = load_scene(ROOT / "scenes" / "A.yaml")
    ref, new = _frames(scene, [0, 1], fast=False), _frames(scene, [0, 1], fast=True)
    _assert_same_frames(ref, new)


def test_fast_readback_gives_the_same_render_output_with_pbr_and_shadows(tmp_path, small_scene_yaml):
    """RenderOutput field by field (colour, coverage, alpha, instances), with pyrender's shadow-map pass."""
    from simgen.frame import frame_streams, sample_light
    from simgen.render import Renderer
    from simgen.world import build_world
    from vehicle_meshes import pose_matrix, vehicle_parts
    from simgen.traffic import sample_traffic

    path = tmp_path / "s.yaml"
    path.write_text(small_scene_yaml("s"))
    scene = load_scene(path)
    cam = scene.camera_model()
    outs = {}
    for fast in (False, True):
        with Renderer(cam.image_size, shading="pbr", fast=fast) as r:
            outs[fast] = []
            for i in range(2):
                rng = frame_streams(0, i)
                vehicles = sample_traffic(scene, cam, rng["traffic"])
                _, _, y0, y1 = scene.region_bounds(cam)
                world = build_world(scene, (y0, y1), rng["world"])
                placed = [(vehicle_parts(v.type, v.dims, scene.traffic.style, rng["meshes"]),
                           pose_matrix(v.center, v.dims, v.yaw)) for v in vehicles]
                outs[fast].append(r.render(cam, world, placed, sample_light(scene, rng["look"]), shadows=True))
    for a, b in zip(outs[False], outs[True], strict=True):
        for name in ("color", "alpha", "instances", "coverage"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
        assert a.instances.max() >= 3


def test_vehicle_rect_holds_every_instance_pixel(tmp_path, small_scene_yaml):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    path = tmp_path / "s.yaml"
    path.write_text(small_scene_yaml("s"))
    scene = load_scene(path)
    cam = scene.camera_model()
    w, h = cam.image_size
    with Renderer(cam.image_size, fast=False) as r:  # full-image instance pass
        from simgen.traffic import sample_traffic
        from simgen.frame import frame_streams
        from vehicle_meshes import pose_matrix, vehicle_parts

        for i in range(3):
            frame = make_frame(scene, cam, 0, i, r)
            rng = frame_streams(0, i)
            vehicles = sample_traffic(scene, cam, rng["traffic"])
            placed = [(vehicle_parts(v.type, v.dims, scene.traffic.style, rng["meshes"]),
                       pose_matrix(v.center, v.dims, v.yaw)) for v in vehicles]
            x, y, rw, rh = r.vehicle_rect(cam, placed)
            rows, cols = np.nonzero(frame.instances)
            assert len(rows) > 0
            # OpenGL window rows y .. y + rh - 1 are image rows h - y - rh .. h - y - 1
            assert cols.min() >= x and cols.max() < x + rw
            assert rows.min() >= h - y - rh and rows.max() < h - y
            # tight: at most the margin (2 px) plus a pixel of rounding beyond the drawn pixels, inside the image
            assert cols.min() - x <= 3 or x == 0
            assert rows.min() - (h - y - rh) <= 3 or h - y - rh == 0


def test_pyrender_outside_render_keeps_its_own_read_back():
    """Callers of the wrapped pyrender renderer (machine_info's probe) still get colour and linear depth."""
    from simgen.render import Renderer

    with Renderer((64, 48)) as r:
        assert r.fast
        pr = r.pr
        import trimesh

        scene = pr.Scene(bg_color=np.zeros(4))
        box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
        scene.add(pr.Mesh.from_trimesh(box, smooth=False))
        pose = np.eye(4)
        pose[2, 3] = 3.0
        scene.add(pr.PerspectiveCamera(yfov=1.0, znear=0.5, zfar=10.0), pose=pose)
        color, depth = r.renderer.render(scene, flags=pr.RenderFlags.FLAT)
        assert color.shape == (48, 64, 3) and depth.shape == (48, 64)
        assert depth[24, 32] == pytest.approx(2.5, abs=1e-3)  # the box's near face, in metres

"""With the lambert shading a vehicle is drawn as one node (its parts merged): the same picture as part by part."""
import numpy as np
import pytest

from centerloc3d.scene import load_scene
from simgen.render import merge_pieces


def test_merge_pieces_by_hand():
    a = (np.arange(9.0).reshape(3, 3), np.tile([0.0, 0.0, 1.0], (3, 1)), ((0.1, 0.2, 0.3, 1.0), None, 0.4, 0.5, False), (0.0, 0.6))
    b = (np.arange(18.0).reshape(6, 3) + 100, np.tile([1.0, 0.0, 0.0], (6, 1)), ((0.9, 0.8, 0.7, 1.0), None, 0.2, 0.1, False),
         (1.0, 0.0))
    positions, normals, (rgba, texture, roughness, metallic, double_sided), (glow, gloss) = merge_pieces([a, b])
    assert np.array_equal(positions, np.concatenate([a[0], b[0]])) and np.array_equal(normals, np.concatenate([a[1], b[1]]))
    assert rgba.shape == (9, 4) and np.array_equal(rgba[:3], np.tile(a[2][0], (3, 1))) and np.array_equal(rgba[3:], np.tile(b[2][0], (6, 1)))
    assert glow.tolist() == [0.0] * 3 + [1.0] * 6 and gloss.tolist() == [0.6] * 3 + [0.0] * 6
    assert texture is None and double_sided is False


@pytest.mark.parametrize("style", ["shaped", "detailed"])
def test_one_node_a_vehicle_renders_as_its_parts(tmp_path, small_scene_yaml, style):
    """The small scene (480x270) with shaped / detailed vehicles (15-40 parts each): one node per vehicle, and the
    frames' instance masks and labels equal the part-by-part rendering's; colours differ only where a vertex's
    float32 rounding moves an edge (each node has its own offset), on a handful of pixels."""
    from simgen.frame import make_frame
    from simgen.render import Renderer

    path = tmp_path / "s.yaml"
    path.write_text(small_scene_yaml("s", traffic=f"{{vehicles: [6, 10], style: {style}}}"))
    scene = load_scene(path)
    cam = scene.camera_model()
    frames = {}
    for merged in (True, False):
        with Renderer(cam.image_size) as r:
            r.merge_vehicles = merged
            build = r.build_scene
            nodes = []

            def counting(*args, _build=build, _nodes=nodes):
                out = _build(*args)
                _nodes.append([len(v) for v in out[1]])
                return out

            r.build_scene = counting
            frames[merged] = [make_frame(scene, cam, 0, i, r) for i in range(4)]
        parts = [n for per_frame in nodes for n in per_frame]
        assert sum(parts) > 0
        if merged:
            assert set(parts) == {1}  # one node each
        else:
            assert min(parts) >= 5  # a shaped vehicle has body, glass, wheels, lamps ...
    vehicle_pixels = differing = 0
    for a, b in zip(frames[True], frames[False], strict=True):
        assert np.array_equal(a.instances, b.instances), a.image_id
        for oa, ob in zip(a.annotation.objects, b.annotation.objects, strict=True):
            assert oa.type == ob.type and oa.extra == ob.extra and np.array_equal(oa.vertex2d, ob.vertex2d)
        vehicle_pixels += int(np.count_nonzero(a.instances))
        differing += int(np.count_nonzero(np.abs(a.image.astype(int) - b.image.astype(int)).max(-1) > 2))
    assert vehicle_pixels > 5000
    assert differing <= 0.002 * vehicle_pixels

"""The textures' mip levels computed in NumPy are the bytes Mesa's glGenerateMipmap writes, so frames are unchanged."""
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.scene import load_scene
from simgen.render import mip_chain

ROOT = Path(__file__).resolve().parents[2]


def test_mip_chain_by_hand():
    a = np.array([[[0], [1], [10], [20]], [[3], [3], [255], [254]]], dtype=np.uint8)  # 2 rows x 4 columns, 1 channel
    levels = mip_chain(a)
    # columns first, each pair rounded half up: [1, 15] and [3, 255]; then the rows: [2, 135]; then [69]
    assert [lv.shape for lv in levels] == [(1, 2, 1), (1, 1, 1)]
    assert levels[0][..., 0].tolist() == [[2, 135]] and levels[1][..., 0].tolist() == [[69]]
    assert all(lv.dtype == np.uint8 for lv in levels)
    with pytest.raises(ValueError, match="power-of-two"):
        mip_chain(np.zeros((6, 8, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        mip_chain(np.zeros((8, 8, 3), np.float32))


def test_mip_chain_equals_glGenerateMipmap_level_by_level():
    from simgen.render import Renderer, select_backend
    from simgen.world import procedural_texture

    select_backend("egl")
    images = [procedural_texture(name, np.random.default_rng(sum(map(ord, name)))) for name in ("asphalt", "grass", "concrete")]
    rng = np.random.default_rng(0)
    images += [rng.integers(0, 256, (16, 64, 3), dtype=np.uint8), rng.integers(0, 256, (32, 8, 3), dtype=np.uint8)]
    with Renderer((64, 64), fast=False) as r:
        from OpenGL import GL

        r.renderer._platform.make_current()
        for img in images:
            tex = GL.glGenTextures(1)
            GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
            GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
            GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGB, img.shape[1], img.shape[0], 0, GL.GL_RGB, GL.GL_UNSIGNED_BYTE,
                            np.ascontiguousarray(img))
            GL.glGenerateMipmap(GL.GL_TEXTURE_2D)
            ours = mip_chain(img)
            assert ours[-1].shape[:2] == (1, 1) and len(ours) == int(np.log2(max(img.shape[:2])))
            for level, mine in enumerate(ours, 1):
                h, w = mine.shape[:2]
                gl = np.frombuffer(GL.glGetTexImage(GL.GL_TEXTURE_2D, level, GL.GL_RGB, GL.GL_UNSIGNED_BYTE), np.uint8)
                assert np.array_equal(gl.reshape(h, w, 3), mine), (img.shape, level)
            GL.glDeleteTextures([tex])
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 4)
            GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 4)


def test_frames_are_those_of_pyrenders_own_texture_upload():
    """Scene A at 1080p (textured ground and road) rendered with the uploaded levels and with pyrender's
    ``Texture`` (``glGenerateMipmap``): the same bytes."""
    import simgen.render as render
    from simgen.frame import make_frame

    scene = load_scene(ROOT / "scenes" / "A.yaml")
    cam = scene.camera_model()

    def frames():
        with render.Renderer(cam.image_size) as r:
            out = [make_frame(scene, cam, 0, i, r) for i in (0, 1)]
            return out, {type(t).__name__ for t in r._textures.values()}

    new, kinds = frames()
    assert kinds == {"MipmappedTexture"}
    original = render._mipmapped_texture_class
    try:
        render._mipmapped_texture_class = lambda pr: pr.Texture
        ref, kinds = frames()
    finally:
        render._mipmapped_texture_class = original
    assert kinds == {"Texture"}
    for a, b in zip(ref, new, strict=True):
        assert np.array_equal(a.image, b.image) and np.array_equal(a.instances, b.instances), a.image_id

"""Offscreen rendering with pyrender (EGL or OSMesa), exactly through a :class:`CameraModel`.

``PYOPENGL_PLATFORM`` must be set before anything imports OpenGL:
:func:`select_backend` does it, and pyrender is imported only inside
:class:`Renderer` (so worker processes import it after they start).

Camera: pyrender looks down its -z axis with y up, so the pose rotation is
``R^T diag(1, -1, -1)`` and the position is the camera centre;
``IntrinsicsCamera(fx, fy, cx + 0.5, cy + 0.5)`` because OpenGL samples pixel
centres at half-integers while the camera model puts them at integers
(without it silhouettes are off by about 0.7 px).
"""
from __future__ import annotations

import functools
import gc
import os
from dataclasses import dataclass

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel

from .shadows import sun_direction

BACKENDS = ("egl", "osmesa")
SHADINGS = ("lambert", "pbr")
LAMBERT_GAIN = 0.3  # diffuse reflectance per unit of sun intensity in the lambert shading
_TEXTURE_IMAGES: dict = {}  # procedural texture name -> (256, 256, 3) uint8 image
_ORDER_BASE, _ORDER_STEP = 10.0, 0.01  # m: node distances that fix pyrender's drawing order
GL_LINEAR, GL_LINEAR_MIPMAP_NEAREST, GL_REPEAT = 9729, 9985, 10497  # OpenGL enums (no GL import before the backend is set)


def select_backend(backend: str) -> None:
    """Set ``PYOPENGL_PLATFORM``; refuses to switch once OpenGL is imported."""
    import sys

    if backend not in BACKENDS:
        raise ValueError(f"unknown render backend {backend!r} (expected one of {BACKENDS})")
    if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM") != backend:
        raise RuntimeError(f"OpenGL is already imported with PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM')!r}; "
                           f"cannot switch to {backend!r} in this process")
    os.environ["PYOPENGL_PLATFORM"] = backend


def _import_pyrender():
    import numpy

    if not hasattr(numpy, "infty"):  # pyrender 0.1.45 uses np.infty, removed in NumPy 2
        numpy.infty = numpy.inf
    import pyrender

    return pyrender


def mip_chain(image: np.ndarray) -> list[np.ndarray]:
    """Mip levels 1, 2, ... of an ``(H, W, C)`` uint8 image with power-of-two sides, down to 1x1.

    Each level halves both sides (a side of 1 stays): the means of column
    pairs first, then of row pairs, each rounded half up (``(a + b + 1) >> 1``).
    These are the bytes Mesa's ``glGenerateMipmap`` writes (tested level by
    level against it), so uploading them renders the same images without its
    cost: ~65 ms on llvmpipe at a context's first call (its blit shader).
    """
    h, w = image.shape[:2]
    if image.dtype != np.uint8 or h & (h - 1) or w & (w - 1):
        raise ValueError(f"mip_chain needs a uint8 image with power-of-two sides, got {image.dtype} {h}x{w}")
    levels, a = [], image.astype(np.uint16)
    while a.shape[0] > 1 or a.shape[1] > 1:
        if a.shape[1] > 1:
            a = (a[:, 0::2] + a[:, 1::2] + 1) >> 1
        if a.shape[0] > 1:
            a = (a[0::2] + a[1::2] + 1) >> 1
        levels.append(a.astype(np.uint8))
    return levels


@functools.cache
def _mipmapped_texture_class(pr):
    """A ``pyrender.Texture`` for RGB uint8 sources that uploads :func:`mip_chain`'s levels instead of calling
    ``glGenerateMipmap`` (otherwise as pyrender's own ``_add_to_context``)."""
    from OpenGL import GL

    class MipmappedTexture(pr.Texture):
        def _add_to_context(self):
            if self._texid is not None:
                raise ValueError("Texture already loaded into OpenGL context")
            base = np.ascontiguousarray(self.source[::-1])  # OpenGL's rows run bottom up
            self._texid = GL.glGenTextures(1)
            GL.glBindTexture(GL.GL_TEXTURE_2D, self._texid)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
            for level, img in enumerate([base] + mip_chain(base)):
                GL.glTexImage2D(GL.GL_TEXTURE_2D, level, GL.GL_RGB, img.shape[1], img.shape[0], 0, GL.GL_RGB,
                                GL.GL_UNSIGNED_BYTE, img)
            GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 4)
            for key, value in ((GL.GL_TEXTURE_MAG_FILTER, self.sampler.magFilter),
                               (GL.GL_TEXTURE_MIN_FILTER, self.sampler.minFilter),
                               (GL.GL_TEXTURE_WRAP_S, self.sampler.wrapS), (GL.GL_TEXTURE_WRAP_T, self.sampler.wrapT)):
                GL.glTexParameteri(GL.GL_TEXTURE_2D, key, value)
            GL.glTexParameterfv(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_BORDER_COLOR, 255 * np.ones(4).astype(np.uint8))
            GL.glBindTexture(GL.GL_TEXTURE_2D, 0)

    return MipmappedTexture


def camera_intrinsics_pose(camera: CameraModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K (3, 3)``, world-to-camera ``R (3, 3)`` and centre ``C (3,)`` of any camera (RQ for a general matrix)."""
    if camera.has_parameters:
        return camera.K, camera.R, camera.center
    from scipy.linalg import rq

    K, R = rq(camera.P[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    if np.linalg.det(R) < 0:
        raise ValueError("camera matrix is mirrored (det < 0); it cannot be rendered")
    K = K / K[2, 2]
    if abs(K[0, 1]) > 1e-6 * K[0, 0]:
        raise ValueError("camera matrix has skew; pyrender's pinhole camera cannot render it")
    return K, R, camera.center


@dataclass
class RenderOutput:
    """``color (H, W, 3)`` uint8 RGB, ``alpha (H, W)`` bool (geometry drawn), ``instances (H, W)`` uint16 (k = k-th vehicle,
    0 = none; the segmentation pass encodes ids 1..65535 as red + 256 green).

    ``coverage (H, W)`` uint8 is the share of the pixel drawn (0..255): the
    colour pass is multisampled over a transparent black background, so at
    silhouette edges ``color`` is premultiplied by ``coverage / 255``
    (OSMesa: 0 or 255 from the depth buffer).
    """

    color: np.ndarray
    alpha: np.ndarray
    instances: np.ndarray
    coverage: np.ndarray | None = None


def merge_pieces(pieces: list) -> tuple:
    """One vehicle's parts as one triangle soup for the lambert shading, which reads every colour from the
    vertices: ``pieces`` ``[(positions (V_i, 3), normals (V_i, 3), (rgba, texture None, roughness, metallic,
    double_sided False), (glow, gloss))]`` -> the same tuple with ``(sum V_i, 4)`` rgba and ``(sum V_i,)`` glow and
    gloss per vertex, the parts' triangles in their order (drawn in that order, as the parts were one by one).

    One node a vehicle instead of one a part (a shaped car has 15-20): pyrender's cost per node (scene
    graph, buffers, uniforms, draw call, twice a frame) was most of a small frame's time.
    """
    counts = [len(positions) for positions, _, _, _ in pieces]
    positions = np.concatenate([piece[0] for piece in pieces])
    normals = np.concatenate([piece[1] for piece in pieces])
    rgba = np.repeat(np.array([piece[2][0] for piece in pieces], dtype=np.float64), counts, axis=0)
    glow = np.repeat(np.array([piece[3][0] for piece in pieces], dtype=np.float64), counts)
    gloss = np.repeat(np.array([piece[3][1] for piece in pieces], dtype=np.float64), counts)
    return positions, normals, (rgba, None, 1.0, 0.0, False), (glow, gloss)


class Renderer:
    """A reusable offscreen renderer for one image size.

    Args:
        image_size: ``(width, height)`` in pixels.
        backend: ``egl`` (default, fastest here) or ``osmesa``.
        znear, zfar: clipping planes (m).
        shading: ``lambert`` (default): diffuse sun + ambient computed per face
            here and drawn with pyrender's flat shader, about twice as fast on
            a CPU rasteriser; ``pbr``: pyrender's physically based shader
            (specular highlights; needed for shadows).
        fast: read back only what :meth:`render` uses (EGL; OSMesa has no
            framebuffer objects and always takes pyrender's path): the colour
            pass skips pyrender's depth blit, depth read and depth
            linearisation in NumPy; the instance pass is scissored to the
            rectangle that holds every vehicle's projected vertices (2 px of
            margin), drawn into a single-sample framebuffer of its own
            (pyrender draws it with multisampling off, so the four samples
            of its multisampled buffer only repeat the pixel's centre: 13.5
            -> 4.4 ms at 1080p) and reads back only that rectangle. The images and
            instance masks are byte-identical to ``fast=False`` (pyrender's
            own ``OffscreenRenderer.render`` read-back), which the tests check.
    """

    def __init__(self, image_size, backend: str = "egl", znear: float = 0.5, zfar: float = 3000.0,
                 shading: str = "lambert", fast: bool = True):
        if shading not in SHADINGS:
            raise ValueError(f"unknown shading {shading!r} (expected one of {SHADINGS})")
        self.shading = shading
        self.merge_vehicles = True  # lambert: one node a vehicle (merge_pieces); False: one a part, as pbr draws
        select_backend(backend)
        self.pr = _import_pyrender()
        self.image_size = tuple(int(v) for v in image_size)
        self.znear, self.zfar = znear, zfar
        self.renderer = self.pr.OffscreenRenderer(*self.image_size)
        self._textures: dict = {}
        self._pass = None  # "color" or "seg" while render() draws through the fast read-back, else None
        self._scissor = None  # (x, y, w, h) in OpenGL window coordinates (origin bottom left) or None
        self._readback: dict = {}  # reused read-back buffers per shape
        self._flipped = np.empty((self.image_size[1], self.image_size[0], 4), dtype=np.uint8)  # the colour pass, top down
        self._instance_fb = self._instance_rb = None  # the instance pass's single-sample framebuffer (fast)
        self.fast = bool(fast) and self.renderer._platform.supports_framebuffers()
        if self.fast:
            self._install_fast_readback()

    def close(self) -> None:
        """Free the GL resources and the context: ``OffscreenRenderer.delete`` with a collection of
        the young generations instead of its closing full ``gc.collect()``."""
        r = self.renderer
        if r is not None:
            self.renderer = None
            r._platform.make_current()
            if self._instance_fb is not None:
                self._gl.glDeleteFramebuffers(1, [self._instance_fb])
                self._gl.glDeleteRenderbuffers(2, list(self._instance_rb))
                self._instance_fb = self._instance_rb = None
            r._renderer.delete()
            r._platform.delete_context()
            r._renderer = r._platform = None
            gc.collect(1)  # the scene's young reference cycles (holding its arrays); a full collection costs 50-75 ms

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ fast read-back
    def _install_fast_readback(self) -> None:
        """Route pyrender's main-framebuffer read-back through :meth:`_fast_read` while :meth:`render` draws.

        Outside :meth:`render` (``self._pass`` None) pyrender behaves as shipped.
        """
        from OpenGL import GL

        self._gl = GL
        inner = self.renderer._renderer
        configure, read = inner._configure_forward_pass_viewport, inner._read_main_framebuffer

        def configure_viewport(flags):
            configure(flags)
            if self._pass == "seg":
                GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._instance_framebuffer())
            if self._pass is not None and self._scissor is not None:
                GL.glEnable(GL.GL_SCISSOR_TEST)  # the clear, the drawing and the blit stay inside
                GL.glScissor(*self._scissor)
            else:
                GL.glDisable(GL.GL_SCISSOR_TEST)

        def read_main_framebuffer(scene, flags):
            return read(scene, flags) if self._pass is None else self._fast_read()

        inner._configure_forward_pass_viewport = configure_viewport
        inner._read_main_framebuffer = read_main_framebuffer

    def _instance_framebuffer(self) -> int:
        """A single-sample framebuffer (RGBA8 + 24-bit depth) of the image size for the instance pass, made once."""
        if self._instance_fb is None:
            GL = self._gl
            w, h = self.image_size
            self._instance_rb = GL.glGenRenderbuffers(2)
            for rb, fmt in zip(self._instance_rb, (GL.GL_RGBA8, GL.GL_DEPTH_COMPONENT24)):
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, w, h)
            self._instance_fb = GL.glGenFramebuffers(1)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._instance_fb)
            GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._instance_rb[0])
            GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._instance_rb[1])
        return self._instance_fb

    def _fast_read(self):
        """Resolve the multisampled colour (as pyrender does) and read RGBA in OpenGL's row order; no depth.

        The instance pass is read from its own single-sample framebuffer, no
        resolve: pyrender draws that pass with
        ``GL_MULTISAMPLE`` disabled, so each pixel's four samples hold the
        value of its centre and the resolve returns it unchanged.
        """
        GL, inner = self._gl, self.renderer._renderer
        w, h = inner._main_fb_dims
        x, y, rw, rh = self._scissor if self._scissor is not None else (0, 0, w, h)
        if self._pass == "seg":
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._instance_fb)
        else:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, inner._main_fb)
            GL.glBlitFramebuffer(x, y, x + rw, y + rh, x, y, x + rw, y + rh, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, inner._main_fb)
        GL.glDisable(GL.GL_SCISSOR_TEST)
        buf = self._readback.get((rh, rw))
        if buf is None:
            if len(self._readback) > 4:
                self._readback.clear()
            buf = self._readback[(rh, rw)] = np.empty((rh, rw, 4), dtype=np.uint8)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 4)
        GL.glReadPixels(x, y, rw, rh, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, buf)
        return buf, None

    def vehicle_rect(self, camera: CameraModel, vehicles, margin: int = 2):
        """``(x, y, w, h)`` in OpenGL window coordinates holding every pixel a vehicle can cover, None when
        a vertex is not safely in front of the near plane (then the whole image), ``(0, 0, 0, 0)`` when
        no vehicle meets the image.

        A triangle covers only pixels whose centre lies in the convex hull of
        its projected vertices; pixel ``(u, v)`` of the camera model is
        OpenGL's window pixel ``(u, H - 1 - v)``.
        """
        w, h = self.image_size
        K, R, C = camera_intrinsics_pose(camera)
        pts = [part.mesh.vertices @ pose[:3, :3].T + pose[:3, 3] for parts, pose in vehicles for part in parts]
        if not pts:
            return 0, 0, 0, 0
        cam = (np.concatenate(pts) - C) @ R.T
        if not np.all(cam[:, 2] > 1.01 * self.znear):
            return None
        uv = cam @ K.T
        u, v = uv[:, 0] / uv[:, 2], uv[:, 1] / uv[:, 2]
        x0, x1 = max(0, int(np.floor(u.min())) - margin), min(w, int(np.ceil(u.max())) + margin + 1)
        r0, r1 = max(0, int(np.floor(v.min())) - margin), min(h, int(np.ceil(v.max())) + margin + 1)
        if x1 <= x0 or r1 <= r0:
            return 0, 0, 0, 0
        return x0, h - r1, x1 - x0, r1 - r0

    # ------------------------------------------------------------------ building
    def texture(self, name: str):
        if name not in self._textures:
            from .world import procedural_texture

            img = _TEXTURE_IMAGES.get(name)
            if img is None:  # fixed: textures never vary, so every renderer of the process shares the images
                img = _TEXTURE_IMAGES[name] = procedural_texture(name, np.random.default_rng(sum(map(ord, name))))
            sampler = self.pr.Sampler(magFilter=GL_LINEAR, minFilter=GL_LINEAR_MIPMAP_NEAREST, wrapS=GL_REPEAT,
                                      wrapT=GL_REPEAT)
            self._textures[name] = _mipmapped_texture_class(self.pr)(source=img, source_channels="RGB", sampler=sampler)
        return self._textures[name]

    def _mesh(self, positions, faces, normals, uv, color, texture, roughness, metallic, double_sided, shade=None,
              sheen=None):
        pr = self.pr
        colors = None
        if shade is not None:  # lambert: the lit colour per vertex, the material only carries the texture
            rgb = np.asarray(color, dtype=np.float32)[..., :3] * shade[:, None]  # one rgba, or one per vertex
            rgb = np.clip(rgb if sheen is None else rgb + sheen[:, None], 0.0, 1.0)
            colors = np.concatenate([rgb, np.ones((len(rgb), 1), dtype=np.float32)], 1)
            color = (1.0, 1.0, 1.0, 1.0)
        material = pr.MetallicRoughnessMaterial(baseColorFactor=np.asarray(color, dtype=np.float32),
                                                metallicFactor=float(metallic), roughnessFactor=float(roughness),
                                                baseColorTexture=self.texture(texture) if texture else None,
                                                doubleSided=double_sided)
        prim = pr.Primitive(positions=np.asarray(positions, dtype=np.float32), normals=np.asarray(normals, dtype=np.float32),
                            texcoord_0=None if uv is None else np.asarray(uv, dtype=np.float32), color_0=colors,
                            indices=np.asarray(faces, dtype=np.uint32), material=material)
        return pr.Mesh(primitives=[prim])

    def build_scene(self, camera: CameraModel, world, vehicles, light):
        """A pyrender scene: ``world`` (World), ``vehicles`` ([(parts, pose 4x4)]), ``light`` (dict).

        Drawing order: pyrender draws opaque nodes by decreasing distance of
        their pose to the camera, ties in set order (which varies between
        runs). Every node here gets a pose at a distinct distance (its
        vertices are shifted back by the same amount), in the order vehicles
        (nearest first), occluders, then the rest of the world in list order:
        near geometry first lets the depth test skip shading hidden pixels,
        and the pixels where coplanar surfaces meet far away come out the
        same in every run. With the lambert shading each vehicle is one node
        (its parts merged by :func:`merge_pieces`), with ``pbr`` one per part
        (each its own material).
        """
        pr = self.pr
        amb = light["ambient"]
        scene = pr.Scene(bg_color=np.zeros(4), ambient_light=np.array([amb, amb, amb, 1.0]))
        K, R, C = camera_intrinsics_pose(camera)
        items = []  # (kind, vehicle index or None, positions (world), faces, normals, uv, material args)
        order = np.argsort([np.linalg.norm(pose[:3, 3] - C) for _, pose in vehicles], kind="stable")
        for k in order:
            parts, pose = vehicles[k]
            pieces = []
            for part in parts:
                m = part.mesh
                # flat shading: one normal per face (smoothed normals put highlights in the middle of flat panels)
                positions = m.vertices[m.faces].reshape(-1, 3) @ pose[:3, :3].T + pose[:3, 3]
                normals = np.repeat(m.face_normals, 3, axis=0) @ pose[:3, :3].T
                pieces.append((positions, normals, (part.color, None, part.roughness, part.metallic, False),
                               (part.glow, part.gloss)))
            if self.merge_vehicles and self.shading == "lambert" and pieces:
                pieces = [merge_pieces(pieces)]
            for positions, normals, mat, lamp in pieces:
                faces = np.arange(len(positions)).reshape(-1, 3)
                items.append(("vehicle", int(k), positions, faces, normals, None, mat, lamp))
        surfaces = sorted(world.surfaces, key=lambda srf: not srf.occluder)  # stable: occluders first
        for srf in surfaces:
            items.append(("occluder" if srf.occluder else "world", None, srf.positions, srf.faces, srf.normals, srf.uv,
                          (srf.color, srf.texture, srf.roughness, srf.metallic, not srf.closed), (0.0, 0.0)))
        to_sun = sun_direction(light)
        sky, sheen_gain = float(light.get("sky", 0.0)), float(light.get("sheen", 0.0))
        vehicle_nodes = [[] for _ in vehicles]
        occluders = []
        n = len(items)
        for i, (kind, k, positions, faces, normals, uv, mat, (glow, gloss)) in enumerate(items):
            offset = C - np.array([0.0, 0.0, _ORDER_BASE + (n - i) * _ORDER_STEP])
            pose = np.eye(4)
            pose[:3, 3] = offset
            shade = sheen = None
            if self.shading == "lambert":
                lit = np.clip(np.asarray(normals) @ to_sun, 0.0, None) if mat[4] is False else np.abs(np.asarray(normals) @ to_sun)
                shade = amb + LAMBERT_GAIN * light["sun_intensity"] * lit
                if sky > 0:  # overcast sky: light from above, none from below
                    up = np.clip(np.asarray(normals)[:, 2], -1.0, 1.0)
                    shade = shade + sky * 0.5 * (1.0 + up)
                    if np.any(gloss > 0) and sheen_gain > 0:  # clear coat: upward faces mirror the bright sky
                        sheen = (sheen_gain * gloss * sky * np.clip(up, 0.0, None)).astype(np.float32)
                shade = np.maximum(shade, glow).astype(np.float32)  # lamps: lit whatever the light
            node = scene.add(self._mesh(positions - offset, faces, normals, uv, *mat, shade=shade, sheen=sheen), pose=pose)
            if kind == "vehicle":
                vehicle_nodes[k].append(node)
            elif kind == "occluder":
                occluders.append(node)
        cam = pr.IntrinsicsCamera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2] + 0.5, cy=K[1, 2] + 0.5, znear=self.znear, zfar=self.zfar)
        pose = np.eye(4)
        pose[:3, :3] = R.T @ np.diag([1.0, -1.0, -1.0])
        pose[:3, 3] = C
        scene.add(cam, pose=pose)
        z = to_sun
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        lp = np.eye(4)
        lp[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
        scene.add(pr.DirectionalLight(color=np.ones(3), intensity=light["sun_intensity"]), pose=lp)
        return scene, vehicle_nodes, occluders

    # ------------------------------------------------------------------ rendering
    def render(self, camera: CameraModel, world, vehicles, light, shadows: bool = False) -> RenderOutput:
        """Colour pass and instance (segmentation) pass of one frame."""
        if tuple(camera.image_size) != self.image_size:
            raise ValueError(f"camera image size {camera.image_size} != renderer size {self.image_size}")
        pr = self.pr
        scene, vehicle_nodes, occluders = self.build_scene(camera, world, vehicles, light)
        if shadows and self.shading != "pbr":
            raise ValueError("shadows need shading='pbr'")
        flags = pr.RenderFlags.RGBA | (pr.RenderFlags.FLAT if self.shading == "lambert" else 0)
        flags |= pr.RenderFlags.SHADOWS_DIRECTIONAL if shadows else 0
        seg_map = {node: (0, 0, 0) for node in occluders}
        for k, nodes in enumerate(vehicle_nodes, 1):
            for node in nodes:
                seg_map[node] = (k & 255, (k >> 8) & 255, 0)
        if self.fast:
            return self._render_fast(camera, scene, vehicles, flags, seg_map)
        rgba, depth = self.renderer.render(scene, flags=flags)
        if vehicle_nodes:
            seg, _ = self.renderer.render(scene, flags=pr.RenderFlags.SEG, seg_node_map=seg_map)
            instances = seg[..., 0].astype(np.uint16) + np.uint16(256) * seg[..., 1].astype(np.uint16)
        else:
            instances = np.zeros(self.image_size[::-1], dtype=np.uint16)
        # OSMesa returns RGB only: where nothing was drawn the depth buffer holds 0
        coverage = np.ascontiguousarray(rgba[..., 3]) if rgba.shape[-1] == 4 else np.where(depth > 0, 255, 0).astype(np.uint8)
        return RenderOutput(color=np.ascontiguousarray(rgba[..., :3]), alpha=coverage > 0, instances=instances, coverage=coverage)

    def _render_fast(self, camera: CameraModel, scene, vehicles, flags, seg_map) -> RenderOutput:
        """:meth:`render` through :meth:`_fast_read`: the same bytes as pyrender's read-back, without the depth.

        Fresh 1080p arrays cost more in page faults than the copies that fill
        them (2-8 ms each here), so the bottom-up RGBA is flipped into a buffer
        the renderer keeps, and only the outputs (colour, coverage, instances)
        are new arrays.
        """
        w, h = self.image_size
        try:
            self._pass, self._scissor = "color", None
            buf, _ = self.renderer.render(scene, flags=flags)
            rgba = cv2.flip(buf, 0, dst=self._flipped)  # OpenGL's rows run bottom up
            color, coverage = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB), cv2.extractChannel(rgba, 3)
            instances = np.zeros((h, w), dtype=np.uint16)
            rect = self.vehicle_rect(camera, vehicles) if vehicles else (0, 0, 0, 0)
            if rect is None or rect[2] * rect[3] > 0:
                self._pass, self._scissor = "seg", rect
                buf, _ = self.renderer.render(scene, flags=self.pr.RenderFlags.SEG, seg_node_map=seg_map)
                x, y, rw, rh = rect if rect is not None else (0, 0, w, h)
                # red + 256 green, as pyrender's seg image: the first little-endian uint16 of each RGBA pixel, rows flipped
                instances[h - y - rh:h - y, x:x + rw] = buf.view("<u2").reshape(rh, rw, 2)[::-1, :, 0]
        finally:
            self._pass, self._scissor = None, None
        return RenderOutput(color=color, alpha=coverage > 0, instances=instances, coverage=coverage)

"""The paper's roadside camera model (CenterLoc3D section 3.2), in metres and radians.

World frame: origin at the camera's foot on the road plane, z up, y along the
traffic flow, x to the right. The camera centre is (0, 0, h).

    K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]
    R = Rz_cam(roll) . Rx(tilt + pi/2) . Rz(pan)
    P = K R [I | (0, 0, -h)]

``roll`` turns the image about the optical axis (``Rz_cam(r) = [[cos r, -sin r, 0],
[sin r, cos r, 0], [0, 0, 1]]`` in camera coordinates); the paper has roll 0.
Pixel convention: OpenCV's (integer coordinates at pixel centres), principal
point by default at the image centre ``(w / 2, h / 2)`` as in the official code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .projection import backproject_points, project_points

BRNO_ROAD_PLANE_OFFSET = 10.0  # the constant term of BrnoCompSpeed's road plane [n, 10]


def _check_finite(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"camera field '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"camera field '{name}' must be finite, got {value}")
    return value


def rotation_matrix(tilt: float, pan: float, roll: float = 0.0) -> np.ndarray:
    """World-to-camera rotation ``(3, 3)`` of the paper, with an optional roll about the optical axis."""
    cf, sf, ct, st = math.cos(tilt), math.sin(tilt), math.cos(pan), math.sin(pan)
    R = np.array([[ct, -st, 0.0], [-sf * st, -sf * ct, -cf], [cf * st, cf * ct, -sf]])
    if roll:
        cr, sr = math.cos(roll), math.sin(roll)
        R = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]]) @ R
    return R


def angles_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_matrix`: ``(tilt, pan, roll)`` in radians."""
    tilt = math.asin(float(np.clip(-R[2, 2], -1.0, 1.0)))
    pan = math.atan2(R[2, 0], R[2, 1])
    roll_rot = R @ rotation_matrix(tilt, pan).T
    roll = math.atan2(roll_rot[1, 0], roll_rot[0, 0])
    return tilt, pan, roll


def road_vanishing_point_angles(vanishing_point, focal: float, principal_point, roll: float = 0.0) -> tuple[float, float]:
    """``(tilt, pan)`` (rad) of the camera whose road vanishing point (direction +y) is ``vanishing_point``.

    Args:
        vanishing_point: ``(2,)`` pixels.
        focal: focal length (px), > 0.
        principal_point: ``(2,)`` pixels.
        roll: the camera's roll (rad); it is undone first.

    With ``(u0, v0)`` the vanishing point relative to the principal point (roll
    undone), the camera model gives ``u0 = -f tan(pan) / cos(tilt)`` and
    ``v0 = -f tan(tilt)``, hence ``tilt = atan(-v0 / f)`` and
    ``pan = atan(-u0 cos(tilt) / f)``. A point at or below the principal
    point (``v0 >= 0``) gives ``tilt <= 0``: a camera that does not look down.
    """
    d = np.asarray(vanishing_point, dtype=np.float64).reshape(2) - np.asarray(principal_point, dtype=np.float64).reshape(2)
    u0, v0 = d
    if roll:
        cr, sr = math.cos(roll), math.sin(roll)
        u0, v0 = cr * d[0] + sr * d[1], -sr * d[0] + cr * d[1]  # the roll undone
    tilt = math.atan(-v0 / focal)
    pan = math.atan(-u0 * math.cos(tilt) / focal)
    return tilt, pan


#: the fields that define a paper-form camera (the arguments of ``CameraModel(...)``)
CAMERA_PARAMETERS = ("focal", "tilt", "pan", "height", "image_size", "principal_point", "roll")


@dataclass(frozen=True)
class CameraModel:
    """A calibrated roadside camera.

    Build it from the paper's parameters ``CameraModel(focal, tilt, pan, height,
    image_size)``, from any 3x4 matrix (:meth:`from_matrix`) or from
    BrnoCompSpeed's vanishing points (:meth:`from_vanishing_points`).

    Attributes:
        focal: focal length (px), ``None`` for a general matrix.
        tilt: downward tilt (rad, ``0 < tilt < pi/2`` looks down), or ``None``.
        pan: pan (rad), or ``None``.
        height: camera height above the road (m), or ``None``.
        image_size: ``(width, height)`` in pixels.
        principal_point: ``(cx, cy)`` in pixels.
        roll: roll about the optical axis (rad), or ``None``.
        P: ``(3, 4)`` world-to-image matrix (float64).
    """

    focal: float | None
    tilt: float | None
    pan: float | None
    height: float | None
    image_size: tuple[int, int]
    principal_point: tuple[float, float] | None = None
    roll: float | None = 0.0
    P: np.ndarray = field(default=None, repr=False, compare=False)

    def __init__(self, focal, tilt, pan, height, image_size, principal_point=None, roll=0.0, *, _matrix=None):
        size = _image_size(image_size)
        if _matrix is None:
            focal = _check_finite("focal", focal)
            tilt = _check_finite("tilt", tilt)
            pan = _check_finite("pan", pan)
            height = _check_finite("height", height)
            roll = _check_finite("roll", roll)
            if focal <= 0:
                raise ValueError(f"camera field 'focal' must be > 0 px, got {focal}")
            if height <= 0:
                raise ValueError(f"camera field 'height' must be > 0 m, got {height}")
            if abs(tilt) >= math.pi / 2:
                raise ValueError(f"camera field 'tilt' must satisfy |tilt| < pi/2 rad, got {tilt}")
        if principal_point is None:
            principal_point = (size[0] / 2.0, size[1] / 2.0)
        cx = _check_finite("principal_point[0]", principal_point[0])
        cy = _check_finite("principal_point[1]", principal_point[1])
        if _matrix is None:
            K = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
            Rt = np.hstack([rotation_matrix(tilt, pan, roll), np.zeros((3, 1))])
            Rt[:, 3] = -Rt[:, 2] * height
            P = K @ Rt
        else:
            P = _matrix
        P.setflags(write=False)
        object.__setattr__(self, "focal", focal)
        object.__setattr__(self, "tilt", tilt)
        object.__setattr__(self, "pan", pan)
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "image_size", size)
        object.__setattr__(self, "principal_point", (cx, cy))
        object.__setattr__(self, "roll", roll)
        object.__setattr__(self, "P", P)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_matrix(cls, P, image_size, tol: float = 1e-6) -> "CameraModel":
        """Wrap any ``(3, 4)`` world-to-image matrix.

        When the matrix has the paper's form (square pixels, no skew, centre on
        the world z axis above the road) its parameters are recovered to
        relative precision ``tol``; otherwise ``focal``, ``tilt``, ``pan``,
        ``height`` and ``roll`` are ``None`` and only the matrix is used.
        """
        P = np.array(P, dtype=np.float64)
        if P.shape != (3, 4):
            raise ValueError(f"projection matrix must be 3x4, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise ValueError("projection matrix has non-finite entries")
        M = P[:, :3]
        if abs(np.linalg.det(M)) < 1e-12 * np.abs(M).max() ** 3:
            raise ValueError("projection matrix is singular (its left 3x3 block has no inverse)")
        params = _paper_parameters(P, tol)
        if params is not None:
            focal, tilt, pan, height, pp, roll = params
            return cls(focal, tilt, pan, height, image_size, pp, roll, _matrix=P)
        pp = None
        return cls(None, None, None, None, image_size, pp, None, _matrix=P)

    @classmethod
    def from_vanishing_points(cls, vp1, vp2, pp, scale, image_size) -> "CameraModel":
        """The camera of BrnoCompSpeed's calibration form.

        BrnoCompSpeed describes a camera by the road vanishing point ``vp1``
        (direction of travel), the perpendicular one ``vp2``, the principal
        point ``pp`` (pixels) and ``scale`` (metres per unit of its road plane,
        is ``n.X + 10 = 0`` with ``n`` the unit road normal ``(vp1-pp, f) x (vp2-pp, f)``,
        in pixel units with the camera centre at ``(pp, 0)``). ``f = sqrt(-(vp1-pp).(vp2-pp))``. The result has the
        paper's world frame with ``+y`` toward ``vp1`` (roll allowed), and its
        ground distances equal BrnoCompSpeed's.
        """
        vp1, vp2, pp = (np.asarray(a, dtype=np.float64).reshape(-1)[:2] for a in (vp1, vp2, pp))
        for name, a in (("vp1", vp1), ("vp2", vp2), ("pp", pp)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"vanishing-point calibration field '{name}' must be finite, got {a}")
        scale = _check_finite("scale", scale)
        if scale <= 0:
            raise ValueError(f"vanishing-point calibration field 'scale' must be > 0, got {scale}")
        f2 = -float(np.dot(vp1 - pp, vp2 - pp))
        if f2 <= 0:
            raise ValueError("vanishing points vp1 and vp2 are not orthogonal for any focal: -(vp1-pp).(vp2-pp) must be > 0")
        f = math.sqrt(f2)
        d1 = np.append(vp1 - pp, f)
        d2 = np.append(vp2 - pp, f)
        up = np.cross(d1, d2)
        up /= np.linalg.norm(up)
        if up[1] > 0:  # image y points down: the road normal toward the sky has negative y
            up = -up
        ey = d1 / np.linalg.norm(d1)
        ex = np.cross(ey, up)
        R = np.stack([ex, ey, up], axis=1)  # columns: world axes in camera coordinates
        tilt, pan, roll = angles_from_rotation(R)
        # BrnoCompSpeed's road plane is n.X + 10 = 0 in a frame whose origin is the image
        # corner, the camera centre being at (pp, 0): the height is its distance to that plane.
        n = up if up[2] >= 0 else -up
        height = scale * abs(float(np.dot(n, np.append(pp, 0.0))) + BRNO_ROAD_PLANE_OFFSET)
        return cls(f, tilt, pan, height, image_size, tuple(pp), roll)

    @classmethod
    def from_road_vanishing_point(cls, vanishing_point, focal: float, height: float, image_size,
                                  principal_point=None, roll: float = 0.0) -> "CameraModel":
        """The camera of ``focal`` (px), ``height`` (m) and ``roll`` (rad) whose road vanishing point is ``vanishing_point``.

        ``vanishing_point`` is ``(2,)`` pixels; tilt and pan follow from it
        (:func:`road_vanishing_point_angles`). ``principal_point`` defaults to
        the image centre. Invalid fields raise ValueError as the constructor does.
        """
        size = _image_size(image_size)
        pp = (size[0] / 2.0, size[1] / 2.0) if principal_point is None else principal_point
        tilt, pan = road_vanishing_point_angles(vanishing_point, _check_finite("focal", focal), pp, roll)
        return cls(focal, tilt, pan, height, size, pp, roll)

    def replace(self, **changes) -> "CameraModel":
        """A copy of this paper-form camera with some fields changed, e.g. ``camera.replace(height=7.5)``.

        Keys: ``focal, tilt, pan, height, image_size, principal_point, roll``
        (units as in the constructor). The principal point is kept as it is
        when only ``image_size`` changes. Raises ValueError for an unknown key,
        an invalid value, or a camera that wraps a general matrix.
        """
        self._require_parameters("replace")
        unknown = sorted(set(changes) - set(CAMERA_PARAMETERS))
        if unknown:
            raise ValueError(f"CameraModel.replace: unknown field(s) {', '.join(unknown)} (known: {', '.join(CAMERA_PARAMETERS)})")
        fields = {name: getattr(self, name) for name in CAMERA_PARAMETERS}
        fields.update(changes)
        return CameraModel(**fields)

    def scaled(self, scale: float) -> "CameraModel":
        """The camera of this camera's image resized by ``scale`` (> 0) in both axes, image size rounded.

        Pixel centres map as OpenCV's area resize maps them: ``u' = s (u + 0.5) - 0.5``.
        A paper-form camera stays paper-form (focal and principal point scaled,
        angles and height kept); a general matrix is transformed.
        """
        s = _check_finite("scale", scale)
        if s <= 0:
            raise ValueError(f"camera scale must be > 0, got {s}")
        size = (max(1, int(round(self.image_size[0] * s))), max(1, int(round(self.image_size[1] * s))))
        if self.has_parameters:
            cx, cy = self.principal_point
            return self.replace(focal=self.focal * s, principal_point=(s * (cx + 0.5) - 0.5, s * (cy + 0.5) - 0.5),
                                image_size=size)
        A = np.array([[s, 0.0, 0.5 * s - 0.5], [0.0, s, 0.5 * s - 0.5], [0.0, 0.0, 1.0]])
        return self.transformed(A, size)

    # ------------------------------------------------------------------ geometry
    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` intrinsic matrix (paper-form cameras only)."""
        self._require_parameters("K")
        cx, cy = self.principal_point
        return np.array([[self.focal, 0.0, cx], [0.0, self.focal, cy], [0.0, 0.0, 1.0]])

    @property
    def R(self) -> np.ndarray:
        """``(3, 3)`` world-to-camera rotation (paper-form cameras only)."""
        self._require_parameters("R")
        return rotation_matrix(self.tilt, self.pan, self.roll)

    @property
    def center(self) -> np.ndarray:
        """``(3,)`` camera centre in world coordinates (m): the null vector of ``P``."""
        return -np.linalg.solve(self.P[:, :3], self.P[:, 3])

    def project(self, points) -> np.ndarray:
        """World points ``(N, 3)`` (m) to pixels ``(N, 2)``; points behind the camera raise ValueError."""
        pts = _as_points(points, 3, "points")
        uv, s = project_points(self.P, pts, return_depth=True)
        if np.any(s * self._depth_sign <= 0):
            raise ValueError("project: some points are behind the camera (depth <= 0)")
        return uv

    def backproject(self, uv, z=0.0, return_mask: bool = False):
        """Pixels ``(N, 2)`` to world points ``(N, 3)`` on the plane at height ``z`` (scalar or ``(N,)``, m).

        A pixel at or above the horizon of that plane has no solution in front
        of the camera: it raises ValueError, or with ``return_mask=True`` its
        row is NaN and the returned ``(N,)`` boolean mask is False there.
        """
        pix = _as_points(uv, 2, "uv")
        z = np.asarray(z, dtype=np.float64)
        if not np.all(np.isfinite(z)):
            raise ValueError("backproject: z must be finite")
        with np.errstate(divide="ignore", invalid="ignore"):
            world, s = backproject_points(self.P, pix, z, return_depth=True)
        valid = np.isfinite(world).all(-1) & (s * self._depth_sign > 0)
        if return_mask:
            world = np.where(valid[:, None], world, np.nan)
            return world, valid
        if not np.all(valid):
            bad = np.flatnonzero(~valid)[:5].tolist()
            raise ValueError(f"backproject: pixels {bad} are at or above the horizon of the plane z={z.ravel()[:1].tolist()}")
        return world

    def vanishing_point(self, direction=(0.0, 1.0, 0.0)) -> np.ndarray:
        """Image of the point at infinity in ``direction`` (default: the road, +y); ``(2,)`` pixels, may be ±inf."""
        h = self.P[:, :3] @ np.asarray(direction, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(h[2] != 0, h[:2] / h[2], np.copysign(np.inf, h[:2]))

    def horizon(self) -> np.ndarray:
        """The horizon line ``(a, b, c)`` with ``a u + b v + c = 0`` (image of the road plane's line at infinity)."""
        line = np.cross(self.P[:, :3] @ [1.0, 0.0, 0.0], self.P[:, :3] @ [0.0, 1.0, 0.0])
        return line / np.linalg.norm(line[:2])

    def to_vanishing_points(self) -> dict:
        """BrnoCompSpeed's form: ``{"vp1", "vp2", "pp", "scale"}`` (vp2 may be ±inf at pan 0)."""
        self._require_parameters("to_vanishing_points")
        return {
            "vp1": self.vanishing_point((0.0, 1.0, 0.0)),
            "vp2": self.vanishing_point((1.0, 0.0, 0.0)),
            "pp": np.asarray(self.principal_point, dtype=np.float64),
            "scale": self.height / abs(float(np.dot(self._road_normal_brno(), np.append(self.principal_point, 0.0))) + BRNO_ROAD_PLANE_OFFSET),
        }

    def _road_normal_brno(self) -> np.ndarray:
        """Unit road normal in camera coordinates, oriented as BrnoCompSpeed does (positive z)."""
        n = self.R[:, 2]
        return n if n[2] >= 0 else -n

    def transformed(self, A, image_size=None) -> "CameraModel":
        """The camera of the image warped by the ``(3, 3)`` pixel transform ``A`` (``P -> A P``)."""
        return CameraModel.from_matrix(np.asarray(A, dtype=np.float64) @ self.P, image_size or self.image_size)

    @property
    def has_parameters(self) -> bool:
        """True when focal, tilt, pan and height are known (a paper-form camera)."""
        return self.focal is not None

    def __repr__(self) -> str:
        if not self.has_parameters:
            return f"CameraModel.from_matrix(image_size={self.image_size})"
        return (f"CameraModel(focal={self.focal:.3f}, tilt={self.tilt:.6f}, pan={self.pan:.6f}, "
                f"height={self.height:.4f}, image_size={self.image_size}, principal_point={self.principal_point}, roll={self.roll:.6f})")

    # ------------------------------------------------------------------ helpers
    @property
    def _depth_sign(self) -> float:
        return 1.0 if np.linalg.det(self.P[:, :3]) > 0 else -1.0

    def _require_parameters(self, what: str) -> None:
        if not self.has_parameters:
            raise ValueError(f"{what} needs a paper-form camera; this one wraps a general matrix")


def _image_size(image_size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in image_size)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"camera field 'image_size' must be (width, height), got {image_size!r}") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"camera field 'image_size' must be positive, got {image_size!r}")
    return w, h


def _as_points(a, dim: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == dim:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a


def _paper_parameters(P: np.ndarray, tol: float):
    """``(focal, tilt, pan, height, pp, roll)`` when ``P`` has the paper's form, else None."""
    from scipy.linalg import rq

    M = P[:, :3]
    K, R = rq(M)
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    if np.linalg.det(R) < 0:
        K, R = -K, -R
    K = K / K[2, 2]
    f = 0.5 * (K[0, 0] + K[1, 1])
    if f <= 0 or abs(K[0, 0] - K[1, 1]) > tol * f or abs(K[0, 1]) > tol * f:
        return None
    C = -np.linalg.solve(M, P[:, 3])
    if C[2] <= 0 or np.hypot(C[0], C[1]) > tol * C[2]:
        return None
    tilt, pan, roll = angles_from_rotation(R)
    if abs(tilt) >= math.pi / 2:
        return None
    return float(f), tilt, pan, float(C[2]), (float(K[0, 2]), float(K[1, 2])), roll


def as_camera(camera_or_matrix, image_size: Sequence[int] | None = None) -> CameraModel:
    """Accept a :class:`CameraModel` or a ``(3, 4)`` matrix."""
    if isinstance(camera_or_matrix, CameraModel):
        return camera_or_matrix
    return CameraModel.from_matrix(camera_or_matrix, image_size or (1, 1))

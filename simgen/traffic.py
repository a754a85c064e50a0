"""Traffic sampler: which vehicles a frame shows, where, and how they are turned.

World frame (docs/architecture.md, "One camera model"): z up, y along the road, x to the right,
metres; camera at ``(0, 0, h)``. A frame's traffic is drawn from one
``np.random.Generator`` only, so the same generator state gives the same list;
:func:`frame_rng` makes frame ``i`` of a run depend only on ``(seed, i)``.

Placement, per frame:

1. ``n = round(traffic.vehicles)`` vehicles and a congestion ``c`` in [0, 1];
2. per vehicle: type (``traffic.mix``), dimensions (the size priors, times the
   ``size_scale`` of the lane's carriageway and, with ``traffic.size_jitter`` j > 0,
   one factor ``U(1 - j, 1 + j)`` on all three, drawn last), a lane
   (uniform over ``road.lane_centers()``), a yaw deviation ``N(0, yaw_std)``, a
   lateral offset ``N(0, lateral_std)`` and a gap ``U(min_gap, min_gap + (1 - c) * 60)`` m
   to the vehicle before it in its lane;
3. the yaw deviation is clipped so that the turned footprint fits the lane
   width, the lateral offset so that it stays inside the lane (a vehicle wider
   than its lane is skipped);
4. each lane's vehicles form a queue, consecutive footprints ``gap`` apart along
   y; a queue shorter than the region is placed uniformly inside it, a longer
   one shows a uniformly chosen window of itself;
5. kept: vehicles whose centre y lies in the region, that overlap no other,
   whose 8 vertices are all in front of the camera and whose projected box
   meets the image, and, with a road mask (``background.road_mask``), whose
   base point (vertex 1) and bottom-face centre project onto road pixels
   (:func:`on_road`). Fewer than ``n`` may remain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from centerloc3d.geometry import box_corners_bev, box_vertices, perspective_from_center, project_points
from centerloc3d.geometry.polygons import convex_hull_2d, convex_polygons_intersect  # noqa: F401  (also exported here)
from vehicle_meshes.types import check_vehicle_type, sample_dims, sample_type

MAX_FREE_GAP = 60.0  # m: gap range above min_gap at congestion 0


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of frame ``index`` of a run with ``seed``: depends only on ``(seed, index)``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


@dataclass(frozen=True)
class Vehicle:
    """One vehicle of a frame.

    Attributes:
        type: ``'Car'``, ``'Truck'`` or ``'Bus'``.
        center: ``(3,)`` box centre (m), ``z = h / 2`` on the road.
        dims: ``(3,)`` ``(l, w, h)`` (m).
        yaw: rad about +z; 0 heads along +y, positive turns counter-clockwise seen
            from above; a vehicle driving toward the camera has ``yaw = pi + deviation``.
        lane: index into ``scene.road.lane_centers()``.
        direction: +1 drives away (+y), -1 toward the camera (-y).
    """

    type: str
    center: np.ndarray
    dims: np.ndarray
    yaw: float
    lane: int
    direction: int

    def __post_init__(self):
        check_vehicle_type(self.type)
        for name in ("center", "dims"):
            a = np.array(getattr(self, name), dtype=np.float64)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ValueError(f"Vehicle.{name} must be a finite (3,) array, got shape {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if np.any(self.dims <= 0):
            raise ValueError(f"Vehicle.dims must be > 0, got {self.dims.tolist()}")
        if self.direction not in (1, -1):
            raise ValueError(f"Vehicle.direction must be +1 or -1, got {self.direction!r}")
        object.__setattr__(self, "yaw", float(self.yaw))

    def __eq__(self, other):
        if not isinstance(other, Vehicle):
            return NotImplemented
        return (self.type, self.yaw, self.lane, self.direction) == (other.type, other.yaw, other.lane, other.direction) \
            and np.array_equal(self.center, other.center) and np.array_equal(self.dims, other.dims)

    def __hash__(self):
        return hash((self.type, tuple(self.center), tuple(self.dims), self.yaw, self.lane, self.direction))

    @property
    def box(self) -> np.ndarray:
        """``(7,)`` ``(x, y, z_centre, l, w, h, yaw)`` (m, rad)."""
        return np.concatenate([self.center, self.dims, [self.yaw]])

    def vertices(self, perspective=None) -> np.ndarray:
        """``(8, 3)`` box vertices (m) in the official order (see :func:`centerloc3d.geometry.box_vertices`)."""
        return box_vertices(self.center, self.dims, self.yaw, perspective)

    def footprint(self) -> np.ndarray:
        """``(4, 2)`` ground rectangle corners (m), counter-clockwise seen from above (:func:`box_corners_bev`)."""
        return box_corners_bev(self.box[None])[0]


def vehicle_vertices(vehicles, perspective=None) -> np.ndarray:
    """``(N, 8, 3)`` box vertices (m) of ``N`` vehicles in the official order, in one call
    (:func:`centerloc3d.geometry.box_vertices`; ``perspective`` None: from each centre)."""
    if not len(vehicles):
        return np.zeros((0, 8, 3))
    return box_vertices(np.array([v.center for v in vehicles], dtype=np.float64),
                        np.array([v.dims for v in vehicles], dtype=np.float64),
                        np.array([v.yaw for v in vehicles], dtype=np.float64), perspective)


def _half_extents(length: float, width: float, yaw: float) -> tuple[float, float]:
    """Half extents (m) along x and y of the turned footprint."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return width / 2 * c + length / 2 * s, length / 2 * c + width / 2 * s


def footprints_overlap(a, b, tol: float = 1e-9) -> bool:
    """Whether two footprints ``(4, 2)`` (m) overlap by more than ``tol`` m (touching is not overlapping)."""
    return convex_polygons_intersect(a, b, tol)


def in_view(camera, vertices) -> bool:
    """Whether a box's ``(8, 3)`` vertices (m) are all in front of ``camera`` and its projection meets the image.

    The image is ``[0, width] x [0, height]`` pixels; the projected box is the
    convex hull of the 8 projected vertices.
    """
    P = np.asarray(camera.P, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    uv, depth = project_points(P, v, return_depth=True)
    if not np.all(depth * np.sign(np.linalg.det(P[:, :3])) > 0):
        return False
    w, h = camera.image_size
    u, v = uv[:, 0], uv[:, 1]
    if np.any((u > 0) & (u < w) & (v > 0) & (v < h)):  # a vertex strictly inside: the hull overlaps the image
        return True
    if u.max() <= 0 or u.min() >= w or v.max() <= 0 or v.min() >= h:  # bounding boxes apart (or touching)
        return False
    image = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    hull = convex_hull_2d(uv)
    if len(hull) < 3:
        return bool(np.any((uv[:, 0] >= 0) & (uv[:, 0] <= w) & (uv[:, 1] >= 0) & (uv[:, 1] <= h)))
    return convex_polygons_intersect(hull, image, tol=0.0)


def on_road(camera, vehicle: "Vehicle", road_mask: np.ndarray) -> bool:
    """Whether ``vehicle``'s base point and bottom-face centre both project onto road pixels of ``road_mask``.

    Args:
        camera: the frame's camera (``.P``).
        vehicle: a :class:`Vehicle`; its base point is vertex 1 of the official
            order for the perspective its labels get (:func:`perspective_from_center`).
        road_mask: ``(H, W)`` bool, True = road. A point projects onto the pixel
            whose centre is nearest (pixel centres at integer coordinates); a point
            behind the camera or outside the image is off the road.
    """
    base = vehicle.vertices(str(perspective_from_center(vehicle.center)))[1]
    bottom = np.array([vehicle.center[0], vehicle.center[1], 0.0])
    uv, depth = project_points(np.asarray(camera.P, dtype=np.float64), np.stack([base, bottom]), return_depth=True)
    if not np.all(depth * np.sign(np.linalg.det(np.asarray(camera.P)[:, :3])) > 0):
        return False
    h, w = road_mask.shape
    cols, rows = np.floor(uv[:, 0] + 0.5).astype(np.int64), np.floor(uv[:, 1] + 0.5).astype(np.int64)
    if np.any((cols < 0) | (cols >= w) | (rows < 0) | (rows >= h)):
        return False
    return bool(np.all(road_mask[rows, cols]))


def max_yaw_deviation(length: float, width: float, lane_width: float) -> float:
    """Largest ``|yaw deviation|`` (rad) for which the footprint's x extent fits ``lane_width``; < 0 if none does."""
    half_diag = math.hypot(length / 2, width / 2)
    phi = math.atan2(width / 2, length / 2)
    return math.asin(min(1.0, lane_width / 2 / half_diag)) - phi


def _draft(traffic, lanes, lane_widths, c, rng, size_scales):
    """One vehicle's random attributes (a fixed number of draws) and its fitted yaw / lateral offset, or None.
    ``lane_widths``: the width (m) of each lane; ``size_scales``: the factor on the sampled dimensions of each lane
    (x 1.0 is exact: unscaled lanes' draws are unchanged). ``traffic.size_jitter`` > 0 adds one draw after the
    others (a factor on all three dimensions); at 0 nothing is drawn, so the draws are those of a scene without it."""
    vtype = sample_type(traffic.mix, rng)
    dims = sample_dims(vtype, rng)
    lane = int(rng.integers(len(lanes)))
    dims = dims * size_scales[lane]
    yaw_z, lat_z, gap_u = rng.normal(), rng.normal(), rng.uniform()
    if traffic.size_jitter > 0:
        dims = dims * rng.uniform(1.0 - traffic.size_jitter, 1.0 + traffic.size_jitter)
    length, width = float(dims[0]), float(dims[1])
    lane_width = lane_widths[lane]
    limit = max_yaw_deviation(length, width, lane_width)
    if limit < 0:
        return None
    deviation = float(np.clip(yaw_z * traffic.yaw_std, -limit, limit)) * (1 - 1e-9)
    x_lane, direction = lanes[lane]
    yaw = (0.0 if direction > 0 else math.pi) + deviation
    ex, ey = _half_extents(length, width, yaw)
    room = max(lane_width / 2 - ex, 0.0)
    lateral = float(np.clip(lat_z * traffic.lateral_std, -room, room))
    gap = traffic.min_gap + gap_u * (1.0 - c) * MAX_FREE_GAP
    return dict(type=vtype, dims=dims, lane=lane, direction=direction, yaw=yaw, x=x_lane + lateral, half_y=ey, gap=gap)


def _queue_positions(drafts, y0: float, y1: float, u: float) -> list[float]:
    """Centre y (m) of each vehicle of one lane's queue, from ``u`` in [0, 1) placing it in ``[y0, y1]``."""
    ys = [0.0]
    for prev, cur in zip(drafts, drafts[1:]):
        ys.append(ys[-1] + prev["half_y"] + cur["gap"] + cur["half_y"])
    span, room = ys[-1], y1 - y0
    start = y0 + u * (room - span) if span <= room else y0 - u * (span - room)
    return [start + y for y in ys]


def parked_vehicles(scene) -> list[Vehicle]:
    """The scene's ``background.parked`` vehicles (standing in the plate): yaw 0, ``lane`` -1, ``direction`` +1 (a
    box: which way it faces is not modelled)."""
    return [Vehicle(p.type, np.array([p.center[0], p.center[1], p.dims[2] / 2]), np.array(p.dims, dtype=np.float64),
                    0.0, -1, 1) for p in scene.background.parked]


def sample_traffic(scene, camera, rng: np.random.Generator, road_mask: np.ndarray | None = None) -> list[Vehicle]:
    """The vehicles of one frame of ``scene`` seen by ``camera``, drawn from ``rng`` only.

    Args:
        scene: a :class:`centerloc3d.scene.SceneConfig` (its ``road``, ``traffic``, region).
        camera: the :class:`centerloc3d.geometry.CameraModel` (``.P``, ``.image_size``).
        rng: the frame's generator (see :func:`frame_rng`).
        road_mask: ``(H, W)`` bool (True = road) or None; with it only vehicles
            :func:`on_road` are kept (the draws from ``rng`` do not change).

    Returns:
        Vehicles sorted by lane then y; at most ``round(traffic.vehicles)`` of
        them (those that do not fit, also beside the scene's parked vehicles, or are out of view are skipped).
        The parked vehicles themselves are not among them (:func:`parked_vehicles`).
    """
    traffic, road = scene.traffic, scene.road
    n = int(math.floor(traffic.vehicles.sample(rng) + 0.5))
    c = float(np.clip(traffic.congestion.sample(rng), 0.0, 1.0))
    lanes = road.lane_centers()
    _, _, y0, y1 = scene.region_bounds(camera)
    scales, widths = road.lane_size_scales(), road.lane_widths()
    drafts = [_draft(traffic, lanes, widths, c, rng, scales) for _ in range(n)]
    placements = rng.uniform(size=len(lanes))
    candidates: list[Vehicle] = []
    for lane in range(len(lanes)):
        queue = [d for d in drafts if d is not None and d["lane"] == lane]
        if not queue:
            continue
        for d, y in zip(queue, _queue_positions(queue, y0, y1, float(placements[lane]))):
            if y0 <= y <= y1:
                candidates.append(Vehicle(d["type"], np.array([d["x"], y, d["dims"][2] / 2]), d["dims"], d["yaw"],
                                          lane, d["direction"]))
    if not candidates:
        return []
    kept: list[Vehicle] = []
    parked = parked_vehicles(scene)
    for vehicle, corners in zip(candidates, vehicle_vertices(candidates)):
        if road_mask is not None and not on_road(camera, vehicle, road_mask):
            continue
        if _fits(vehicle, kept + parked) and in_view(camera, corners):
            kept.append(vehicle)
    return kept


def _fits(vehicle: Vehicle, others: list[Vehicle]) -> bool:
    """No overlap of ``vehicle``'s footprint with any of ``others`` (a safety net: placement already avoids it)."""
    fp = vehicle.footprint()
    for other in others:
        if abs(other.center[1] - vehicle.center[1]) > (other.dims[0] + vehicle.dims[0]) / 2 + other.dims[1] + vehicle.dims[1]:
            continue
        if footprints_overlap(fp, other.footprint()):
            return False
    return True

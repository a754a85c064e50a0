"""Scene configs (``scenes/*.yaml``): one schema for the camera, the road, the traffic and the look.

A scene is what the generator renders and what prediction can take its
camera from. Loading refuses unknown keys, wrong types and impossible values
(focal <= 0, lanes < 1, a region the camera cannot see) with one line naming
the file and the key. Angles of the camera are radians, lengths metres;
appearance angles are degrees. ``[low, high]`` ranges are sampled per frame.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .constants import CLASS_NAMES, VEHICLE_STYLES
from .config_schema import ConfigError, Range, build, load_yaml, spec
from .geometry import CameraModel

VEHICLE_TYPES = CLASS_NAMES  # the name this module has always exported


@dataclass(frozen=True)
class CameraSection:
    """The camera: the paper's parameters, or ``calib_file`` (official XML / BrnoCompSpeed JSON, relative to the scene file)."""

    image_size: tuple[int, ...] = field(metadata=spec(gt=0, length=2))
    focal: float | None = field(default=None, metadata=spec(gt=0, doc="px"))
    tilt: float | None = field(default=None, metadata=spec(gt=-math.pi / 2, lt=math.pi / 2, doc="rad, > 0 looks down"))
    pan: float | None = field(default=None, metadata=spec(gt=-math.pi / 2, lt=math.pi / 2, doc="rad"))
    height: float | None = field(default=None, metadata=spec(gt=0, doc="m"))
    principal_point: tuple[float, ...] | None = field(default=None, metadata=spec(length=2))
    roll: float = field(default=0.0, metadata=spec(gt=-math.pi / 4, lt=math.pi / 4))
    calib_file: str | None = None
    render_scale: float = field(default=1.0, metadata=spec(gt=0, le=1, doc=(
        "frames are rendered at image_size x render_scale with the camera scaled to them (pixel centres kept: "
        "u' = s (u + 0.5) - 0.5), the plate and road mask resized; 0.5 renders a 1920x1080 view 4x faster")))

    def check(self):
        given = [k for k in ("focal", "tilt", "pan", "height") if getattr(self, k) is not None]
        if self.calib_file is None and len(given) != 4:
            missing = sorted({"focal", "tilt", "pan", "height"} - set(given))
            raise ValueError(f"give focal, tilt, pan and height, or calib_file (missing: {', '.join(missing)})")
        if self.calib_file is not None and given:
            raise ValueError(f"give either calib_file or the parameters ({', '.join(given)}), not both")


@dataclass(frozen=True)
class RegionSection:
    """The region of interest ``D_r`` on the road (paper section 5.2)."""

    along: float = field(metadata=spec(gt=0, doc="D_ry, m along the road"))
    across: float = field(metadata=spec(gt=0, doc="D_rx, m across the road"))
    start: float | None = field(default=None, metadata=spec(ge=0, doc="y of the near edge (m); default: where the image bottom meets the road"))
    center_x: float | None = field(default=None, metadata=spec(doc="x of the region's centre line (m); default: the road's centre"))


@dataclass(frozen=True)
class Carriageway:
    """Lanes with one direction of travel. ``offset`` is the x (m) of its left edge seen from the camera.

    ``lane_width``: the width of its lanes (m), or None for the road's ``lane_width``. For a real camera whose
    calibration measures one carriageway's lanes narrower than the other's (scenes/A_real.yaml), each carriageway's
    lanes can then lie on its own markings.

    ``size_scale``: the vehicles of this carriageway are drawn from the size priors times this factor. For a real
    camera whose calibration shrinks one side of the road (its lanes measure narrower than they are), vehicles
    there look smaller in the image than their true size says, and labels made on it (by eye or by fitting boxes
    to the image) are smaller too: the synthetic vehicles then look, and are labelled, as the real ones appear.
    """

    lanes: int = field(metadata=spec(ge=1, le=8))
    direction: str = field(metadata=spec(choices=("away", "toward"), doc="away = +y"))
    offset: float = 0.0
    size_scale: float = field(default=1.0, metadata=spec(gt=0.5, le=1.5, doc="factor on the sampled (l, w, h)"))
    lane_width: float | None = field(default=None, metadata=spec(gt=1.5, le=6, doc="m; None: the road's lane_width"))


@dataclass(frozen=True)
class MarkingsSection:
    line_width: float = field(default=0.15, metadata=spec(gt=0, le=1))
    dash_length: float = field(default=3.0, metadata=spec(gt=0))
    gap_length: float = field(default=9.0, metadata=spec(gt=0))


@dataclass(frozen=True)
class RoadSection:
    carriageways: tuple[Carriageway, ...]
    lane_width: float = field(default=3.5, metadata=spec(gt=1.5, le=6))
    shoulder: float = field(default=2.0, metadata=spec(ge=0, le=10))
    markings: MarkingsSection = field(default_factory=MarkingsSection)
    barriers: bool = True
    terrain: str = field(default="grass", metadata=spec(choices=("grass", "urban")))

    def check(self):
        if not self.carriageways:
            raise ValueError("carriageways: at least one carriageway is needed")
        spans = sorted(self.span(c) for c in self.carriageways)
        for (a0, a1), (b0, b1) in zip(spans, spans[1:]):
            if b0 < a1 - 1e-9:
                raise ValueError(f"carriageways overlap: [{a0}, {a1}] and [{b0}, {b1}] m")

    def width_of(self, carriageway: "Carriageway") -> float:
        """The lane width (m) of ``carriageway``: its own, else the road's."""
        return self.lane_width if carriageway.lane_width is None else float(carriageway.lane_width)

    def span(self, carriageway: "Carriageway") -> tuple[float, float]:
        """``(left, right)`` x (m) of ``carriageway``'s lanes (its shoulders not included)."""
        return carriageway.offset, carriageway.offset + carriageway.lanes * self.width_of(carriageway)

    @property
    def extent_x(self) -> tuple[float, float]:
        """x range (m) of the driveable road."""
        spans = [self.span(c) for c in self.carriageways]
        return min(lo for lo, _ in spans), max(hi for _, hi in spans)

    def carriageway_at(self, x: float) -> "Carriageway":
        """The carriageway whose centre line is nearest to world ``x`` (m across the road)."""
        return min(self.carriageways, key=lambda c: abs(x - 0.5 * sum(self.span(c))))

    def direction_at(self, x: float) -> str:
        """``'toward'`` / ``'away'``: the direction of travel of :meth:`carriageway_at` ``x``; ``'parked'`` where ``x``
        lies off the road and its shoulders (a vehicle standing beside the road)."""
        lo, hi = self.extent_x
        if not lo - self.shoulder <= x <= hi + self.shoulder:
            return "parked"
        return self.carriageway_at(x).direction

    def lane_centers(self) -> list[tuple[float, int]]:
        """``(x_centre, direction)`` of every lane, direction +1 away (+y), -1 toward."""
        out = []
        for c in self.carriageways:
            d = 1 if c.direction == "away" else -1
            out += [(c.offset + (i + 0.5) * self.width_of(c), d) for i in range(c.lanes)]
        return out

    def lane_widths(self) -> list[float]:
        """The width (m) of every lane, in the order of :meth:`lane_centers`."""
        return [self.width_of(c) for c in self.carriageways for _ in range(c.lanes)]

    def lane_size_scales(self) -> list[float]:
        """The ``size_scale`` of every lane's carriageway, in the order of :meth:`lane_centers`."""
        return [float(c.size_scale) for c in self.carriageways for _ in range(c.lanes)]


@dataclass(frozen=True)
class TrafficSection:
    vehicles: Range = field(default_factory=lambda: Range(4, 12), metadata=spec(ge=0, le=200))
    congestion: Range = field(default_factory=lambda: Range(0.0, 0.5), metadata=spec(ge=0, le=1, doc="0 free flow, 1 queues"))
    min_gap: float = field(default=2.0, metadata=spec(ge=0, doc="m between consecutive vehicles"))
    yaw_std: float = field(default=0.0, metadata=spec(ge=0, le=0.3, doc="rad; 0 = the paper's yaw-0 assumption"))
    lateral_std: float = field(default=0.2, metadata=spec(ge=0, le=1, doc="m around the lane centre"))
    size_jitter: float = field(default=0.0, metadata=spec(ge=0, lt=0.5, doc=(
        "each vehicle's (l, w, h) times one factor drawn uniformly from [1 - j, 1 + j] (after its carriageway's "
        "size_scale), so that a vehicle's size in the image does not tell where it stands; 0: no draw, frames as "
        "without the key")))
    mix: dict[str, float] = field(default_factory=lambda: {"Car": 0.88, "Truck": 0.04, "Bus": 0.08},
                                  metadata=spec(ge=0, choices=VEHICLE_TYPES))
    style: str = field(default="box", metadata=spec(choices=VEHICLE_STYLES))

    def check(self):
        if sum(self.mix.values()) <= 0:
            raise ValueError("traffic.mix: the type weights sum to 0")


@dataclass(frozen=True)
class AppearanceSection:
    sun_elevation: Range = field(default_factory=lambda: Range(20, 70), metadata=spec(ge=0, le=90, doc="deg"))
    sun_azimuth: Range = field(default_factory=lambda: Range(0, 360), metadata=spec(ge=-360, le=720, doc="deg"))
    sun_intensity: Range = field(default_factory=lambda: Range(2.5, 4.0), metadata=spec(ge=0))
    ambient: Range = field(default_factory=lambda: Range(0.25, 0.45), metadata=spec(ge=0, le=1))
    shadows: bool = False
    noise_std: Range = field(default_factory=lambda: Range(0.0, 3.0), metadata=spec(ge=0, le=50, doc="grey levels"))
    blur: Range = field(default_factory=lambda: Range(0.0, 0.7), metadata=spec(ge=0, le=5, doc="Gaussian sigma, px"))
    exposure: Range = field(default_factory=lambda: Range(0.9, 1.1), metadata=spec(gt=0, le=3))
    jpeg_quality: Range = field(default_factory=lambda: Range(85, 95), metadata=spec(ge=10, le=100))
    sky_light: Range = field(default_factory=lambda: Range(0.0, 0.0), metadata=spec(ge=0, le=1, doc=(
        "light from an overcast sky (lambert shading): + sky_light (1 + n_z) / 2, roofs and bonnets brighter than sides")))
    sky_sheen: float = field(default=0.0, metadata=spec(ge=0, le=2, doc=(
        "clear coat under that sky (lambert shading): the paint of 'detailed' vehicles adds sky_sheen x sky_light x "
        "n_z to its lit colour, whatever the paint (a black bonnet looks grey); 0 = none")))
    contact_shadow: Range = field(default_factory=lambda: Range(0.0, 0.0), metadata=spec(ge=0, le=1, doc=(
        "darkening of the ground under each vehicle (simgen.shadows; 0 = none)")))
    sun_shadow: Range = field(default_factory=lambda: Range(0.0, 0.0), metadata=spec(ge=0, le=1, doc=(
        "darkening of the ground in each vehicle's sun shadow, drawn in the image (simgen.shadows; 0 = none)")))


@dataclass(frozen=True)
class ParkedVehicle:
    """A vehicle standing still in the plate (road-aligned, yaw 0, on the ground): labelled in every frame."""

    type: str = field(metadata=spec(choices=CLASS_NAMES))
    center: tuple[float, ...] = field(metadata=spec(length=2, doc="(x, y) of the box centre on the ground (m)"))
    dims: tuple[float, ...] = field(metadata=spec(gt=0, length=3, doc="(l, w, h) m"))


@dataclass(frozen=True)
class PlateOccluder:
    """A static thing of the plate that stands in front of vehicles (a guard rail's beam, a pole, a sign board): a
    road-aligned box, never labelled, that hides whatever synthetic vehicle is behind it (the plate shows there)."""

    center: tuple[float, ...] = field(metadata=spec(length=2, doc="(x, y) of the box's footprint centre (m)"))
    dims: tuple[float, ...] = field(metadata=spec(gt=0, length=3, doc="(l, w, h) m: l along the road, w across"))
    bottom: float = field(default=0.0, metadata=spec(ge=0, doc="height of its lower face above the road (m)"))
    name: str = field(default="", metadata=spec(doc="what it is, for the reader (e.g. 'central guard rail')"))


@dataclass(frozen=True)
class BackgroundSection:
    """A real background plate (and road mask) to render over, paths relative to the scene file.

    ``plate``: an image of exactly ``camera.image_size`` (e.g. from
    ``centerloc3d brno plate``); the generator then renders only the vehicles
    and composites them over it (no terrain, road, markings or props).
    ``road_mask``: a binary image of the same size, white = road; a vehicle is
    kept only if its base point and the centre of its bottom face project
    inside it (also without a plate).
    ``plate_command``: how to build the plate when it is not in the repository
    (shown in the error when the plate file is missing).
    ``parked``: vehicles that stand in the plate (a parked car is in every frame
    of the real camera, and real labels label it): each is labelled in every
    frame, and rendered into the depth and instance passes only (the plate
    shows it), so a synthetic vehicle behind it is hidden by it, one in front
    of it hides it, and its visibility label counts that. Needs a plate.
    ``occluders``: static things of the plate that stand in front of lanes
    (:class:`PlateOccluder`): rendered into the depth and instance passes
    only, like the parked vehicles, so a synthetic vehicle behind one is
    hidden there (the plate's own pixels of it show) and its visibility label
    counts that; never labelled, and traffic does not avoid them (give only
    things beside the lanes). Needs a plate.
    """

    plate: str | None = None
    road_mask: str | None = None
    plate_command: str | None = None
    parked: tuple[ParkedVehicle, ...] = ()
    occluders: tuple[PlateOccluder, ...] = ()


@dataclass(frozen=True)
class SceneConfig:
    name: str
    camera: CameraSection
    region: RegionSection
    road: RoadSection
    description: str = ""
    traffic: TrafficSection = field(default_factory=TrafficSection)
    appearance: AppearanceSection = field(default_factory=AppearanceSection)
    background: BackgroundSection = field(default_factory=BackgroundSection)
    source: str = field(default="", compare=False, metadata=spec(doc="file the scene was read from (set by the loader)"))

    def camera_model(self) -> CameraModel:
        """The camera the frames are rendered with: :meth:`source_camera_model` scaled by ``camera.render_scale``."""
        camera = self.source_camera_model()
        s = float(self.camera.render_scale)
        if s == 1.0:
            return camera
        return camera.scaled(s)

    def source_camera_model(self) -> CameraModel:
        """The scene's :class:`CameraModel` at ``camera.image_size`` (from the parameters or the calibration file)."""
        cam = self.camera
        if cam.calib_file is None:
            return CameraModel(cam.focal, cam.tilt, cam.pan, cam.height, cam.image_size, cam.principal_point, cam.roll)
        from .io.calib_files import read_camera_file

        return read_camera_file(self.resolve_path(cam.calib_file), cam.image_size)

    def resolve_path(self, relative: str) -> Path:
        """A path written in the scene file, relative to that file (absolute paths kept)."""
        return Path(self.source).parent / relative if self.source else Path(relative)

    def background_paths(self) -> tuple[Path | None, Path | None]:
        """``(plate, road_mask)`` resolved relative to the scene file (None where not given)."""
        bg = self.background
        return (None if bg.plate is None else self.resolve_path(bg.plate),
                None if bg.road_mask is None else self.resolve_path(bg.road_mask))

    def region_bounds(self, camera: CameraModel | None = None) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the region of interest (m).

        Without ``region.start`` the region starts at the road seen at the
        bottom of the image of ``camera``, at the source size (so a scene
        rendered at a ``render_scale`` has the same region and traffic).
        """
        camera = camera or self.camera_model()
        start = self.region.start
        if start is None:
            if self.camera.render_scale != 1.0:
                camera = self.source_camera_model()
            w, h = camera.image_size
            start = max(float(camera.backproject([[w / 2.0, h - 1.0]], 0.0)[0, 1]), 0.0)
        cx = self.region.center_x
        if cx is None:
            lo, hi = self.road.extent_x
            cx = 0.5 * (lo + hi)
        return cx - self.region.across / 2, cx + self.region.across / 2, start, start + self.region.along

    def config_hash(self) -> str:
        """SHA-256 of the scene's content (not of its file name), including the bytes of its plate and road mask."""
        data = asdict(self)
        data.pop("source", None)
        files = {}
        for key, path in zip(("plate", "road_mask"), self.background_paths()):
            if path is not None and path.is_file():
                from .io.files import file_digest

                files[key] = file_digest(path)
        if files:
            data["background_files"] = files
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def load_scene(path) -> SceneConfig:
    """Read and validate a scene YAML. Raises :class:`ConfigError` (one line: file and key)."""
    path = Path(path)
    data = load_yaml(path)
    data.setdefault("name", path.stem)
    data["source"] = str(path)
    scene = build(SceneConfig, data, path)
    try:
        camera = scene.camera_model()
    except (ValueError, OSError) as exc:
        raise ConfigError(path, "camera", str(exc)) from None
    _check_region_visible(scene, camera, path)
    _check_background(scene, camera, path)
    return scene


def _check_background(scene: SceneConfig, camera: CameraModel, path) -> None:
    """The plate and the road mask exist, are readable and have the camera's image size."""
    from .io.plates import read_plate, read_road_mask

    plate, mask = scene.background_paths()
    for key, what in (("parked", "parked vehicles"), ("occluders", "occluders")):
        if getattr(scene.background, key) and plate is None:
            raise ConfigError(path, f"background.{key}", f"{what} stand in a plate: give background.plate too")
    for key, file, read in (("background.plate", plate, read_plate), ("background.road_mask", mask, read_road_mask)):
        if file is None:
            continue
        try:
            read(file, scene.camera.image_size)  # the files are at the source size; render_scale resizes them
        except (ValueError, OSError) as exc:
            hint = scene.background.plate_command
            if key == "background.plate" and hint and not file.is_file():
                raise ConfigError(path, key, f"{exc}; build it (from the repository root) with: {hint}") from None
            raise ConfigError(path, key, str(exc)) from None


def _check_region_visible(scene: SceneConfig, camera: CameraModel, path) -> None:
    try:
        x0, x1, y0, y1 = scene.region_bounds(camera)
    except ValueError as exc:
        raise ConfigError(path, "region", f"cannot place the region: {exc}") from None
    xs, ys = np.meshgrid(np.linspace(x0, x1, 9), np.linspace(y0, y1, 17))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], -1)
    from .geometry import project_points

    uv, depth = project_points(camera.P, pts, return_depth=True)
    w, h = camera.image_size
    inside = (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    if inside.mean() < 0.1:
        raise ConfigError(path, "region", f"the camera sees only {100 * inside.mean():.0f} % of the region "
                          f"x [{x0:.1f}, {x1:.1f}] m, y [{y0:.1f}, {y1:.1f}] m (at least 10 % must be in view)")

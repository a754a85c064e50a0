"""Traffic sampler (simgen.traffic): placement in lanes and region, spacing, yaw, visibility, determinism."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.config_schema import Range
from centerloc3d.geometry import project_points
from centerloc3d.scene import load_scene
from simgen.traffic import (
    Vehicle, convex_hull_2d, footprints_overlap, frame_rng, in_view, max_yaw_deviation, sample_traffic,
)

SCENES_DIR = Path(__file__).parents[2] / "scenes"
REFERENCE = Path(__file__).parents[2].parent / "shared" / "reference"
# scenes on a real view (brno_example) need the reference files beside the repository
SCENE_NAMES = sorted(p.stem for p in SCENES_DIR.glob("*.yaml")
                     if REFERENCE.is_dir() or "shared/reference" not in p.read_text())
FRAMES = 15


@pytest.fixture(scope="module")
def scenes():
    """``{name: (scene, camera)}`` for every scene file."""
    out = {}
    for name in SCENE_NAMES:
        scene = load_scene(SCENES_DIR / f"{name}.yaml")
        out[name] = (scene, scene.camera_model())
    return out


def _with_traffic(scene, **changes):
    return dataclasses.replace(scene, traffic=dataclasses.replace(scene.traffic, **changes))


def _frames(scene, camera, seed=0, n=FRAMES):
    return [sample_traffic(scene, camera, frame_rng(seed, i)) for i in range(n)]


def _lane_neighbours(vehicles):
    """Consecutive pairs (by y) of vehicles sharing a lane."""
    pairs = []
    for lane in {v.lane for v in vehicles}:
        queue = sorted((v for v in vehicles if v.lane == lane), key=lambda v: v.center[1])
        pairs += list(zip(queue, queue[1:]))
    return pairs


def _y_gap(a, b):
    fa, fb = a.footprint(), b.footprint()
    return fb[:, 1].min() - fa[:, 1].max()


def test_scene_files_are_found():
    assert {"A", "B", "C", "D", "E"} <= set(SCENE_NAMES)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_vehicles_lie_in_region_and_in_their_lanes(scenes, name):
    scene, camera = scenes[name]
    scene = _with_traffic(scene, yaw_std=0.1, lateral_std=0.5)
    _, _, y0, y1 = scene.region_bounds(camera)
    lanes, widths = scene.road.lane_centers(), scene.road.lane_widths()
    for vehicles in _frames(scene, camera):
        assert len(vehicles) <= math.floor(scene.traffic.vehicles.high + 0.5)
        for v in vehicles:
            (x_lane, direction), half = lanes[v.lane], widths[v.lane] / 2
            fp = v.footprint()
            assert y0 <= v.center[1] <= y1
            assert fp[:, 0].min() >= x_lane - half - 1e-9 and fp[:, 0].max() <= x_lane + half + 1e-9
            assert v.direction == direction and v.center[2] == pytest.approx(v.dims[2] / 2)


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_no_footprints_overlap_and_min_gap_holds(scenes, name):
    scene, camera = scenes[name]
    scene = _with_traffic(scene, yaw_std=0.05, vehicles=Range(30, 40), congestion=Range(0.5, 1.0))
    for vehicles in _frames(scene, camera, seed=1, n=5):
        for i, a in enumerate(vehicles):
            for b in vehicles[i + 1:]:
                assert not footprints_overlap(a.footprint(), b.footprint())
        for a, b in _lane_neighbours(vehicles):
            assert _y_gap(a, b) >= scene.traffic.min_gap - 1e-9


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_every_vehicle_is_in_front_of_camera_and_meets_image(scenes, name):
    scene, camera = scenes[name]
    w, h = camera.image_size
    sign = np.sign(np.linalg.det(camera.P[:, :3]))
    for vehicles in _frames(scene, camera, seed=2):
        for v in vehicles:
            uv, depth = project_points(camera.P, v.vertices(), return_depth=True)
            assert np.all(depth * sign > 0)
            assert uv[:, 0].max() > 0 and uv[:, 0].min() < w and uv[:, 1].max() > 0 and uv[:, 1].min() < h


def test_yaw_is_zero_or_pi_by_direction_without_yaw_noise(scenes):
    scene, camera = scenes["A"]
    scene = _with_traffic(scene, yaw_std=0.0)
    vehicles = [v for frame in _frames(scene, camera, seed=3) for v in frame]
    assert {v.direction for v in vehicles} == {1, -1}
    for v in vehicles:
        assert v.yaw == (0.0 if v.direction > 0 else math.pi)


def test_yaw_noise_is_small_and_fits_the_lane(scenes):
    scene, camera = scenes["A"]
    scene = _with_traffic(scene, yaw_std=0.3)
    deviations = []
    for v in (v for frame in _frames(scene, camera, seed=4) for v in frame):
        dev = v.yaw - (0.0 if v.direction > 0 else math.pi)
        assert abs(dev) <= max_yaw_deviation(v.dims[0], v.dims[1], scene.road.lane_widths()[v.lane]) + 1e-12
        deviations.append(dev)
    assert np.std(deviations) > 0.02 and abs(np.mean(deviations)) < 0.1


def test_same_frame_rng_gives_same_traffic(scenes):
    scene, camera = scenes["B"]
    a = sample_traffic(scene, camera, frame_rng(7, 3))
    b = sample_traffic(scene, camera, frame_rng(7, 3))
    assert a and a == b
    assert a != sample_traffic(scene, camera, frame_rng(7, 4))


def test_frame_rng_depends_only_on_seed_and_index():
    assert frame_rng(5, 2).uniform() == frame_rng(5, 2).uniform()
    values = {frame_rng(s, i).uniform() for s in range(3) for i in range(3)}
    assert len(values) == 9
    assert frame_rng(1, 2).uniform() != frame_rng(2, 1).uniform()


def test_congestion_packs_more_vehicles_per_lane_metre(scenes):
    scene, camera = scenes["A"]
    _, _, y0, y1 = scene.region_bounds(camera)
    lane_metres = len(scene.road.lane_centers()) * (y1 - y0)

    def density(c):
        s = _with_traffic(scene, vehicles=Range(200, 200), congestion=Range(c, c))
        return np.mean([len(f) for f in _frames(s, camera, seed=5, n=4)]) / lane_metres

    free, queued = density(0.0), density(1.0)
    assert queued > 2.5 * free and queued > 0.1


def test_full_congestion_queues_at_min_gap(scenes):
    scene, camera = scenes["A"]
    scene = _with_traffic(scene, vehicles=Range(60, 60), congestion=Range(1.0, 1.0), yaw_std=0.0, min_gap=3.0)
    pairs = [p for f in _frames(scene, camera, seed=6, n=3) for p in _lane_neighbours(f)]
    assert len(pairs) > 20
    gaps = np.array([_y_gap(a, b) for a, b in pairs])
    np.testing.assert_allclose(gaps, 3.0, atol=1e-9)


def test_free_flow_gaps_stay_in_their_range(scenes):
    scene, camera = scenes["A"]
    scene = _with_traffic(scene, vehicles=Range(80, 80), congestion=Range(0.0, 0.0), yaw_std=0.0)
    gaps = np.array([_y_gap(a, b) for f in _frames(scene, camera, seed=7, n=5) for a, b in _lane_neighbours(f)])
    assert len(gaps) > 10 and gaps.min() >= scene.traffic.min_gap - 1e-9 and gaps.max() <= scene.traffic.min_gap + 60 + 1e-9
    assert gaps.mean() > 15


def test_no_vehicles_requested_gives_empty_list(scenes):
    scene, camera = scenes["C"]
    assert sample_traffic(_with_traffic(scene, vehicles=Range(0, 0)), camera, frame_rng(0, 0)) == []


def test_vehicles_wider_than_their_lane_are_skipped(scenes):
    scene, camera = scenes["A"]
    narrow = dataclasses.replace(scene, road=dataclasses.replace(scene.road, lane_width=2.0))
    narrow = _with_traffic(narrow, mix={"Bus": 1.0}, vehicles=Range(20, 20))
    assert sample_traffic(narrow, camera, frame_rng(0, 0)) == []


def test_types_follow_the_mix(scenes):
    scene, camera = scenes["D"]
    scene = _with_traffic(scene, mix={"Truck": 1.0})
    types = {v.type for f in _frames(scene, camera, seed=8, n=5) for v in f}
    assert types == {"Truck"}


def test_vehicle_fields_and_validation():
    v = Vehicle("Car", [1.0, 20.0, 0.75], [4.4, 1.8, 1.5], math.pi, 0, -1)
    assert v.box.shape == (7,) and v.vertices().shape == (8, 3) and v.footprint().shape == (4, 2)
    assert v == Vehicle("Car", np.array([1.0, 20.0, 0.75]), np.array([4.4, 1.8, 1.5]), math.pi, 0, -1)
    assert hash(v) == hash(Vehicle("Car", [1.0, 20.0, 0.75], [4.4, 1.8, 1.5], math.pi, 0, -1))
    with pytest.raises(ValueError):
        v.center[0] = 3.0
    with pytest.raises(ValueError, match="vehicle type"):
        Vehicle("Van", [0, 0, 1], [4, 2, 2], 0.0, 0, 1)
    with pytest.raises(ValueError, match="center"):
        Vehicle("Car", [0, 0], [4, 2, 2], 0.0, 0, 1)
    with pytest.raises(ValueError, match="direction"):
        Vehicle("Car", [0, 0, 1], [4, 2, 2], 0.0, 0, 0)


def test_footprint_turns_counter_clockwise():
    v = Vehicle("Car", [0.0, 0.0, 0.75], [4.0, 2.0, 1.5], math.pi / 2, 0, 1)
    fp = v.footprint()
    np.testing.assert_allclose(fp.min(0), [-2.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(fp.max(0), [2.0, 1.0], atol=1e-12)


def test_footprints_overlap_cases():
    a = Vehicle("Car", [0, 0, 0.75], [4, 2, 1.5], 0.0, 0, 1).footprint()
    assert footprints_overlap(a, a + [1.0, 1.0])
    assert not footprints_overlap(a, a + [2.0, 0.0])  # touching sides
    assert not footprints_overlap(a, a + [0.0, 4.5])
    turned = Vehicle("Car", [2.4, 2.4, 0.75], [4, 2, 1.5], math.pi / 4, 0, 1).footprint()
    assert not footprints_overlap(a, turned)  # bounding boxes overlap, rectangles do not


def test_convex_hull_2d_square_with_inner_points():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.7]])
    hull = convex_hull_2d(pts)
    assert len(hull) == 4 and {tuple(p) for p in hull} == {(0, 0), (1, 0), (1, 1), (0, 1)}


def test_in_view_cases(scenes):
    scene, camera = scenes["A"]
    dims = [4.4, 1.8, 1.5]
    seen = Vehicle("Car", camera.backproject([[960.0, 540.0]], 0.0)[0] + [0, 0, 0.75], dims, 0.0, 0, 1)
    behind = Vehicle("Car", [0.0, -20.0, 0.75], dims, 0.0, 0, 1)
    aside = Vehicle("Car", [-300.0, 40.0, 0.75], dims, 0.0, 0, 1)
    assert in_view(camera, seen.vertices())
    assert not in_view(camera, behind.vertices()) and not in_view(camera, aside.vertices())


def test_a_carriageways_size_scale_scales_its_vehicles_and_nothing_else(scenes):
    """The same draws with the far carriageway's size_scale 0.85: its vehicles' (l, w, h) are 0.85 x the unscaled
    ones, the other carriageway's are unchanged (where both frames keep the same vehicle)."""
    scene, camera = scenes["B"]
    far = max(range(len(scene.road.carriageways)), key=lambda i: scene.road.carriageways[i].offset)
    ways = list(scene.road.carriageways)
    ways[far] = dataclasses.replace(ways[far], size_scale=0.85)
    scaled = dataclasses.replace(scene, road=dataclasses.replace(scene.road, carriageways=tuple(ways)))
    far_lanes = {i for i, s in enumerate(scaled.road.lane_size_scales()) if s == 0.85}
    assert len(far_lanes) == ways[far].lanes
    compared = {True: 0, False: 0}
    for i in range(FRAMES):
        plain = {(v.lane, round(v.center[0], 6)): v for v in sample_traffic(scene, camera, frame_rng(0, i))}
        for v in sample_traffic(scaled, camera, frame_rng(0, i)):
            u = plain.get((v.lane, round(v.center[0], 6)))
            if u is None:
                continue
            factor = 0.85 if v.lane in far_lanes else 1.0
            assert np.allclose(v.dims, factor * u.dims), (i, v.lane)
            compared[v.lane in far_lanes] += 1
    assert compared[True] > 5 and compared[False] > 5


def test_a_carriageways_own_lane_width_narrows_its_lanes_and_nothing_else(scenes):
    """Scene B with its far carriageway's lanes 2.6 m wide (its own lane_width) instead of the road's 3.5 m: its lane
    centres move to offset + (i + 1/2) 2.6, every vehicle there fits inside 2.6 m (lateral_std 0.5 and yaw noise
    pushing them out), and the near carriageway's vehicles are the very ones of the plain scene (the draws do not
    change); the road's own width stated again on a carriageway changes nothing."""
    scene, camera = scenes["B"]
    scene = _with_traffic(scene, yaw_std=0.1, lateral_std=0.5)
    ways = list(scene.road.carriageways)
    far = max(range(len(ways)), key=lambda i: ways[i].offset)
    near_lanes = sum(c.lanes for c in ways[:far])
    narrow_ways = list(ways)
    narrow_ways[far] = dataclasses.replace(ways[far], lane_width=2.6)
    narrow = dataclasses.replace(scene, road=dataclasses.replace(scene.road, carriageways=tuple(narrow_ways)))
    offset = ways[far].offset
    assert narrow.road.lane_widths() == [scene.road.lane_width] * near_lanes + [2.6] * ways[far].lanes
    assert [x for x, _ in narrow.road.lane_centers()[near_lanes:]] == pytest.approx(
        [offset + (i + 0.5) * 2.6 for i in range(ways[far].lanes)])
    assert narrow.road.span(narrow_ways[far]) == pytest.approx((offset, offset + 2.6 * ways[far].lanes))
    centres = narrow.road.lane_centers()
    counted = {True: 0, False: 0}
    for i in range(FRAMES):
        plain = {(v.lane, round(v.center[1], 6)): v for v in sample_traffic(scene, camera, frame_rng(0, i))}
        for v in sample_traffic(narrow, camera, frame_rng(0, i)):
            fp = v.footprint()
            if v.lane >= near_lanes:
                x_lane = centres[v.lane][0]
                assert fp[:, 0].min() >= x_lane - 1.3 - 1e-9 and fp[:, 0].max() <= x_lane + 1.3 + 1e-9
            else:
                assert v == plain[(v.lane, round(v.center[1], 6))]
            counted[v.lane >= near_lanes] += 1
    assert counted[True] > 10 and counted[False] > 10
    same_ways = list(ways)
    same_ways[far] = dataclasses.replace(ways[far], lane_width=scene.road.lane_width)
    same = dataclasses.replace(scene, road=dataclasses.replace(scene.road, carriageways=tuple(same_ways)))
    for i in range(FRAMES):
        assert sample_traffic(same, camera, frame_rng(2, i)) == sample_traffic(scene, camera, frame_rng(2, i))


def test_size_jitter_scales_each_vehicle_by_one_factor_in_its_range(scenes):
    """traffic.size_jitter 0.2: one vehicle's (l, w, h) are one factor in [0.8, 1.2] x those of the same draws without
    it (the first draft of each frame: the type, prior and lane draws come before the jitter's), and the factors
    fill the range; size_jitter 0 draws nothing (the vehicles of a scene without it, field by field)."""
    from simgen.traffic import _draft

    scene, camera = scenes["A"]
    jittered = _with_traffic(scene, size_jitter=0.2)
    lanes, scales = scene.road.lane_centers(), scene.road.lane_size_scales()
    factors = []
    for i in range(200):
        plain = _draft(scene.traffic, lanes, scene.road.lane_widths(), 0.3, frame_rng(7, i), scales)
        moved = _draft(jittered.traffic, lanes, scene.road.lane_widths(), 0.3, frame_rng(7, i), scales)
        if plain is None or moved is None:
            continue
        assert (moved["type"], moved["lane"]) == (plain["type"], plain["lane"])
        ratio = moved["dims"] / plain["dims"]
        assert np.allclose(ratio, ratio[0], rtol=1e-12), ratio
        factors.append(ratio[0])
    factors = np.array(factors)
    assert len(factors) > 150 and factors.min() >= 0.8 and factors.max() <= 1.2
    assert factors.min() < 0.83 and factors.max() > 1.17 and abs(factors.mean() - 1.0) < 0.03
    zero = _with_traffic(scene, size_jitter=0.0)
    for i in range(FRAMES):
        assert sample_traffic(zero, camera, frame_rng(3, i)) == sample_traffic(scene, camera, frame_rng(3, i))


def test_size_jitter_outside_its_range_is_refused(tmp_path):
    """A scene file with traffic.size_jitter 0.5 (a factor of 0 would be possible) is refused, naming the field."""
    text = (SCENES_DIR / "A.yaml").read_text()
    bad = tmp_path / "A.yaml"
    assert "traffic: {" in text
    bad.write_text(text.replace("traffic: {", "traffic: {size_jitter: 0.5, ", 1))
    with pytest.raises(ValueError, match="size_jitter"):
        load_scene(bad)

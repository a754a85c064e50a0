"""The 'detailed' vehicle style (vehicle_meshes.detailed): exact label box, body types, glass, lamps, plates."""
import numpy as np
import pytest

from vehicle_meshes import SIZE_PRIORS, VEHICLE_TYPES, parts_bounds, sample_dims, vehicle_parts
from vehicle_meshes.detailed import CAR_BODIES, car_body_type, detailed_car, detailed_truck

TOUCH_TOL = 0.02  # m


def _cases(vehicle_type, n=30, seed=3):
    rng = np.random.default_rng(seed)
    priors = SIZE_PRIORS[vehicle_type]
    return [sample_dims(vehicle_type, rng) for _ in range(n)] + [
        np.array([p.low for p in priors]), np.array([p.high for p in priors]),
        np.array([priors[0].low, priors[1].high, priors[2].high]), np.array([priors[0].high, priors[1].low, priors[2].low])]


def _check_tight(parts, dims, what):
    l, w, h = dims
    lo, hi = np.array([-w / 2, -l / 2, 0.0]), np.array([w / 2, l / 2, h])
    b = parts_bounds(parts)
    assert np.all(b[0] >= lo - 1e-6) and np.all(b[1] <= hi + 1e-6), (what, dims, b)  # inside the label box
    assert np.allclose(b[0], lo, atol=TOUCH_TOL) and np.allclose(b[1], hi, atol=TOUCH_TOL), (what, dims, b)  # touches it


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_detailed_vehicles_fill_exactly_their_label_box(vehicle_type):
    rng = np.random.default_rng(0)
    for dims in _cases(vehicle_type):
        _check_tight(vehicle_parts(vehicle_type, dims, "detailed", rng), dims, vehicle_type)


@pytest.mark.parametrize("body", CAR_BODIES)
def test_every_car_body_fills_its_box_and_has_glass_lamps_plates_wheels(body):
    dims = (4.5, 1.8, 1.8 if body in ("suv", "van") else 1.45)
    parts = detailed_car(*dims, np.random.default_rng(1), body=body)
    _check_tight(parts, np.array(dims), body)
    names = [p.name for p in parts]
    for needed in ("window_front", "window_rear", "window_left", "window_right", "plate_front", "plate_rear",
                   "headlight_l", "headlight_r", "taillight_l", "taillight_r"):
        assert needed in names, (body, needed)
    assert sum(n.startswith("wheel_") for n in names) == 4
    glass = {p.name: np.mean(p.color[:3]) for p in parts if p.name.startswith("window_")}
    assert glass["window_front"] > 0.4 > glass["window_left"]  # the windscreen reflects the sky, the sides stay dark
    glossy = {p.name for p in parts if p.gloss > 0}  # the paint has a clear coat; glass, trim, lamps, tyres have not
    assert glossy == {"body", "cabin"}, (body, glossy)


def test_cabin_length_follows_the_body_type():
    """The roof (top of the cabin) is longer on an estate than on a saloon, whose boot sits behind the cabin."""
    def cabin(body):
        part = next(p for p in detailed_car(4.6, 1.8, 1.45, np.random.default_rng(2), body=body) if p.name == "cabin")
        v = part.mesh.vertices
        top = v[np.isclose(v[:, 2], 1.45)]
        return v[:, 1].min(), top[:, 1].max() - top[:, 1].min()
    (saloon_rear, saloon_roof), (estate_rear, estate_roof) = cabin("saloon"), cabin("estate")
    assert estate_roof > saloon_roof + 0.3
    assert saloon_rear > estate_rear + 0.5  # a saloon's cabin starts ~0.2 l ahead of the rear: its boot


def test_body_type_follows_the_size_and_is_deterministic():
    rng = np.random.default_rng(5)
    tall = {car_body_type((4.8, 1.9, 1.8), rng) for _ in range(200)}
    low = [car_body_type((4.5, 1.8, 1.45), rng) for _ in range(300)]
    assert tall == {"suv", "van"}
    assert set(low) == {"saloon", "hatchback", "estate"} and min(low.count(b) for b in set(low)) > 60
    a = [car_body_type((4.5, 1.8, 1.45), np.random.default_rng(9)) for _ in range(3)]
    assert len(set(a)) == 1


def test_semi_trailer_has_a_gap_and_a_bogie_rigid_truck_has_not():
    semi = detailed_truck(16.0, 2.5, 3.8, np.random.default_rng(0))
    rigid = detailed_truck(8.0, 2.3, 3.0, np.random.default_rng(0))
    for parts, (l, gap_min, wheels) in ((semi, (16.0, 0.5, 2 * 5)), (rigid, (8.0, 0.1, 2 * 3))):
        cab = next(p for p in parts if p.name == "cab").mesh.vertices
        cargo = next(p for p in parts if p.name == "cargo").mesh.vertices
        assert cab[:, 1].min() - cargo[:, 1].max() >= gap_min - 1e-9
        assert sum(p.name.startswith("wheel_") for p in parts) == wheels
        assert {p.name for p in parts if p.gloss > 0} >= {"cab", "cargo", "cab_upper"}
    bus = vehicle_parts("Bus", (11.0, 2.6, 3.0), "detailed", np.random.default_rng(0))
    assert {p.name for p in bus if p.gloss > 0} == {"body", "roof"}  # the paint, not the windows, lamps or tyres


def test_lamps_glow_on_most_vehicles():
    rng = np.random.default_rng(4)
    lit = [next(p for p in detailed_car(4.4, 1.8, 1.45, rng) if p.name == "headlight_l").glow for _ in range(400)]
    assert set(lit) == {0.0, 1.0} and 0.72 < np.mean(lit) < 0.88  # daytime running lights on ~80 % of cars

"""Size priors and type sampling (vehicle_meshes.types)."""
import numpy as np
import pytest

from vehicle_meshes import SIZE_PRIORS, VEHICLE_TYPES, SizePrior, sample_dims, sample_type

N = 5000


def _draws(vehicle_type, seed=0, n=N):
    rng = np.random.default_rng(seed)
    return np.array([sample_dims(vehicle_type, rng) for _ in range(n)])


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_sample_means_match_truncated_priors(vehicle_type):
    d = _draws(vehicle_type)
    for k, prior in enumerate(SIZE_PRIORS[vehicle_type]):
        stderr = d[:, k].std() / np.sqrt(N)
        assert abs(d[:, k].mean() - prior.truncated_mean) < 4 * stderr + 1e-9


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_samples_respect_clipping_bounds(vehicle_type):
    d = _draws(vehicle_type, seed=1)
    lows = np.array([p.low for p in SIZE_PRIORS[vehicle_type]])
    highs = np.array([p.high for p in SIZE_PRIORS[vehicle_type]])
    assert np.all(d >= lows) and np.all(d <= highs)


def test_car_statistics_near_real_labels():
    d = _draws("Car", seed=2)
    assert abs(d[:, 0].mean() - 4.39) < 0.03 and abs(d[:, 1].mean() - 1.79) < 0.01 and abs(d[:, 2].mean() - 1.47) < 0.01
    assert abs(d[:, 0].std() - 0.50) < 0.04


def test_bus_and_truck_label_ranges():
    bus, truck = _draws("Bus", seed=3, n=1000), _draws("Truck", seed=3, n=1000)
    assert 10.8 < bus[:, 0].mean() < 11.8 and np.all((bus[:, 1] >= 2.55) & (bus[:, 1] <= 2.75))
    assert truck[:, 0].min() >= 4.8 and truck[:, 0].max() <= 20.0 and truck[:, 2].max() <= 4.0


def test_sample_dims_is_deterministic():
    a, b = np.random.default_rng(42), np.random.default_rng(42)
    assert np.array_equal(sample_dims("Bus", a), sample_dims("Bus", b))
    assert not np.array_equal(sample_dims("Bus", a), sample_dims("Bus", np.random.default_rng(43)))


def test_sample_dims_takes_exactly_three_draws():
    used, ref = np.random.default_rng(7), np.random.default_rng(7)
    sample_dims("Truck", used)
    ref.uniform(size=3)
    assert used.uniform() == ref.uniform()


def test_sample_dims_shape_and_dtype():
    d = sample_dims("Car", np.random.default_rng(0))
    assert d.shape == (3,) and d.dtype == np.float64 and d[0] > d[1]


@pytest.mark.parametrize("bad", ["car", "Van", ""])
def test_unknown_type_raises(bad):
    with pytest.raises(ValueError, match="unknown vehicle type"):
        sample_dims(bad, np.random.default_rng(0))


def test_sample_type_frequencies_follow_mix():
    rng = np.random.default_rng(0)
    mix = {"Car": 0.7, "Truck": 0.1, "Bus": 0.2}
    types = [sample_type(mix, rng) for _ in range(N)]
    for t, p in mix.items():
        freq = types.count(t) / N
        assert abs(freq - p) < 4 * np.sqrt(p * (1 - p) / N)


def test_sample_type_ignores_dict_order_and_zero_weights():
    a = [sample_type({"Bus": 1.0, "Car": 3.0, "Truck": 0.0}, np.random.default_rng(s)) for s in range(200)]
    b = [sample_type({"Car": 3.0, "Truck": 0.0, "Bus": 1.0}, np.random.default_rng(s)) for s in range(200)]
    assert a == b and "Truck" not in a and set(a) == {"Car", "Bus"}


@pytest.mark.parametrize("mix", [{"Van": 1.0}, {"Car": -1.0}, {"Car": 0.0}, {}, {"Car": float("nan")}])
def test_sample_type_rejects_bad_mix(mix):
    with pytest.raises(ValueError):
        sample_type(mix, np.random.default_rng(0))


def test_size_prior_validation_and_quantiles():
    with pytest.raises(ValueError):
        SizePrior(1.0, 0.1, 2.0, 3.0)
    with pytest.raises(ValueError):
        SizePrior(1.0, -0.1, 0.5, 3.0)
    p = SizePrior(4.0, 0.5, 3.0, 5.0)
    q = [p.quantile(u) for u in np.linspace(0, 1, 11)]
    assert q[0] == pytest.approx(3.0) and q[-1] == pytest.approx(5.0) and q[5] == pytest.approx(4.0)
    assert all(x <= y for x, y in zip(q, q[1:]))
    assert SizePrior(2.0, 0.0, 1.0, 3.0).sample(np.random.default_rng(0)) == 2.0

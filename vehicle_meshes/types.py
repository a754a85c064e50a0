"""Vehicle types and their size priors (metres), from the real SVLD-3D labels (docs/architecture.md, "Reference scenes and vehicle sizes").

Each dimension is a normal ``N(mean, std)`` truncated to ``[low, high]``,
sampled by inverse CDF: exactly one uniform draw per dimension, so a draw
depends only on the generator's state (deterministic, and the number of
values taken from the generator never varies).

Real labels (val + test): Car l 4.39 +- 0.50 (5-95 %: 3.32-4.96), w 1.79 +- 0.10,
h 1.47 +- 0.12; Truck l 8.4 +- 5.8 (4.8-20), w 2.28, h 2.38; Bus l 11.29 +- 1.26,
w 2.70, h 2.85. The bus width is capped to [2.55, 2.75] m: the labels' mean of
2.70 m is above the legal 2.55 m, so the cap keeps the labels' look without
inventing wider buses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from centerloc3d.constants import CLASS_NAMES

VEHICLE_TYPES = CLASS_NAMES  # one list of types for the generator, the labels and the network

_STANDARD = NormalDist()


@dataclass(frozen=True)
class SizePrior:
    """One dimension's prior: normal ``N(mean, std)`` (m) truncated to ``[low, high]`` (m)."""

    mean: float
    std: float
    low: float
    high: float

    def __post_init__(self):
        if not (self.std >= 0 and 0 < self.low < self.high and math.isfinite(self.high)):
            raise ValueError(f"SizePrior needs std >= 0 and 0 < low < high, got {self}")
        if not self.low <= self.mean <= self.high:
            raise ValueError(f"SizePrior mean {self.mean} is outside [{self.low}, {self.high}]")

    def _bounds_cdf(self) -> tuple[float, float]:
        return _STANDARD.cdf((self.low - self.mean) / self.std), _STANDARD.cdf((self.high - self.mean) / self.std)

    def quantile(self, u: float) -> float:
        """The value (m) at probability ``u`` in ``[0, 1]`` of the truncated distribution."""
        if self.std == 0:
            return float(self.mean)
        a, b = self._bounds_cdf()
        p = min(max(a + u * (b - a), 1e-15), 1 - 1e-15)
        return float(np.clip(self.mean + self.std * _STANDARD.inv_cdf(p), self.low, self.high))

    def sample(self, rng: np.random.Generator) -> float:
        """One value (m); takes exactly one uniform draw from ``rng``."""
        return self.quantile(float(rng.uniform()))

    @property
    def truncated_mean(self) -> float:
        """Mean (m) of the truncated distribution (differs from ``mean`` when the cut is asymmetric)."""
        if self.std == 0:
            return float(self.mean)
        alpha, beta = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        a, b = self._bounds_cdf()
        return float(self.mean + self.std * (_STANDARD.pdf(alpha) - _STANDARD.pdf(beta)) / (b - a))


#: ``{type: (length, width, height)}`` priors in metres.
SIZE_PRIORS: dict[str, tuple[SizePrior, SizePrior, SizePrior]] = {
    "Car": (SizePrior(4.39, 0.50, 3.2, 5.6), SizePrior(1.79, 0.10, 1.55, 2.05), SizePrior(1.47, 0.12, 1.2, 1.9)),
    "Truck": (SizePrior(8.4, 5.8, 4.8, 20.0), SizePrior(2.28, 0.15, 1.9, 2.6), SizePrior(2.38, 0.40, 1.9, 4.0)),
    "Bus": (SizePrior(11.29, 1.26, 8.0, 18.5), SizePrior(2.70, 0.10, 2.55, 2.75), SizePrior(2.85, 0.15, 2.5, 3.4)),
}


def check_vehicle_type(vehicle_type: str) -> str:
    """``vehicle_type`` if it is one of :data:`VEHICLE_TYPES`, else ValueError."""
    if vehicle_type not in VEHICLE_TYPES:
        raise ValueError(f"unknown vehicle type {vehicle_type!r}; expected one of {', '.join(VEHICLE_TYPES)}")
    return vehicle_type


def sample_dims(vehicle_type: str, rng: np.random.Generator) -> np.ndarray:
    """Dimensions ``(3,)`` = ``(l, w, h)`` in metres of one vehicle of ``vehicle_type``.

    Takes exactly three uniform draws from ``rng`` (deterministic given its state).
    """
    priors = SIZE_PRIORS[check_vehicle_type(vehicle_type)]
    u = rng.uniform(size=3)
    return np.array([p.quantile(float(x)) for p, x in zip(priors, u)], dtype=np.float64)


def sample_type(mix: dict, rng: np.random.Generator) -> str:
    """One type drawn with the (unnormalised, >= 0) weights ``mix = {type: weight}``.

    Types are taken in :data:`VEHICLE_TYPES` order whatever the dict order, and
    exactly one uniform draw is taken from ``rng``.
    """
    for key, weight in mix.items():
        check_vehicle_type(key)
        if not (math.isfinite(float(weight)) and float(weight) >= 0):
            raise ValueError(f"mix weight of {key!r} must be finite and >= 0, got {weight!r}")
    types = [t for t in VEHICLE_TYPES if float(mix.get(t, 0.0)) > 0]
    if not types:
        raise ValueError(f"mix has no positive weight: {mix!r}")
    cumulative = np.cumsum([float(mix[t]) for t in types])
    u = float(rng.uniform()) * cumulative[-1]
    return types[min(int(np.searchsorted(cumulative, u, side="right")), len(types) - 1)]

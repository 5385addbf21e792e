"""Min-max scaling to [0, 1], fitted on training data only and stored with the model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class MinMaxScaler:
    """Per-column affine map x -> (x - low) / (high - low)."""

    low: NDArray[np.float64]
    high: NDArray[np.float64]

    @classmethod
    def fit(cls, data: NDArray[np.float64]) -> MinMaxScaler:
        data = np.asarray(data, dtype=float).reshape(-1, np.shape(data)[-1])
        low, high = data.min(axis=0), data.max(axis=0)
        high = np.where(high > low, high, low + 1.0)   # a constant column maps to 0
        return cls(low, high)

    def transform(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return (np.asarray(x, dtype=float) - self.low) / (self.high - self.low)

    def inverse(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(z, dtype=float) * (self.high - self.low) + self.low

    def as_dict(self) -> dict[str, list[float]]:
        return {'low': self.low.tolist(), 'high': self.high.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> MinMaxScaler:
        return cls(np.array(data['low'], dtype=float), np.array(data['high'], dtype=float))

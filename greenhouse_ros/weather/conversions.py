"""Unit conversions of outdoor measurements to van Henten disturbances (weather/README)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

GAS_CONSTANT = 8.3144598   # J mol-1 K-1
KELVIN = 273.15            # K
MOLAR_MASS_WATER = 18.01528e-3  # kg mol-1
MOLAR_MASS_CO2 = 44.01e-3  # kg mol-1
PRESSURE = 101325.0        # Pa


def co2_ppm_to_density(temp_c: ArrayLike, ppm: ArrayLike) -> NDArray[np.float64]:
    """CO2 [ppm] at air temperature [°C] -> CO2 density [kg m-3]."""
    temp_c, ppm = np.asarray(temp_c, float), np.asarray(ppm, float)
    return PRESSURE * 1e-6 * ppm * MOLAR_MASS_CO2 / (GAS_CONSTANT * (temp_c + KELVIN))


def rh_to_vapour_density(temp_c: ArrayLike, rh_pct: ArrayLike) -> NDArray[np.float64]:
    """Relative humidity [%] at air temperature [°C] -> water vapour density [kg m-3]."""
    temp_c, rh_pct = np.asarray(temp_c, float), np.asarray(rh_pct, float)
    saturation_pa = 610.78 * np.exp(17.2694 * temp_c / (temp_c + 238.3))
    return rh_pct / 100.0 * saturation_pa * MOLAR_MASS_WATER / (GAS_CONSTANT * (temp_c + KELVIN))


def vapour_density_to_rh(temp_c: ArrayLike, vapour: ArrayLike) -> NDArray[np.float64]:
    """Inverse of rh_to_vapour_density: water vapour density [kg m-3] -> RH [%]."""
    return 100.0 * np.asarray(vapour, float) / rh_to_vapour_density(temp_c, 100.0)

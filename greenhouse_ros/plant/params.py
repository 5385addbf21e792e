"""Van Henten (1994) lettuce greenhouse parameters p1..p28 (SPEC §1), as a frozen dataclass."""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields
import math

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ConfigError


@dataclass(frozen=True)
class VanHentenParams:
    """The 28 model constants in SPEC order; the paper's p_{i,j} name is given with each."""

    yield_factor: float = 0.544
    """p1 (p1,1): yield factor c_alpha_beta [-]."""
    respiration_dw: float = 2.65e-7
    """p2 (p1,2): maintenance respiration of dry weight [s-1]."""
    canopy_surface: float = 53.0
    """p3 (p1,3): effective canopy surface per kg dry weight [m2 kg-1]."""
    light_use_efficiency: float = 3.55e-9
    """p4 (p1,4): light use efficiency [kg J-1]."""
    co2_conductance_a: float = 5.11e-6
    """p5 (p1,5): quadratic coefficient of the canopy CO2 conductance [m s-1 °C-2]."""
    co2_conductance_b: float = 2.3e-4
    """p6 (p1,6): linear coefficient of the canopy CO2 conductance [m s-1 °C-1]."""
    co2_conductance_c: float = 6.29e-4
    """p7 (p1,7): constant of the canopy CO2 conductance [m s-1]."""
    co2_compensation: float = 5.2e-5
    """p8 (p1,8): CO2 compensation point [kg m-3]."""
    co2_capacity: float = 4.1
    """p9 (p2,1): volumetric CO2 capacity of the greenhouse air [m]."""
    respiration_co2: float = 4.87e-7
    """p10 (p2,2): CO2 released by respiration per kg dry weight [s-1]."""
    leakage: float = 7.5e-6
    """p11 (p2,3): ventilation through leakage [m s-1]."""
    gas_constant: float = 8.31
    """p12 (p2,4): gas constant [J K-1 mol-1]."""
    kelvin_offset_co2: float = 273.15
    """p13 (p2,5): 0 °C in kelvin, for the ppm output [K]."""
    pressure: float = 101325.0
    """p14 (p2,6): air pressure [Pa]."""
    molar_mass_co2: float = 0.044
    """p15 (p2,7): molar mass of CO2 [kg mol-1]."""
    air_heat_capacity: float = 3e4
    """p16 (p3,1): heat capacity of the greenhouse air [J m-2 °C-1]."""
    ventilation_heat: float = 1290.0
    """p17 (p3,2): volumetric heat capacity of ventilated air [J m-3 °C-1]."""
    cover_heat_transfer: float = 6.1
    """p18 (p3,3): heat transfer through the cover [W m-2 °C-1]."""
    radiation_heat_load: float = 0.2
    """p19 (p3,4): heat load coefficient of solar radiation [-]."""
    vapour_capacity: float = 4.1
    """p20 (p4,1): volumetric vapour capacity of the greenhouse air [m]."""
    transpiration_transfer: float = 0.0036
    """p21 (p4,2): mass transfer coefficient of transpiration [m s-1]."""
    saturation_a: float = 9348.0
    """p22 (p4,3): saturation vapour pressure coefficient [J m-3]."""
    saturation_gas_constant: float = 8314.0
    """p23 (p4,4): gas constant for the saturation concentration [J K-1 kmol-1]."""
    kelvin_offset_vapour: float = 273.15
    """p24 (p4,5): 0 °C in kelvin, for the saturation concentration [K]."""
    saturation_b: float = 17.4
    """p25 (p4,6): saturation curve coefficient [-]."""
    saturation_c: float = 239.0
    """p26 (p4,7): saturation curve coefficient [°C]."""
    rh_b: float = 17.269
    """p27 (p4,8): saturation curve coefficient of the RH output [-]."""
    rh_c: float = 238.3
    """p28 (p4,9): saturation curve coefficient of the RH output [°C]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f'VanHentenParams.{f.name}={value!r}: must be finite and > 0')

    def as_vector(self) -> NDArray[np.float64]:
        """p1..p28 as a (28,) array, in SPEC order."""
        return np.array(astuple(self), dtype=float)

    @classmethod
    def from_vector(cls, p: NDArray[np.float64] | list[float]) -> VanHentenParams:
        """Build from a flat p1..p28 vector (SPEC order), as the public implementations keep it."""
        values = [float(v) for v in p]
        if len(values) != len(fields(cls)):
            raise ConfigError(f'p has {len(values)} values: expected {len(fields(cls))} (p1..p28)')
        return cls(*values)

"""Names of the vector components (SPEC §1, §8), defined once.

They are reused for CSV columns, message layout labels, plot labels and dataclass fields.
"""

STATE_NAMES = ('x_dw', 'x_co2', 'x_temp', 'x_hum')
"""x: crop dry weight [kg m-2], indoor CO2 [kg m-3], air temperature [°C], humidity [kg m-3]."""

INPUT_NAMES = ('u_co2', 'u_vent', 'u_heat')
"""u: CO2 injection [mg m-2 s-1], ventilation [mm s-1], heating [W m-2]."""

DISTURBANCE_NAMES = ('d_rad', 'd_co2', 'd_temp', 'd_hum')
"""d: global radiation [W m-2], outdoor CO2 [kg m-3], outdoor temp. [°C], humidity [kg m-3]."""

OUTPUT_NAMES = ('y_dw', 'y_co2', 'y_temp', 'y_rh')
"""y: crop dry weight [g m-2], indoor CO2 [ppm], air temperature [°C], relative humidity [%]."""

UNITS = {
    'x_dw': 'kg m-2', 'x_co2': 'kg m-3', 'x_temp': '°C', 'x_hum': 'kg m-3',
    'u_co2': 'mg m-2 s-1', 'u_vent': 'mm s-1', 'u_heat': 'W m-2',
    'd_rad': 'W m-2', 'd_co2': 'kg m-3', 'd_temp': '°C', 'd_hum': 'kg m-3',
    'y_dw': 'g m-2', 'y_co2': 'ppm', 'y_temp': '°C', 'y_rh': '%',
}

LABELS = {
    'x_dw': 'crop dry weight', 'x_co2': 'indoor CO2', 'x_temp': 'indoor temperature',
    'x_hum': 'indoor humidity', 'u_co2': 'CO2 injection', 'u_vent': 'ventilation',
    'u_heat': 'heating', 'd_rad': 'global radiation', 'd_co2': 'outdoor CO2',
    'd_temp': 'outdoor temperature', 'd_hum': 'outdoor humidity', 'y_dw': 'crop dry weight',
    'y_co2': 'indoor CO2', 'y_temp': 'indoor temperature', 'y_rh': 'relative humidity',
}


def axis_label(name: str) -> str:
    """Plot label with its unit, e.g. 'indoor temperature [°C]'."""
    return f'{LABELS[name]} [{UNITS[name]}]'

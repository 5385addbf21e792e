"""Input limits and output bounds of the economic MPC (SPEC §3), shared by every controller."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.plant.plant import ACTUATOR_MAX
from greenhouse_ros.weather.weather import NIGHT_RADIATION


@dataclass(frozen=True)
class InputLimits:
    """Box and rate limits on u = [CO2 mg m-2 s-1, ventilation mm s-1, heating W m-2]."""

    u_max: tuple[float, float, float] = tuple(float(v) for v in ACTUATOR_MAX)  # type: ignore
    """Upper bounds of u (the lower bounds are 0); by default the actuators' range."""
    rate_fraction: float = 0.1
    """Largest change per 900 s step, as a fraction of u_max, including the first move."""

    def __post_init__(self) -> None:
        require(len(self.u_max) == 3 and all(v > 0 for v in self.u_max), 'u_max', self.u_max,
                'three values > 0')
        require(0 < self.rate_fraction <= 1, 'rate_fraction', self.rate_fraction, 'in (0, 1]')

    @property
    def upper(self) -> NDArray[np.float64]:
        return np.array(self.u_max, dtype=float)

    @property
    def rate(self) -> NDArray[np.float64]:
        """Largest |u(k) - u(k-1)| (3,)."""
        return self.rate_fraction * self.upper

    def project(self, u: NDArray[np.float64], u_prev: NDArray[np.float64],
                night: bool) -> NDArray[np.float64]:
        """The admissible input nearest to `u` (per component).

        At night CO2 injection goes to 0, or as close to 0 as the rate limit allows: both
        rules are hard, so the night rule yields to the rate limit only while ramping down.
        """
        low = np.maximum(0.0, u_prev - self.rate)
        high = np.minimum(self.upper, u_prev + self.rate)
        if night:
            high = high.copy()
            high[0] = low[0]
        return np.clip(np.nan_to_num(u, nan=0.0), low, np.maximum(low, high))

    def admissible(self, u: NDArray[np.float64], u_prev: NDArray[np.float64], night: bool,
                   tol: float = 1e-7) -> bool:
        """Whether u respects the box, the rate limit against u_prev and the night rule."""
        return bool(np.all(np.abs(self.project(u, u_prev, night) - u) <= tol * (1 + self.upper)))


@dataclass(frozen=True)
class OutputBounds:
    """Soft bounds on y = [dry weight g m-2, CO2 ppm, temperature °C, RH %] (SPEC §3)."""

    co2_max_ppm: float = 1000.0
    """Upper bound of indoor CO2 [ppm]."""
    rh_min_pct: float = 50.0
    """Lower bound of relative humidity [%]."""
    rh_max_pct: float = 85.0
    """Upper bound of relative humidity [%]."""
    night_temp_c: tuple[float, float] = (10.0, 15.0)
    """(Tmin, Tmax) at night, d_rad < 10 W m-2 [°C]."""
    day_temp_c: tuple[float, float] = (15.0, 20.0)
    """(Tmin, Tmax) by day [°C]."""

    def __post_init__(self) -> None:
        for name in ('night_temp_c', 'day_temp_c'):
            low, high = getattr(self, name)
            require(low < high, name, getattr(self, name), 'Tmin < Tmax')
        require(0 <= self.rh_min_pct < self.rh_max_pct <= 100, 'rh_max_pct', self.rh_max_pct,
                'rh_min_pct < rh_max_pct <= 100')
        require(self.co2_max_ppm > 0, 'co2_max_ppm', self.co2_max_ppm, '> 0')

    def temperature(self, d_rad: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """(Tmin, Tmax) [°C] for radiation values d_rad [W m-2], element-wise."""
        night = np.asarray(d_rad) < NIGHT_RADIATION
        return (np.where(night, self.night_temp_c[0], self.day_temp_c[0]),
                np.where(night, self.night_temp_c[1], self.day_temp_c[1]))


TIGHTENING_PROFILES = ('sqrt', 'linear')


@dataclass(frozen=True)
class BoundTightening:
    """How far an MPC plans inside its soft output bounds, stage by stage.

    Stage j of N (1..N, the output y(k+j)) plans against Tmin + temp_c(j), RH max - rh_pct(j),
    Tmax - temp_high_c(j) and CO2 max - co2_ppm(j), each growing from its first value at stage
    1 to its last at stage N as sqrt((j-1)/(N-1)) ('sqrt': the spread of an autoregressive
    roll-out's error grows like a random walk's) or as (j-1)/(N-1) ('linear'). A model with
    prediction error needs a margin where its error is large, far along the horizon, but only a
    small one at the first stages, the only ones the plant lives through before the next solve
    re-plans: a flat margin pays the far stages' price at every step (README, "Back-off"). An
    economic MPC rides the upper bounds by day (warmth and CO2 buy growth), so there the first
    stage's margin is what keeps the plant inside. The scored bounds stay the SPEC's.
    """

    temp_c: tuple[float, float] = (0.0, 0.0)
    """(stage 1, stage N): raise of the temperature minimum, day and night [°C]."""
    rh_pct: tuple[float, float] = (0.0, 0.0)
    """(stage 1, stage N): lowering of the RH maximum [% RH]."""
    profile: str = 'sqrt'
    """How the margin grows from stage 1 to stage N: one of TIGHTENING_PROFILES."""
    temp_high_c: tuple[float, float] = (0.0, 0.0)
    """(stage 1, stage N): lowering of the temperature maximum, day and night [°C]."""
    co2_ppm: tuple[float, float] = (0.0, 0.0)
    """(stage 1, stage N): lowering of the CO2 maximum [ppm]."""
    temp_high_at_night: bool = True
    """Whether `temp_high_c` lowers the night's temperature maximum too (False: by day only).
    By night warmth buys no growth, so the MPC meets the maximum only on a warm night, where
    the one way down is venting; there the margin brings in humid air."""

    def __post_init__(self) -> None:
        for name in ('temp_c', 'rh_pct', 'temp_high_c', 'co2_ppm'):
            value = getattr(self, name)
            require(len(value) == 2 and min(value) >= 0, name, value, '(first, last), both >= 0')
        require(self.profile in TIGHTENING_PROFILES, 'profile', self.profile,
                f'one of {TIGHTENING_PROFILES}')

    def describe(self) -> str:
        """One line for a log: each margin from the first stage to the last, the zero ones
        left out ('none' if all are)."""
        tmax = '' if self.temp_high_at_night else ' by day'
        return ', '.join(
            f'{name}{first:g}->{last:g} {unit}'
            for name, (first, last), unit in (('Tmin +', self.temp_c, '°C'),
                                              ('RH max -', self.rh_pct, '%'),
                                              ('Tmax -', self.temp_high_c, '°C' + tmax),
                                              ('CO2 max -', self.co2_ppm, 'ppm'))
            if first or last) or 'none'

    def with_values(self, values: Mapping[str, Any], where: str) -> BoundTightening:
        """A copy with `values` (any subset of the fields as JSON holds them: pairs as lists)
        in place of these.

        Raises:
            ConfigError: an unknown field or a value of the wrong kind, named as
                '<where>.<field>=<value>'.
        """
        kinds = {f.name: getattr(self, f.name) for f in fields(self)}
        typed: dict[str, Any] = {}
        for name, value in values.items():
            require(name in kinds, f'{where}.{name}', value,
                    f'not a back-off field; expected one of {", ".join(kinds)}')
            default = kinds[name]
            if isinstance(default, tuple):
                ok = (isinstance(value, (list, tuple)) and len(value) == 2 and
                      all(isinstance(v, (int, float)) and not isinstance(v, bool)
                          and np.isfinite(v) and v >= 0 for v in value))
                require(ok, f'{where}.{name}', value, '[first, last], both finite and >= 0')
                typed[name] = (float(value[0]), float(value[1]))
            else:
                require(isinstance(value, type(default)), f'{where}.{name}', value,
                        f'a {type(default).__name__}')
                typed[name] = value
        try:
            return replace(self, **typed)
        except ConfigError as error:
            raise ConfigError(f'{where}: {error}') from None

    def margins(self, horizon: int) -> dict[str, NDArray[np.float64]]:
        """Inward margins of stages 1..horizon, each (horizon,), by the soft bound they move:
        'temp_low' and 'temp_high' [°C], 'rh_high' [% RH], 'co2_high' [ppm]."""
        j = np.arange(horizon, dtype=float)
        growth = j / max(horizon - 1, 1)
        if self.profile == 'sqrt':
            growth = np.sqrt(growth)
        return {bound: first + (last - first) * growth
                for bound, (first, last) in (('temp_low', self.temp_c), ('rh_high', self.rh_pct),
                                             ('temp_high', self.temp_high_c),
                                             ('co2_high', self.co2_ppm))}

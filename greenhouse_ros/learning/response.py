"""Input-response fidelity: how a prediction model's outputs answer a step in each input,
beside the van Henten model's own answer.

An economic MPC optimises through its model's response to the inputs, not through its one-step
accuracy: a network that predicts y(t+1) five times better than persistence can still give dry
weight a growth from night heating that the plant never makes, and the optimiser buys it.
This module measures that response on a fixed benchmark:

- States: `benchmark_states()` runs the van Henten MPC24 for two and a half days in a cold
  (mid-January) and a warm (mid-July) stretch of the embedded synthetic weather with a seed that
  no training set uses (BENCHMARK_SEED), once with a young crop and once with a grown one, and
  takes three states by day and three by night from the third day: 24 states, each with its
  measured history (for windowed networks), the MPC's inputs over the next six hours (the
  baseline) and the weather. A report may add a mild stretch (mid-October, EXTRA_SEASONS),
  whose humid nights lie between the cold and the warm ones.
- Steps: each input in turn is raised by INPUT_STEPS over the whole horizon, cut at the
  actuator maximum, or lowered where the baseline holds that maximum throughout (responses are
  then reported per unit of rise, i.e. with the sign turned).
- Responses: the change of each output after 3 h and 6 h (RESPONSE_HORIZONS), stepped minus
  baseline, rolled out by the model from the same history with the same weather.

Per input -> output pair a model's answer is scored against van Henten's: sign agreement (a
true response within ABS_TOLERANCE counts as zero, and the model must then stay within it too)
and the relative error |model - true| / max(|true|, tolerance), per state and of the mean.

Beside them, the value of each step to the economic MPC: its objective (SPEC §3) sums dry weight
over the horizon with the weight q_y, so a step is worth q_y * sum_j dy_dw(k+j) to it, against
its own cost q_u * step * N. A model whose value is off by a fraction of that cost makes the
optimiser buy or refuse the input for growth that is not there (`ResponseReport.values`).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
import functools
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import (EconomicMPC, History, MPCConfig, PredictionModel,
                                    VanHentenPrediction)
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant.plant import ACTUATOR_MAX, X0
from greenhouse_ros.weather import NIGHT_RADIATION, synthetic_weather

INPUTS = ('u_co2', 'u_vent', 'u_heat')
OUTPUTS = ('y_dw', 'y_co2', 'y_temp', 'y_rh')
OUTPUT_UNITS = ('g m-2', 'ppm', '°C', '%')
INPUT_STEPS = (0.1, 1.0, 10.0)
"""Size of the step in each input [mg m-2 s-1, mm s-1, W m-2] (8 %, 13 % and 7 % of range)."""
RESPONSE_HORIZONS = (12, 24)
"""Steps of 900 s after which the responses are read: 3 h and 6 h."""
ABS_TOLERANCE = (0.002, 2.0, 0.02, 0.2)
"""Below these a response counts as zero [g m-2, ppm, °C, %]: a tenth to a hundredth of the
typical responses, and about what the plant's own dry-weight answer to night heating over 3 h
is on a young crop."""
BENCHMARK_SEED = 2026
"""Seed of the synthetic weather of the benchmark states; no dataset of the project uses it."""
HISTORY_STEPS = 30
"""Measured history kept with each state: enough for windows up to 30 steps."""
_SEASONS = {'cold': datetime(2014, 1, 13), 'warm': datetime(2014, 7, 13),
            'mild': datetime(2014, 10, 13)}
"""First day of each stretch; the states are taken on its third day."""
SEASONS = ('cold', 'warm')
"""The stretches of the benchmark (its gates, the checkpoints' reports, the card's numbers)."""
EXTRA_SEASONS = ('mild',)
"""Stretches a report may add (`response_report(seasons=...)`): mild humid autumn nights,
8-13 °C outdoors as most of Bleiswijk's autumn nights, between the benchmark's cold (2-4 °C)
and warm (14-16 °C) ones; not part of the gates, whose numbers stay comparable."""
_CROPS = {'young': X0[0], 'grown': 0.2}
"""Initial dry weight [kg m-2] of each run: 3.5 and 200 g m-2."""
_START_HOURS = {('cold', False): (9.0, 10.5, 12.0), ('cold', True): (18.0, 20.0, 22.0),
                ('warm', False): (6.0, 9.0, 12.0), ('warm', True): (21.0, 22.0, 23.0),
                ('mild', False): (9.0, 10.5, 12.0), ('mild', True): (19.0, 21.0, 23.0)}
"""UTC hours of the day and night states of each stretch (radiation checked below)."""


@dataclass(frozen=True)
class BenchmarkState:
    """One state of the benchmark, with what the models need to roll out from it.

    Attributes:
        label: e.g. 'cold young day 10:30'.
        season, crop: 'cold' / 'warm', 'young' / 'grown'.
        night: the radiation at the state is below NIGHT_RADIATION.
        history: the measured history up to and including the state (HISTORY_STEPS rows).
        u: the baseline inputs over the next max(RESPONSE_HORIZONS) steps (H, 3).
        d: the weather over the same steps (H, 4).
    """

    label: str
    season: str
    crop: str
    night: bool
    history: History
    u: NDArray[np.float64]
    d: NDArray[np.float64]


def benchmark_states(seasons: tuple[str, ...] = SEASONS) -> tuple[BenchmarkState, ...]:
    """The fixed benchmark states, 12 per stretch of `seasons` in that order (24 by default;
    about 10 s of van Henten MPC a stretch the first time per process)."""
    unknown = [s for s in seasons if s not in _SEASONS]
    if unknown or not seasons or len(set(seasons)) != len(seasons):
        raise ConfigError(f'seasons={list(seasons)!r}: each once, of {list(_SEASONS)}')
    return tuple(state for season in seasons for state in _stretch_states(season))


@functools.lru_cache(maxsize=len(_SEASONS))
def _stretch_states(season: str) -> tuple[BenchmarkState, ...]:
    """One stretch's 12 states: day and night, young and grown crop."""
    horizon = max(RESPONSE_HORIZONS)
    first_day = _SEASONS[season]
    weather = synthetic_weather(start=first_day, days=3.5, seed=BENCHMARK_SEED)
    states = []
    for crop, dry_weight in _CROPS.items():
        x0 = X0.copy()
        x0[0] = dry_weight
        mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=24))
        trajectory = run_closed_loop(mpc, weather, x0=x0)
        u = trajectory.u
        for night in (False, True):
            for hour in _START_HOURS[(season, night)]:
                k = int(round((48 + hour) * 4))
                is_night = bool(trajectory.d[k, 0] < NIGHT_RADIATION)
                if is_night != night:   # the weather generator's sun says otherwise
                    raise AssertionError(f'{season} {hour:g} h: radiation '
                                         f'{trajectory.d[k, 0]:.1f} W m-2, night={night}')
                history = History(y=trajectory.y[k - HISTORY_STEPS + 1:k + 1],
                                  u=u[k - HISTORY_STEPS:k],
                                  d=trajectory.d[k - HISTORY_STEPS + 1:k + 1])
                clock = first_day + timedelta(hours=48 + hour)
                states.append(BenchmarkState(
                    label=f'{season} {crop} {"night" if night else "day"} {clock:%H:%M}',
                    season=season, crop=crop, night=night, history=history,
                    u=u[k:k + horizon].copy(), d=trajectory.d[k:k + horizon].copy()))
    return tuple(states)


def stepped_inputs(state: BenchmarkState, which: int) -> tuple[NDArray[np.float64], float]:
    """The baseline with input `which` raised by its step over the horizon (cut at the
    actuator maximum), and the sign of the step: -1 where the baseline sits at the maximum
    throughout, so that the input is lowered instead."""
    step = INPUT_STEPS[which]
    u = state.u.copy()
    sign = -1.0 if np.all(u[:, which] >= ACTUATOR_MAX[which]) else 1.0
    u[:, which] = np.clip(u[:, which] + sign * step, 0.0, ACTUATOR_MAX[which])
    return u, sign


def rollout(model: PredictionModel, history: History, u: NDArray[np.float64],
            d: NDArray[np.float64]) -> NDArray[np.float64]:
    """y(k+1..k+H) (H, 4) predicted by `model` from the history up to k, inputs u (H, 3)
    and weather d (H, 4), exactly as the MPC rolls it out (single shooting)."""
    z0 = np.asarray(model.initial_condition(history), dtype=float)
    accumulate = _rollout_function(model.transition, len(u))
    _, y = accumulate(z0, u.T, d.T)
    return np.asarray(y, dtype=float).T


@functools.lru_cache(maxsize=16)
def _rollout_function(transition: ca.Function, steps: int) -> ca.Function:
    return transition.mapaccum('response_rollout', steps)


def responses(model: PredictionModel, states: tuple[BenchmarkState, ...] | None = None
              ) -> NDArray[np.float64]:
    """Responses (S, 3 inputs, H, 4 outputs) of `model` to a unit-signed step in each input:
    (stepped - baseline) * sign at every step k+1..k+H, H = max(RESPONSE_HORIZONS)."""
    states = benchmark_states() if states is None else states
    result = np.empty((len(states), len(INPUTS), max(RESPONSE_HORIZONS), len(OUTPUTS)))
    for s, state in enumerate(states):
        base = rollout(model, state.history, state.u, state.d)
        for i in range(len(INPUTS)):
            u, sign = stepped_inputs(state, i)
            result[s, i] = sign * (rollout(model, state.history, u, state.d) - base)
    return result


Q_Y, Q_U = MPCConfig.q_y, MPCConfig.q_u
"""The economic MPC's default weights of dry weight [per g m-2 and step] and of the inputs."""


def step_values(trajectories: NDArray[np.float64]) -> NDArray[np.float64]:
    """(S, 3): what each step is worth to the economic MPC's objective over the horizon,
    q_y * sum_j dy_dw(k+j), from `responses` (S, 3, H, 4)."""
    return Q_Y * trajectories[..., 0].sum(axis=2)


def step_costs() -> NDArray[np.float64]:
    """(3,): each step's own cost in the MPC's objective over the horizon, q_u * step * H."""
    return np.array(Q_U) * np.array(INPUT_STEPS) * max(RESPONSE_HORIZONS)


@dataclass(frozen=True)
class PairScore:
    """How one input -> output response compares over a set of states, at one horizon."""

    input: str
    output: str
    horizon_h: float
    period: str
    """'day', 'night' or 'all': which states."""
    true_mean: float
    model_mean: float
    mean_error: float
    """|model_mean - true_mean| / max(|true_mean|, tolerance)."""
    median_error: float
    """Median over the states of |model - true| / max(|true|, tolerance)."""
    sign_agreement: float
    """Share of the states where the signs agree (zero within the tolerance counts as a sign)."""


def _sign(values: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    return np.where(np.abs(values) <= tolerance, 0.0, np.sign(values))


@dataclass
class ResponseReport:
    """A model's responses beside van Henten's on the benchmark states."""

    model: str
    true_trajectories: NDArray[np.float64]
    """(S, 3, H, 4) from `responses` for van Henten, and for the model below."""
    predicted_trajectories: NDArray[np.float64]
    night: NDArray[np.bool_]
    labels: tuple[str, ...]
    young: NDArray[np.bool_] | None = None
    """(S,) which states hold the young crop (None: not told)."""

    @property
    def true(self) -> NDArray[np.float64]:
        """(S, 3, len(RESPONSE_HORIZONS), 4): van Henten's responses at the horizons."""
        return self.true_trajectories[:, :, [h - 1 for h in RESPONSE_HORIZONS]]

    @property
    def predicted(self) -> NDArray[np.float64]:
        return self.predicted_trajectories[:, :, [h - 1 for h in RESPONSE_HORIZONS]]

    def values(self, period: str = 'all', crop: str = 'any') -> dict[str, dict[str, float]]:
        """Per input, over the states of `period` ('all', 'day', 'night') and `crop` ('any',
        'young', 'grown'): the mean value of the step to the MPC's objective for van Henten
        and the model, the mean absolute error, and that error as a share of the step's own
        cost (above 1: the model's error outweighs the price)."""
        rows = {'all': np.ones_like(self.night), 'day': ~self.night, 'night': self.night}[period]
        if crop != 'any':
            if self.young is None:
                raise ValueError(f'crop={crop!r}: this report does not tell the crops apart')
            rows = rows & (self.young if crop == 'young' else ~self.young)
        true = step_values(self.true_trajectories)[rows]
        model = step_values(self.predicted_trajectories)[rows]
        costs = step_costs()
        return {which: {'true': float(true[:, i].mean()), 'model': float(model[:, i].mean()),
                        'abs_error': float(np.abs(model[:, i] - true[:, i]).mean()),
                        'error_over_cost': float(np.abs(model[:, i] - true[:, i]).mean()
                                                 / costs[i])}
                for i, which in enumerate(INPUTS)}

    def pair(self, which: str, output: str, horizon_steps: int, period: str = 'all'
             ) -> PairScore:
        i, o, h = INPUTS.index(which), OUTPUTS.index(output), RESPONSE_HORIZONS.index(
            horizon_steps)
        rows = {'all': np.ones_like(self.night), 'day': ~self.night, 'night': self.night}[period]
        tol = ABS_TOLERANCE[o]
        true, predicted = self.true[rows, i, h, o], self.predicted[rows, i, h, o]
        true_mean, model_mean = float(np.mean(true)), float(np.mean(predicted))
        return PairScore(
            input=which, output=output, horizon_h=horizon_steps / 4.0, period=period,
            true_mean=true_mean, model_mean=model_mean,
            mean_error=abs(model_mean - true_mean) / max(abs(true_mean), tol),
            median_error=float(np.median(np.abs(predicted - true)
                                         / np.maximum(np.abs(true), tol))),
            sign_agreement=float(np.mean(_sign(true, tol) == _sign(predicted, tol))))

    def pairs(self, period: str = 'all') -> list[PairScore]:
        return [self.pair(i, o, h, period) for h in RESPONSE_HORIZONS for i in INPUTS
                for o in OUTPUTS]

    def sign_failures(self) -> list[str]:
        """Every (state, input, output, horizon) whose sign disagrees with van Henten's."""
        failures = []
        for s, label in enumerate(self.labels):
            for i, which in enumerate(INPUTS):
                for h, steps in enumerate(RESPONSE_HORIZONS):
                    for o, output in enumerate(OUTPUTS):
                        true, model = self.true[s, i, h, o], self.predicted[s, i, h, o]
                        if _sign(np.array(true), ABS_TOLERANCE[o]) != \
                                _sign(np.array(model), ABS_TOLERANCE[o]):
                            failures.append(f'{label}: {which}->{output} after {steps / 4:g} h: '
                                            f'{model:+.4g} vs {true:+.4g}')
        return failures

    def key_errors(self) -> dict[str, float]:
        """The two responses an economic MPC pays for most, as relative errors of the mean:
        dry weight to CO2 by day and to heating at night, at each horizon."""
        found = {}
        for steps in RESPONSE_HORIZONS:
            hours = f'{steps / 4:g}h'
            found[f'dw_co2_day_{hours}'] = self.pair('u_co2', 'y_dw', steps, 'day').mean_error
            found[f'dw_heat_night_{hours}'] = self.pair('u_heat', 'y_dw', steps,
                                                        'night').mean_error
        return found

    def summary(self) -> dict[str, Any]:
        """What goes into a checkpoint's JSON: the sign agreement overall, the key errors, and
        every pair's means by period."""
        checks = self.true.size
        return {
            'benchmark': {'states': len(self.labels), 'seed': BENCHMARK_SEED,
                          'input_steps': dict(zip(INPUTS, INPUT_STEPS)),
                          'horizons_h': [h / 4 for h in RESPONSE_HORIZONS],
                          'abs_tolerance': dict(zip(OUTPUTS, ABS_TOLERANCE))},
            'sign_agreement': 1.0 - len(self.sign_failures()) / checks,
            'sign_failures': len(self.sign_failures()),
            'key_errors': self.key_errors(),
            'step_values': {period: self.values(period) for period in ('day', 'night')},
            'step_costs': dict(zip(INPUTS, step_costs().tolist())),
            'pairs': [vars(p) for period in ('day', 'night') for p in self.pairs(period)],
        }

    def markdown(self) -> str:
        """Mean responses by day and night beside van Henten's, one row per pair and horizon."""
        lines = [f'Input responses of {self.model} (benchmark: {len(self.labels)} states; '
                 f'steps CO2 +{INPUT_STEPS[0]:g} mg m-2 s-1, ventilation +{INPUT_STEPS[1]:g} '
                 f'mm s-1, heating +{INPUT_STEPS[2]:g} W m-2)', '',
                 '| input -> output | after | day: van Henten | day: model | day: signs '
                 '| night: van Henten | night: model | night: signs |',
                 '|---|---:|---:|---:|---:|---:|---:|---:|']
        for steps in RESPONSE_HORIZONS:
            for which in INPUTS:
                for o, output in enumerate(OUTPUTS):
                    day, night = (self.pair(which, output, steps, p) for p in ('day', 'night'))
                    unit = OUTPUT_UNITS[o]
                    lines.append(
                        f'| {which} -> {output} [{unit}] | {steps / 4:g} h | '
                        f'{day.true_mean:+.4g} | {day.model_mean:+.4g} | '
                        f'{day.sign_agreement:.0%} | {night.true_mean:+.4g} | '
                        f'{night.model_mean:+.4g} | {night.sign_agreement:.0%} |')
        failures = self.sign_failures()
        lines += ['', f'Signs right in {self.true.size - len(failures)} of {self.true.size} '
                  'checks; ' + ', '.join(f'{k} error {v:.0%}'
                                         for k, v in self.key_errors().items()) + '.', '',
                  "What a step is worth to the MPC's objective over 6 h (q_y times the summed "
                  'dry-weight response; the step costs q_u x step x 24 = '
                  + ', '.join(f'{c:g}' for c in step_costs()) + '):', '',
                  '| input | day: van Henten | day: model | day: error / cost '
                  '| night: van Henten | night: model | night: error / cost |',
                  '|---|---:|---:|---:|---:|---:|---:|']
        day_values, night_values = self.values('day'), self.values('night')
        for which in INPUTS:
            d, n = day_values[which], night_values[which]
            lines.append(f'| {which} | {d["true"]:+.0f} | {d["model"]:+.0f} | '
                         f'{d["error_over_cost"]:.2f} | {n["true"]:+.0f} | {n["model"]:+.0f} | '
                         f'{n["error_over_cost"]:.2f} |')
        return '\n'.join(lines)


@functools.lru_cache(maxsize=2)
def van_henten_responses(seasons: tuple[str, ...] = SEASONS) -> NDArray[np.float64]:
    """The truth: van Henten's own responses on the benchmark states of `seasons`."""
    return responses(VanHentenPrediction(), benchmark_states(seasons))


def response_report(model: PredictionModel, name: str = '',
                    seasons: tuple[str, ...] = SEASONS) -> ResponseReport:
    """Score `model`'s responses against van Henten's on the benchmark states of `seasons`."""
    states = benchmark_states(seasons)
    return ResponseReport(model=name or model.name,
                          true_trajectories=van_henten_responses(seasons),
                          predicted_trajectories=responses(model, states),
                          night=np.array([s.night for s in states]),
                          labels=tuple(s.label for s in states),
                          young=np.array([s.crop == 'young' for s in states]))

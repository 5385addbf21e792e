"""Datasets of closed-loop MPC runs (SPEC §4): scenarios, generation, storage, loading.

An episode is one 40-day crop cycle of the MPC baseline on a piece of a weather record, through
the same in-process loop as `simulate` (and the same core as the ROS graph). Scenarios vary as
the paper describes ("diverse environmental conditions and greenhouse constraints"): each
episode draws its temperature and humidity bounds within agronomic ranges, its initial state,
and small exploratory perturbations of the applied inputs, so that the data excites the
dynamics beyond the MPC's own habits.

That is not enough for a network that an optimiser will query anywhere in the input box: an
MPC's inputs are a narrow function of the state, and a network trained on them alone predicts
nonsense for the input sequences a neural MPC goes looking for (sustained heating at night,
say). With `excitation` every crop cycle gets a second episode whose inputs are random levels
in the input box, each held for a random 1 to 12 h and reached within the rate limits: cheap
(no NLP) and covering the responses to every input in every weather.

Excitation episodes also vary the outdoor CO2: KNMI records carry none and their loader fills a
constant 400 ppm, so a network trained on them alone never learns what outdoor CO2 does (through
ventilation) and meets measured records such as WUR 2014 (343-702 ppm) far outside its inputs'
range: that shift alone made its one-step temperature error 0.9 °C instead of 0.09 °C.

Step responses (`generate_step_responses`) are the data for the input responses themselves:
from random rows of an episode, the plant is run again over a few hours with one input stepped
up or down (held for a random part of the horizon) and everything else as recorded. Paired with
the episode's own continuation they show what that input alone changes, which a network must
get right for an optimiser that moves inputs one at a time; in closed-loop data the inputs move
together with the weather and the state, so their separate effects are confounded.

On-policy episodes (`on_policy`: 'gru', 'lstm') run the neural MPC itself, so that the data (and
its step responses) cover the states and inputs that controller visits and the alternatives it
weighs there: an optimiser seeks out wherever its model errs in its favour, and after one round
of training those places are the neural MPC's own habits (night ventilation, a drier climate),
which neither the van Henten MPC nor random inputs visit often (DAgger's argument).

On disk: DIR/manifest.json (scenarios and generation settings) and one compressed NPZ per
episode, DIR/episodes/<id>.npz with arrays d (T, 4), u (T, 3), y (T, 4) at 900 s, where row t
holds d(t), the u(t) applied over [t, t+1) and y(t); an episode is written atomically, so an
interrupted generation resumes without duplicating or truncating one. Step responses go to
DIR/episodes/<id>.steps.npz (see `StepResponses`), their settings to DIR/step_responses.json.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timedelta
import json
import math
import os
from pathlib import Path
import time
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import (Controller, ControlStatus, EconomicMPC, InputLimits,
                                    Measurement, MPCConfig, OutputBounds, VanHentenPrediction)
from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.plant.integrate import rk4
from greenhouse_ros.plant.plant import ACTUATOR_MAX, X0
from greenhouse_ros.plant.van_henten import output, state_from_output
from greenhouse_ros.sweeps import ExecutorConfig, run_units, Unit
from greenhouse_ros.weather import load_weather, NIGHT_RADIATION, synthetic_weather, Weather
from greenhouse_ros.weather.conversions import co2_ppm_to_density
from greenhouse_ros.weather.synthetic import ar1

FEATURES = ('u_co2', 'u_vent', 'u_heat', 'y_dw', 'y_co2', 'y_temp', 'y_rh',
            'd_rad', 'd_co2', 'd_temp', 'd_hum')
"""Network input features in the order of the public checkpoints (SPEC §4): u, y, d."""
TARGETS = ('y_dw', 'y_co2', 'y_temp', 'y_rh')
"""Network outputs: y one step (900 s) ahead [g m-2, ppm, °C, %]."""


@dataclass(frozen=True)
class Scenario:
    """One episode: which weather, which bounds, which start, which exploration."""

    episode_id: str
    weather: str
    """'synthetic' or a weather file path."""
    start: str
    """First time (UTC): YYYY-MM-DD for a cycle that starts at midnight, else
    YYYY-MM-DDTHH:MM (cycles shorter or longer than whole days)."""
    days: float
    night_temp_c: tuple[float, float]
    day_temp_c: tuple[float, float]
    rh_max_pct: float
    x0: tuple[float, float, float, float]
    """Initial state [kg m-2, kg m-3, °C, kg m-3]."""
    perturbation: float
    """Std of the exploratory input noise, as a fraction of u_max (0: pure MPC)."""
    seed: int
    horizon: int = 24
    policy: str = 'mpc'
    """'mpc': the MPC baseline (with `perturbation`); 'excitation': random held inputs;
    'gru' / 'lstm': the neural MPC with that network (with `perturbation`): data on the
    states and inputs that controller itself visits (on-policy)."""
    checkpoint: str = ''
    """A neural policy's checkpoint (a path without suffix; empty: the shipped model)."""


@dataclass(frozen=True)
class Episode:
    """One episode's arrays at 900 s: d (T, 4), u (T, 3), y (T, 4)."""

    d: NDArray[np.float64]
    u: NDArray[np.float64]
    y: NDArray[np.float64]

    def features(self) -> NDArray[np.float64]:
        """(T, 11) in FEATURES order."""
        return np.hstack([self.u, self.y, self.d])


NEURAL_POLICIES = ('gru', 'lstm')
POLICIES = ('mpc', 'excitation') + NEURAL_POLICIES


def plan_scenarios(weather_paths: list[str], *, days: float = 40.0, seed: int = 0,
                   perturbation: float = 0.05, vary: bool = True,
                   excitation: int = 0, on_policy: tuple[str, ...] = (),
                   policy_checkpoint: str = '') -> list[Scenario]:
    """Cut each record into consecutive `days`-long crop cycles and draw their conditions.

    Weather sources are files or 'synthetic' / 'synthetic:SEED' (a year of the embedded
    generator with that seed). With `excitation` = n, each cycle's MPC episode is followed by
    n excitation episodes (id suffixes '-x', '-x2', ...) on the same weather and initial state;
    with `on_policy` names ('gru', 'lstm'), by one neural-MPC episode each (suffix '-gru', ...;
    the network of `policy_checkpoint`, or the shipped one), with the cycle's bounds and input
    noise. The MPC episodes are the same as without them (the other seeds come from more
    generators).
    """
    for network in on_policy:
        if network not in NEURAL_POLICIES:
            raise ConfigError(f'on_policy={list(on_policy)!r}: {network!r} is not one of '
                              f'{", ".join(NEURAL_POLICIES)}')
    if policy_checkpoint and len(on_policy) != 1:
        raise ConfigError(f'policy_checkpoint={policy_checkpoint!r}: needs exactly one '
                          f'on-policy network, not {list(on_policy)!r}')
    rng = np.random.default_rng(seed)
    excitation_rng = np.random.default_rng([seed, 1])
    policy_rng = np.random.default_rng([seed, 2])
    scenarios = []
    for source in weather_paths:
        record = _open(source, None, None)
        if record.start is None:
            raise ConfigError(f'weather={source!r}: its calendar origin is unknown')
        per_episode = int(round(days * 86400 / record.step_s))
        name = _source_name(source)
        midnight = record.start.replace(hour=0, minute=0, second=0, microsecond=0)
        if midnight < record.start:   # crop cycles start at midnight
            midnight += timedelta(days=1)
        skip = int(round((midnight - record.start).total_seconds() / record.step_s))
        for i in range((len(record) - skip) // per_episode):
            start = midnight + timedelta(days=i * days)
            # The id and the start carry the time of day where a cycle does not begin at
            # midnight: two half-day cycles of one date are two episodes, not one file.
            at_midnight = start.time() == midnight.time()
            day_id = f'{start:%Y%m%d}' if at_midnight else f'{start:%Y%m%dT%H%M}'
            start_text = f'{start:%Y-%m-%d}' if at_midnight else f'{start:%Y-%m-%dT%H:%M}'
            if vary:
                night_low = float(rng.uniform(8.0, 12.0))
                day_low = float(rng.uniform(14.0, 17.0))
                bounds = ((night_low, night_low + rng.uniform(4.0, 6.0)),
                          (day_low, day_low + rng.uniform(4.0, 6.0)), float(rng.uniform(80, 90)))
                x0 = (float(X0[0] * rng.uniform(0.7, 1.5)), float(X0[1] * rng.uniform(0.7, 1.3)),
                      float(rng.uniform(10.0, 18.0)), float(X0[3] * rng.uniform(0.8, 1.2)))
            else:
                bounds = ((10.0, 15.0), (15.0, 20.0), 85.0)
                x0 = tuple(float(v) for v in X0)   # type: ignore[assignment]
            scenarios.append(Scenario(
                episode_id=f'{name}-{day_id}', weather=source,
                start=start_text, days=days, night_temp_c=bounds[0],
                day_temp_c=bounds[1], rh_max_pct=bounds[2], x0=x0,
                perturbation=perturbation if vary else 0.0,
                seed=int(rng.integers(2 ** 31))))
            mpc_episode = scenarios[-1]
            for n in range(int(excitation)):
                suffix = '-x' if n == 0 else f'-x{n + 1}'
                scenarios.append(replace(mpc_episode, episode_id=mpc_episode.episode_id + suffix,
                                         policy='excitation', perturbation=0.0,
                                         seed=int(excitation_rng.integers(2 ** 31))))
            for network in on_policy:
                scenarios.append(replace(mpc_episode,
                                         episode_id=f'{mpc_episode.episode_id}-{network}',
                                         policy=network, checkpoint=policy_checkpoint,
                                         seed=int(policy_rng.integers(2 ** 31))))
    refuse_duplicate_ids(scenarios)
    return scenarios


def refuse_duplicate_ids(scenarios: list[Scenario]) -> None:
    """Two episodes with one id would be one file on disk (and, in parallel, two writers of
    it): a plan that holds any is refused, naming them."""
    seen: dict[str, Scenario] = {}
    for scenario in scenarios:
        first = seen.get(scenario.episode_id)
        seen[scenario.episode_id] = scenario
        if first is not None:
            raise ConfigError(f'episode_id={scenario.episode_id!r}: planned twice (weather '
                              f'{first.weather!r} from {first.start} and {scenario.weather!r} '
                              f'from {scenario.start}); give each weather source once')


_RECORDS: dict[str, Weather] = {}


def synthetic_seed(source: str) -> int | None:
    """The seed of a synthetic weather source: 'synthetic' is seed 0, 'synthetic:7' seed 7;
    None for a file."""
    if source == 'synthetic':
        return 0
    if source.startswith('synthetic:'):
        text = source.split(':', 1)[1]
        if not text.isdigit():
            raise ConfigError(f'weather={source!r}: expected synthetic:SEED with SEED an '
                              'integer >= 0')
        return int(text)
    return None


def _source_name(source: str) -> str:
    """How episode ids name a source: 'synthetic', 'synthetic7' or the file's stem."""
    seed = synthetic_seed(source)
    if seed is None:
        return Path(source).stem
    return 'synthetic' if seed == 0 else f'synthetic{seed}'


def _open(source: str, start: datetime | None, days: float | None) -> Weather:
    seed = synthetic_seed(source)
    if seed is not None:   # the embedded generator; a year of it is 2014 with that seed
        if start is None:   # a whole year to cut seasons from
            return synthetic_weather(start=datetime(2014, 1, 1), days=365, seed=seed)
        return synthetic_weather(start=start, days=days or 40.0, seed=seed)
    if source not in _RECORDS:   # a process reads a file once
        _RECORDS[source] = load_weather(source)
    return _RECORDS[source].select(start=start, days=days) if start else _RECORDS[source]


class PerturbedController:
    """A controller with small exploratory noise on its moves, kept within the input limits."""

    def __init__(self, controller: Controller, fraction: float, seed: int,
                 limits: InputLimits = InputLimits()):
        self.controller, self.fraction, self.limits = controller, fraction, limits
        self.rng = np.random.default_rng(seed)
        self.name = controller.name

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        u, status = self.controller.act(measurement, forecast)
        if self.fraction > 0:
            limits = self.limits
            noisy = u + self.fraction * limits.upper * self.rng.standard_normal(3)
            night = forecast[0, 0] < NIGHT_RADIATION
            u = limits.project(noisy, measurement.u_applied, bool(night))
        return u, status


class ExcitationController:
    """Random input levels, uniform in the input box, each input held for its own random
    `hold_steps` and approached within the rate limits (night CO2 rule kept).

    Guard rails keep the climate in a box far wider than any MPC's bounds but short of the
    absurd (open-loop random heating and CO2 drive the plant to 60 °C and 1e15 ppm, which
    would stretch the scalers a thousandfold): beyond `temp_c` the heating and ventilation
    are pushed the other way, beyond `co2_max_ppm` the CO2 supply stops, for a new hold.
    """

    name = 'excitation'

    def __init__(self, seed: int, limits: InputLimits = InputLimits(),
                 hold_steps: tuple[int, int] = (4, 48), temp_c: tuple[float, float] = (6.0, 32.0),
                 co2_max_ppm: float = 2000.0):
        self.limits, self.hold_steps = limits, hold_steps
        self.temp_c, self.co2_max_ppm = temp_c, co2_max_ppm
        self.rng = np.random.default_rng(seed)
        self.target = np.zeros(3)
        self.remaining = np.zeros(3, dtype=int)

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        renew = self.remaining <= 0
        count = int(renew.sum())
        upper = self.limits.upper
        self.target[renew] = self.rng.uniform(0.0, 1.0, count) * upper[renew]
        self.remaining[renew] = self.rng.integers(self.hold_steps[0], self.hold_steps[1] + 1,
                                                  count)
        _, co2_ppm, temp, _ = measurement.y
        hold = self.hold_steps[0]
        if temp > self.temp_c[1] and self.target[2] > 0:        # too hot: cool down
            self.target[1:], self.remaining[1:] = (upper[1], 0.0), hold
        elif temp < self.temp_c[0] and self.target[2] < upper[2]:   # too cold: warm up
            self.target[1:], self.remaining[1:] = (0.0, upper[2]), hold
        if co2_ppm > self.co2_max_ppm and self.target[0] > 0:
            self.target[0], self.remaining[0] = 0.0, hold
        self.remaining -= 1
        night = bool(forecast[0, 0] < NIGHT_RADIATION)
        u = self.limits.project(self.target, measurement.u_applied, night)
        return u, ControlStatus(ok=True, reason='excitation', solve_time_s=0.0, iterations=0)


OUTDOOR_CO2_PPM = (370.0, 520.0, 40.0, (330.0, 720.0))
"""Excitation episodes' outdoor CO2: a level uniform in [370, 520] ppm per episode plus a slow
AR(1) variation of 40 ppm (15-min correlation 0.98), clipped to [330, 720] ppm."""


def vary_outdoor_co2(weather: Weather, seed: int) -> Weather:
    """The same weather with a randomly varying outdoor CO2 (OUTDOOR_CO2_PPM), in kg m-3."""
    rng = np.random.default_rng(seed)
    low, high, spread, (floor, ceiling) = OUTDOOR_CO2_PPM
    noise = ar1(rng, len(weather), 0.98)
    ppm = np.clip(rng.uniform(low, high) + spread * noise, floor, ceiling)
    d = weather.d.copy()
    d[:, 1] = co2_ppm_to_density(d[:, 2], ppm)
    return replace(weather, d=d, source=f'{weather.source} (outdoor CO2 varied)')


OFFLINE_WALL_TIME_S = math.inf
"""An episode's MPC solves without a time budget: an episode is offline data, the same on
any machine and executor. With the real-time 2 s, a solve stretched past it by a busy
machine makes the fallback act and the data differ (once, with the test suite and three
trainings on two cores, a Ray worker's episode differed from this process's; a stretched
solve is the likeliest cause, not proven)."""


def run_episode(scenario: Scenario, progress: Callable[[int], None] | None = None) -> Episode:
    """Run one scenario's closed loop and return its arrays (T = steps + 1 rows)."""
    weather = _open(scenario.weather, datetime.fromisoformat(scenario.start), scenario.days)
    if scenario.policy not in POLICIES:
        raise ConfigError(f'{scenario.episode_id}: policy={scenario.policy!r}, expected one of '
                          f'{", ".join(POLICIES)}')
    controller: ExcitationController | PerturbedController
    bounds = OutputBounds(night_temp_c=scenario.night_temp_c, day_temp_c=scenario.day_temp_c,
                          rh_max_pct=scenario.rh_max_pct)
    if scenario.policy == 'excitation':
        controller = ExcitationController(scenario.seed)
        weather = vary_outdoor_co2(weather, scenario.seed + 1)
    elif scenario.policy in NEURAL_POLICIES:
        # The neural MPC as the CLI and the nodes make it (its fallbacks included); wiring is
        # the one place that maps a name to a controller. Imported here: it loads torch.
        from greenhouse_ros.wiring import make_controller, neural_mpc_config
        base = neural_mpc_config(scenario.policy, scenario.checkpoint)
        neural = make_controller(scenario.policy, horizon=scenario.horizon,
                                 max_wall_time_s=OFFLINE_WALL_TIME_S,
                                 checkpoint=scenario.checkpoint,
                                 mpc_config=replace(base, bounds=bounds, parallel_threads=1))
        controller = PerturbedController(neural, scenario.perturbation, scenario.seed)
    else:
        mpc = EconomicMPC(VanHentenPrediction(),
                          MPCConfig(horizon=scenario.horizon, bounds=bounds,
                                    max_wall_time_s=OFFLINE_WALL_TIME_S))
        controller = PerturbedController(mpc, scenario.perturbation, scenario.seed)
    trajectory = run_closed_loop(controller, weather, x0=np.array(scenario.x0),
                                 forecast_steps=scenario.horizon, progress=progress)
    u = trajectory.u.copy()
    u[-1] = u[-2]   # the final row has no input; hold the last one so every row is finite
    return Episode(d=trajectory.d, u=u, y=trajectory.y)


def _episode_unit(scenario: Scenario, records: dict[str, Weather]) -> tuple[Episode, float]:
    """A sweep unit: one episode and the CPU seconds it took, from weather records the driver
    loaded (a cluster's worker need not see the driver's files)."""
    _RECORDS.update(records)
    cpu = time.process_time()
    episode = run_episode(scenario)
    return episode, time.process_time() - cpu


def _write_episode(episode: Episode, target: Path) -> None:
    partial = target.with_suffix('.partial.npz')
    np.savez_compressed(partial, d=episode.d, u=episode.u, y=episode.y)
    os.replace(partial, target)   # atomic: a file is either whole or absent


@dataclass
class Generated:
    """What `generate_dataset` made: the episodes' ids and, per policy, their cost."""

    ids: list[str] = field(default_factory=list)
    steps: dict[str, int] = field(default_factory=dict)
    """Control steps of 900 s made, per policy ('mpc', 'excitation')."""
    cpu_s: dict[str, float] = field(default_factory=dict)
    """CPU seconds of the units that made them, wherever they ran, per policy."""

    def add(self, scenario: Scenario, steps: int, cpu_s: float) -> None:
        self.ids.append(scenario.episode_id)
        self.steps[scenario.policy] = self.steps.get(scenario.policy, 0) + steps
        self.cpu_s[scenario.policy] = self.cpu_s.get(scenario.policy, 0.0) + cpu_s

    def steps_per_core_second(self, policy: str) -> float:
        cpu = self.cpu_s.get(policy, 0.0)
        return self.steps.get(policy, 0) / cpu if cpu > 0 else math.nan


def generate_dataset(scenarios: list[Scenario], out: str | Path, *, jobs: int = 1,
                     executor: ExecutorConfig | None = None,
                     progress: Callable[[str], None] | None = None) -> Generated:
    """Generate every missing episode of `scenarios` into `out`.

    Resumable: episodes already on disk are kept, partial files of an interrupted run are
    redone; the manifest must describe the same scenarios. Each episode is a unit of
    `executor` (default: `jobs` local processes); this process writes its file. An episode that
    fails does not stop the others (SweepError names it after the rest are written).
    """
    refuse_duplicate_ids(scenarios)
    executor = executor or ExecutorConfig(jobs=jobs)
    out = Path(out)
    episodes = out / 'episodes'
    episodes.mkdir(parents=True, exist_ok=True)
    manifest = out / 'manifest.json'
    planned = {'features': list(FEATURES), 'step_s': 900.0,
               'scenarios': [asdict(s) for s in scenarios]}
    if manifest.exists():
        existing = json.loads(manifest.read_text())
        for old in existing['scenarios']:   # manifests from before these fields
            old.setdefault('policy', 'mpc')
            old.setdefault('checkpoint', '')
        if existing['scenarios'] != json.loads(json.dumps(planned['scenarios'])):
            raise ConfigError(f'{manifest}: a different dataset is already there; choose '
                              'another --out or the same settings')
    else:
        manifest.write_text(json.dumps(planned, indent=1) + '\n')
    for stale in episodes.glob('*.partial.npz'):
        stale.unlink()
    todo = [s for s in scenarios if not (episodes / f'{s.episode_id}.npz').exists()]
    files = sorted({s.weather for s in todo if synthetic_seed(s.weather) is None})
    records = {source: _open(source, None, None) for source in files}
    done = Generated()
    units = [Unit(f'episode {s.episode_id}', s) for s in todo]
    for unit, (episode, cpu_s) in run_units(_episode_unit, units, executor, shared=records):
        _write_episode(episode, episodes / f'{unit.args.episode_id}.npz')
        done.add(unit.args, len(episode.y) - 1, cpu_s)
        if progress:
            progress(unit.args.episode_id)
    return done


def load_dataset(folder: str | Path) -> list[Episode]:
    """The episodes of a dataset folder, in manifest order (missing ones skipped)."""
    folder = Path(folder)
    manifest = json.loads((folder / 'manifest.json').read_text())
    episodes = []
    for scenario in manifest['scenarios']:
        path = folder / 'episodes' / f'{scenario["episode_id"]}.npz'
        if path.exists():
            with np.load(path) as data:
                episodes.append(Episode(d=data['d'], u=data['u'], y=data['y']))
    return episodes


@dataclass(frozen=True)
class StepResponses:
    """Branches of one episode: from row `start`, the recorded inputs with one input stepped.

    Attributes:
        start: first row t0 of each branch (K,); the branch shares the episode's rows up to t0.
        u: the branch's inputs over rows t0..t0+H-1 (K, H, 3); the episode's, but for `input`.
        y: the plant's outputs at rows t0..t0+H along the branch (K, H+1, 4); y[:, 0] is the
            episode's y(t0). Rows of d are the episode's.
        input: which input was stepped (K,), 0..2 in u order.
    """

    start: NDArray[np.int64]
    u: NDArray[np.float64]
    y: NDArray[np.float64]
    input: NDArray[np.int64]

    @property
    def horizon(self) -> int:
        return int(self.u.shape[1])

    def __len__(self) -> int:
        return int(len(self.start))


@dataclass(frozen=True)
class StepResponseConfig:
    """How `generate_step_responses` draws its branches."""

    count: int = 200
    """Branches per episode."""
    horizon: int = 24
    """Steps of 900 s each branch runs (6 h by default: the MPC's horizon)."""
    size: tuple[float, float] = (0.05, 0.3)
    """Range of the step's magnitude, as a fraction of the actuator's maximum; up or down at
    random (the other way where the actuator range leaves no room)."""
    first_row: int = 30
    """No branch starts before this row, so that a window of up to 30 steps precedes it."""
    seed: int = 0
    night_count: int = 0
    """Branches per episode beside `count` that start at night (radiation below
    NIGHT_RADIATION at t0), drawn after those, which stay as they were without them: where
    ventilation answers with outdoor humidity and heat with RH, the night answers the networks
    got wrong (MODEL_CARD). The plain draw has them in proportion: half the rows are nights, a
    sixth of its branches step ventilation at night."""

    def __post_init__(self) -> None:
        require(self.count >= 1, 'count', self.count, '>= 1')
        require(self.night_count >= 0, 'night_count', self.night_count, '>= 0')
        require(self.horizon >= 1, 'horizon', self.horizon, '>= 1')
        require(0 < self.size[0] <= self.size[1] <= 1, 'size', self.size,
                '0 < low <= high <= 1')


def step_responses(episode: Episode, config: StepResponseConfig, seed: int) -> StepResponses:
    """Draw and simulate `config.count` branches of `episode`, and `config.night_count` more
    from night rows (the plant state at a row is the one its outputs determine). Each steps
    one random input up or down by a random amount, held for a random 1..H steps from t0,
    within the actuator range (the other way where the range leaves less than half the room);
    the night CO2 rule of the MPC does not apply: this is the plant's response, which a model
    must know everywhere."""
    rng = np.random.default_rng(seed)
    h, k = config.horizon, config.count
    last = len(episode.y) - h - 1   # a branch's rows end at t0 + h <= T - 1
    if last < config.first_row:
        raise ConfigError(f'episode of {len(episode.y)} rows: too short for step responses '
                          f'of {h} steps after row {config.first_row}')
    start = rng.integers(config.first_row, last + 1, k)
    which = rng.integers(0, 3, k)
    size = rng.uniform(*config.size, k) * ACTUATOR_MAX[which] * rng.choice([-1.0, 1.0], k)
    held = rng.integers(1, h + 1, k)
    if config.night_count:
        # Drawn after the others from the same generator: those stay what they were.
        rows_at_night = config.first_row + np.flatnonzero(
            episode.d[config.first_row:last + 1, 0] < NIGHT_RADIATION)
        if not len(rows_at_night):
            raise ConfigError(f'night_count={config.night_count}: the episode has no night '
                              f'row between {config.first_row} and {last}')
        n = config.night_count
        night_which = rng.integers(0, 3, n)
        start = np.concatenate([start, rng.choice(rows_at_night, n)])
        which = np.concatenate([which, night_which])
        size = np.concatenate([size, rng.uniform(*config.size, n) * ACTUATOR_MAX[night_which]
                               * rng.choice([-1.0, 1.0], n)])
        held = np.concatenate([held, rng.integers(1, h + 1, n)])
        k += n
    rows = start[:, None] + np.arange(h)[None, :]
    base_u, d = episode.u[rows], episode.d[rows]                   # (K, H, 3), (K, H, 4)
    on = np.arange(h)[None, :] < held[:, None]
    chosen = base_u[np.arange(k), :, which]                        # (K, H)
    top = ACTUATOR_MAX[which][:, None]
    up, down = (np.clip(chosen + sign * np.abs(size)[:, None] * on, 0.0, top)
                for sign in (1.0, -1.0))
    # The drawn direction, unless the actuator range cuts it to less than half of the other.
    room_up, room_down = (np.abs(v - chosen).sum(axis=1) for v in (up, down))
    go_up = np.where(size > 0, room_up >= 0.5 * room_down, room_down < 0.5 * room_up)
    u = base_u.copy()
    u[np.arange(k), :, which] = np.where(go_up[:, None], up, down)
    x_base = np.asarray(state_from_output(episode.y[start].T), dtype=float)   # (4, K)
    x_step = x_base.copy()
    y = np.empty((k, h + 1, 4))
    y[:, 0] = episode.y[start]
    replay = np.empty((k, h, 4))
    with np.errstate(all='ignore'):
        for j in range(h):
            x_base = rk4(x_base, base_u[:, j].T, d[:, j].T)
            x_step = rk4(x_step, u[:, j].T, d[:, j].T)
            replay[:, j] = np.asarray(output(x_base)).T
            y[:, j + 1] = np.asarray(output(x_step)).T
    # The episode's own rows must be what the plant gives again from the same state; where it
    # clamped a state, they are not, and the branch is dropped.
    recorded = episode.y[rows + 1]
    same = np.all(np.abs(replay - recorded) <= 1e-6 * (1 + np.abs(recorded)), axis=(1, 2)) & \
        np.all(np.isfinite(y), axis=(1, 2))
    return StepResponses(start=start[same], u=u[same], y=y[same], input=which[same])


def _steps_path(folder: Path, episode_id: str) -> Path:
    return folder / 'episodes' / f'{episode_id}.steps.npz'


def _step_response_unit(args: tuple[str, Episode, StepResponseConfig, int],
                        shared: object) -> StepResponses:
    """A sweep unit: one episode's branches."""
    _, episode, config, seed = args
    return step_responses(episode, config, seed)


def generate_step_responses(folder: str | Path, config: StepResponseConfig = StepResponseConfig(),
                            progress: Callable[[str], None] | None = None, *,
                            executor: ExecutorConfig | None = None) -> dict[str, int]:
    """Write step responses for every episode of a dataset that has none yet, each episode a
    unit of `executor` (default: this process); returns the branches written, by episode id
    (fewer than drawn where the plant clamped a state). The settings are kept in
    DIR/step_responses.json; other settings are refused."""
    folder = Path(folder)
    settings = folder / 'step_responses.json'
    planned = asdict(config)
    if settings.exists():
        # Settings files written before night_count existed had none: zero.
        if {'night_count': 0, **json.loads(settings.read_text())} != \
                json.loads(json.dumps(planned)):
            raise ConfigError(f'{settings}: step responses with other settings are already '
                              'there; choose the same settings or another dataset')
    else:
        settings.write_text(json.dumps(planned, indent=1) + '\n')
    manifest = json.loads((folder / 'manifest.json').read_text())
    units = []
    for index, scenario in enumerate(manifest['scenarios']):
        episode_id = scenario['episode_id']
        source = folder / 'episodes' / f'{episode_id}.npz'
        if not source.exists() or _steps_path(folder, episode_id).exists():
            continue
        with np.load(source) as data:
            episode = Episode(d=data['d'], u=data['u'], y=data['y'])
        seed = int(np.random.SeedSequence([config.seed, index]).generate_state(1)[0])
        units.append(Unit(f'step responses {episode_id}', (episode_id, episode, config, seed)))
    done: dict[str, int] = {}
    for unit, branches in run_units(_step_response_unit, units, executor or ExecutorConfig()):
        episode_id = unit.args[0]
        target = _steps_path(folder, episode_id)
        partial = target.with_suffix('.partial.npz')
        np.savez_compressed(partial, **asdict(branches))
        os.replace(partial, target)   # atomic, as the episodes
        done[episode_id] = len(branches)
        if progress:
            progress(episode_id)
    return done


def load_step_responses(folder: str | Path) -> list[StepResponses | None]:
    """The step responses of a dataset's episodes, aligned with `load_dataset(folder)` (None
    for an episode without them)."""
    folder = Path(folder)
    manifest = json.loads((folder / 'manifest.json').read_text())
    found: list[StepResponses | None] = []
    for scenario in manifest['scenarios']:
        episode_id = scenario['episode_id']
        if not (folder / 'episodes' / f'{episode_id}.npz').exists():
            continue
        path = _steps_path(folder, episode_id)
        if path.exists():
            with np.load(path) as data:
                found.append(StepResponses(**{k: data[k] for k in data.files}))
        else:
            found.append(None)
    return found

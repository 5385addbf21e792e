"""Configuration of the ROS graph's nodes, as dataclasses (no rclpy).

Field names are the ROS parameter names, the keys of config/<node>.yaml and the flags of
`greenhouse-ros run`, so validation lives here once; each field's description (with its unit)
becomes the parameter's description, and `range` its allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from datetime import datetime
from typing import Any

from greenhouse_ros.bag.contract import is_run_id, RUN_ID_RULE
from greenhouse_ros.control.prediction import NETWORK_BACKENDS
from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.plant.plant import X0


def _param(default: Any, description: str, range: tuple[float, float] | None = None) -> Any:
    metadata = {'description': description, 'range': range}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=metadata)
    return field(default=default, metadata=metadata)


def parse_start(value: str) -> datetime | None:
    """'' -> None, 'YYYY-MM-DD' -> datetime, anything else -> ConfigError."""
    if not value:
        return None
    try:
        return datetime.strptime(value, '%Y-%m-%d')
    except ValueError:
        raise ConfigError(f'start={value!r}: expected YYYY-MM-DD') from None


def _check_fields(config: Any) -> None:
    """Every field with a `range` inside it, and the run identity well-formed."""
    for f in fields(config):
        bounds = f.metadata.get('range')
        if bounds is not None:
            value = getattr(config, f.name)
            require(bounds[0] <= value <= bounds[1], f.name, value,
                    f'must be in [{bounds[0]}, {bounds[1]}]')
    run_id = getattr(config, 'run_id', '')
    require(not run_id or is_run_id(run_id), 'run_id', run_id, f"'' or {RUN_ID_RULE}")


def _run_id() -> Any:
    return _param('', 'identity of the run this node belongs to: it sends it in every message '
                      "and takes only messages that carry the same ('' : a node on its own, "
                      'whose peers name no run either); `greenhouse-ros run` draws one per run')


@dataclass(frozen=True)
class WeatherReplayerConfig:
    """weather_replayer: owns the simulated clock and publishes weather and forecasts."""

    weather: str = _param('synthetic', "'synthetic' (embedded default) or a weather file path")
    start: str = _param('', 'first day YYYY-MM-DD; empty: 2014-02-09 (synthetic) or file start')
    days: float = _param(40.0, 'season length [days]', (0.01, 3660.0))
    seed: int = _param(0, 'seed of the synthetic weather', (0, 2 ** 31 - 1))
    horizon: int = _param(24, 'forecast length [steps of 900 s]', (1, 96))
    real_time_factor: float = _param(
        0.0, 'simulated seconds per wall second; 0 = lock-step (as fast as the loop allows)',
        (0.0, 1e6))
    step_timeout_s: float = _param(
        30.0, 'lock-step: re-publish the step after this wall time without an applied control '
              '[s]', (0.1, 3600.0))
    startup_timeout_s: float = _param(
        60.0, 'wait at most this long for the other nodes before step 0 [s]', (0.0, 3600.0))
    wait_for_graph: bool = _param(True, 'wait for plant, controller and recorder before step 0')
    run_id: str = _run_id()

    def __post_init__(self) -> None:
        _check_fields(self)
        parse_start(self.start)


@dataclass(frozen=True)
class PlantSimConfig:
    """plant_sim: the van Henten plant."""

    initial_state: list[float] = _param(
        [float(v) for v in X0],
        'x(0): dry weight [kg m-2], CO2 [kg m-3], temperature [°C], humidity [kg m-3]')
    reader_timeout_s: float = _param(
        10.0, "measure step 0 once each writer has matched the graph's readers of its topic, "
              'waiting at most this long [s] (0: at once): a recorder matched later would '
              'record step 0 after later steps', (0.0, 3600.0))
    run_id: str = _run_id()

    def __post_init__(self) -> None:
        _check_fields(self)
        require(len(self.initial_state) == 4, 'initial_state', self.initial_state,
                'four values')


@dataclass(frozen=True)
class NMPCControllerConfig:
    """nmpc_controller: the MPC (or the rule-based baseline) behind the control topic."""

    model: str = _param('van_henten', "prediction model: 'van_henten' (the MPC baseline), "
                                      "'gru' or 'lstm' (the neural MPC) or 'rule' (the "
                                      'thermostat, no prediction)')
    horizon: int = _param(24, 'prediction horizon [steps of 900 s]', (1, 96))
    max_wall_time_s: float = _param(2.0, 'time budget per solve [s]', (0.01, 600.0))
    backend: str = _param('casadi', "network inside the NLP: 'casadi' (CasADi symbols) or "
                                    "'l4casadi' (the PyTorch module via L4CasADi)")
    checkpoint: str = _param('', 'gru/lstm checkpoint path without suffix; empty: the shipped '
                                 'model')
    generated_code: bool = _param(False, "the NLP's functions compiled to C for IPOPT, built "
                                         'before the node subscribes (minutes the first time, '
                                         'then cached)')
    run_id: str = _run_id()

    def __post_init__(self) -> None:
        _check_fields(self)
        require(self.model in MODELS, 'model', self.model, f'one of {", ".join(MODELS)}')
        require(self.backend in NETWORK_BACKENDS, 'backend', self.backend,
                f'one of {", ".join(NETWORK_BACKENDS)}')


MODEL_OF_CONTROLLER = {'mpc': 'van_henten', 'gru': 'gru', 'lstm': 'lstm', 'rule': 'rule'}
"""nmpc_controller's `model` for each controller name of the CLI (wiring.CONTROLLERS)."""
CONTROLLER_OF_MODEL = {model: name for name, model in MODEL_OF_CONTROLLER.items()}
MODELS = tuple(CONTROLLER_OF_MODEL)


@dataclass(frozen=True)
class MetricsRecorderConfig:
    """metrics_recorder: writes the run to MCAP and publishes running scores."""

    bag_path: str = _param(
        '', 'MCAP file to write, in a folder of its own (a rosbag2 bag); '
            'empty: bags/run-<wall time>/run.mcap')
    metrics_period_steps: int = _param(4, 'publish running scores every N steps', (1, 10000))
    scenario: str = _param('', 'scenario name stored in the bag metadata')
    controller: str = _param('', 'controller name stored in the bag metadata')
    start: str = _param('', 'season start YYYY-MM-DD stored in the bag metadata')
    chunk_size_kib: int = _param(256, 'MCAP chunk size [KiB]; a cut-off file loses at most one',
                                 (1, 65536))
    run_id: str = _run_id()

    def __post_init__(self) -> None:
        _check_fields(self)
        parse_start(self.start)

"""The message contract of the ROS graph (SPEC §7), in pure Python: topics, fields, encoding.

Every topic between the nodes is a std_msgs/msg/Float64MultiArray holding a row-major table:

    layout.dim[0] = (label 'sample' or 'step_ahead', size R, stride R * (F + 1))
    layout.dim[1] = (label 'step,<field 1>,...,<field F>', size F + 1, stride F + 1)
    layout.dim[2] = (label 'run:<run id>', size 1, stride 1)     only in a run's graph
    layout.data_offset = 0
    data = R rows of [step, field 1, ..., field F]

so each row carries the simulated step it belongs to (step k is time k * 900 s) and the layout
names every field. The third dimension (a trivial axis of size 1: the data and the first two
dimensions read the same with or without it) names the run whose node sent the message, so
that two graphs on one ROS domain, a replayed bag or a stray node do not steer each other
(`require_run`). It is an identity, not a proof: anyone who hears the traffic can copy it
(README, "DDS security"). Vector topics have one row; the forecast has one row per step
ahead, row i carrying step k + i. `/clock` is rosgraph_msgs/msg/Clock. A bag can be scored
from this alone.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import re
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ContractError
from greenhouse_ros.plant.names import DISTURBANCE_NAMES, INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES
from greenhouse_ros.plant.plant import ACTUATOR_MAX
from greenhouse_ros.weather.weather import VALID_RANGE

CLOCK_TOPIC = '/clock'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DIAGNOSTICS_TOPIC = '/diagnostics'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
"""Each node's health per step (greenhouse_ros.diagnostics): one DiagnosticStatus named
'<node>: <task>', the header stamped with the step's simulated time."""

STATUS_FIELDS = ('solve_time_s', 'iterations', 'ok', 'fallback', 'out_of_training_range')
"""Controller status: solve time [s], solver iterations, 1 if the controller's own decision,
fallback code (FALLBACK_CODES), 1 if the measured or forecast values the decision rests on lie
outside the prediction network's training range (ControlStatus.warning)."""
FALLBACK_CODES = {'': 0, 'previous_plan': 1, 'hold': 2, 'van_henten_mpc': 3, 'rule': 4}
"""Codes of the status' fallback field: none, the controller's previous plan, held input, the
van Henten MPC's decision, the thermostat's (the last two back up a neural MPC). A missed
deadline in real-time mode shows in the bag as an applied control without a matching control."""
METRIC_FIELDS = ('temp_violation_pct', 'hum_violation_pct', 'epi_hfl_m2', 'dry_matter_g_m2',
                 'heating_kwh_m2', 'co2_kg_m2', 'rejected_messages')
"""Running scores published by metrics_recorder (units in the names, SPEC §6)."""

PLAUSIBLE: dict[str, tuple[float, float]] = {
    **VALID_RANGE,                                    # outdoor weather, as its loaders hold it
    'y_dw': (0.0, 2000.0), 'y_co2': (0.0, 10000.0),  # g m-2, ppm
    'y_temp': (-40.0, 70.0), 'y_rh': (0.0, 150.0),   # °C, % (the model knows no condensation)
    'x_dw': (0.0, 2.0), 'x_co2': (0.0, 0.02),        # kg m-2, kg m-3
    'x_temp': (-40.0, 70.0), 'x_hum': (0.0, 0.1),    # °C, kg m-3
    # Inputs: a value the plant would saturate is still a control; ten times the actuator's
    # maximum, or below minus its maximum, is a fault.
    **{name: (-float(high), 10.0 * float(high)) for name, high in zip(INPUT_NAMES, ACTUATOR_MAX)},
    'solve_time_s': (0.0, 3600.0), 'iterations': (0.0, 1e6), 'ok': (0.0, 1.0),
    'fallback': (0.0, float(max(FALLBACK_CODES.values()))), 'out_of_training_range': (0.0, 1.0),
    'temp_violation_pct': (0.0, 100.0), 'hum_violation_pct': (0.0, 100.0),
    'epi_hfl_m2': (-1000.0, 1000.0), 'dry_matter_g_m2': (0.0, 2000.0),
    'heating_kwh_m2': (0.0, 1e5), 'co2_kg_m2': (0.0, 1e4), 'rejected_messages': (0.0, 1e15),
}
"""Physical range of every contract field [its unit]: a receiver rejects (and counts) a
message with a value outside, as it does a non-finite one, so that a 1e308 or a -50 °C
measurement never becomes a row of the record (decode; encode checks finiteness only, so a
node never fails on its own output)."""


@dataclass(frozen=True)
class Topic:
    """One topic of the contract: its name, the fields of a row, and whether rows > 1."""

    name: str
    fields: tuple[str, ...]
    rows_label: str = 'sample'

    @property
    def labels(self) -> str:
        return ','.join(('step', *self.fields))


WEATHER = Topic('/greenhouse/weather', DISTURBANCE_NAMES)
"""d(k) [W m-2, kg m-3, °C, kg m-3], published by weather_replayer at each step."""
FORECAST = Topic('/greenhouse/weather_forecast', DISTURBANCE_NAMES, 'step_ahead')
"""d(k), ..., d(k+N-1) over the controller's horizon, by weather_replayer."""
MEASUREMENT = Topic('/greenhouse/measurement', OUTPUT_NAMES)
"""y(k) [g m-2, ppm, °C, %], by plant_sim."""
STATE = Topic('/greenhouse/state', STATE_NAMES)
"""x(k) [kg m-2, kg m-3, °C, kg m-3], by plant_sim."""
CONTROL = Topic('/greenhouse/control', INPUT_NAMES)
"""u(k) requested by the controller [mg m-2 s-1, mm s-1, W m-2], by nmpc_controller."""
APPLIED_CONTROL = Topic('/greenhouse/applied_control', INPUT_NAMES)
"""u(k) the plant applies over [k, k+1), by plant_sim: the truth a bag is scored on."""
CONTROLLER_STATUS = Topic('/greenhouse/controller_status', STATUS_FIELDS)
"""How u(k) was decided, by nmpc_controller."""
METRICS = Topic('/greenhouse/metrics', METRIC_FIELDS)
"""Running scores up to step k, by metrics_recorder."""

TOPICS = (WEATHER, FORECAST, MEASUREMENT, STATE, CONTROL, APPLIED_CONTROL, CONTROLLER_STATUS,
          METRICS)
BY_NAME = {t.name: t for t in TOPICS}


RUN_LABEL_PREFIX = 'run:'
RUN_ID_PATTERN = re.compile(r'[0-9A-Za-z_-]{1,64}')
"""A run identity: 1-64 letters, digits, '_' or '-' (`greenhouse-ros run` draws 'r' and 16 hex
digits)."""


RUN_ID_KEY = 'run_id'
"""Key of the run identity among a /diagnostics status' values (a node of a run adds it)."""


RUN_ID_RULE = '1-64 letters, digits, _ or -'


def is_run_id(text: str) -> bool:
    """Whether `text` is a run identity (RUN_ID_PATTERN)."""
    return RUN_ID_PATTERN.fullmatch(text) is not None


def check_run_id(run_id: str, field: str = 'run_id') -> str:
    """`run_id` itself if it is '' (no run) or a valid identity, else ContractError."""
    if run_id and not is_run_id(run_id):
        raise ContractError(f'{field}={run_id!r}: expected {RUN_ID_RULE}')
    return run_id


@dataclass(frozen=True)
class Sample:
    """A decoded message: its step and its values, (F,) for vectors or (R, F) for tables."""

    step: int
    values: NDArray[np.float64]
    run_id: str = ''
    """The run whose node sent it ('' if the message names none)."""


class ForeignMessageError(ContractError):
    """A message of the contract sent by a node of another run (or of none)."""


Dimension = tuple[str, int, int]
"""(label, size, stride) of a MultiArrayDimension."""


def encode(topic: Topic, step: int, values: Sequence[float] | NDArray[np.float64],
           run_id: str = '') -> tuple[list[Dimension], list[float]]:
    """Layout dimensions and data of a message of `topic` for step k, sent by a node of run
    `run_id` ('' : of no run, two dimensions only).

    Raises:
        ContractError: wrong number of values, a non-finite value (named by field), or a
            malformed run identity.
    """
    dims, table = encode_table(topic, step, values, run_id)
    return list(dims), table.ravel().tolist()


def encode_table(topic: Topic, step: int, values: Sequence[float] | NDArray[np.float64],
                 run_id: str = '') -> tuple[tuple[Dimension, ...], NDArray[np.float64]]:
    """`encode` with the data as a (rows, 1 + fields) array and the dimensions as a tuple (a
    topic's are the same every step: CDR writers cache their bytes)."""
    table = np.atleast_2d(np.asarray(values, dtype=float))
    width = len(topic.fields)
    if table.shape[1] != width or (topic.rows_label == 'sample' and table.shape[0] != 1):
        raise ContractError(f'{topic.name}: {table.shape} values, expected {width} fields '
                            f'{topic.fields}')
    _check_values(topic, step, table, plausible=False)
    rows = table.shape[0]
    data = np.empty((rows, width + 1))
    data[:, 0] = step + np.arange(rows)
    data[:, 1:] = table
    return _layout(topic, rows, check_run_id(run_id)), data


@functools.lru_cache(maxsize=1024)
def _layout(topic: Topic, rows: int, run_id: str) -> tuple[Dimension, ...]:
    width = len(topic.fields)
    dims = ((topic.rows_label, rows, rows * (width + 1)), (topic.labels, width + 1, width + 1))
    return (*dims, (RUN_LABEL_PREFIX + run_id, 1, 1)) if run_id else dims


def decode(topic: Topic, dims: Sequence[Dimension],
           data: Sequence[float] | NDArray[np.float64], data_offset: int = 0) -> Sample:
    """Check a message against the contract and return its step and values.

    Raises:
        ContractError: naming the topic, the field and the value that break the contract.
    """
    rows, run_id = check_layout(topic, dims, len(data), data_offset)
    return check_data(topic, np.asarray(data, dtype=float).reshape(rows, len(topic.fields) + 1),
                      run_id)


def check_layout(topic: Topic, dims: Sequence[Dimension], n_data: int,
                 data_offset: int = 0) -> tuple[int, str]:
    """The rows and run identity a message's layout (of `n_data` values) describes: the half
    of `decode` that does not read the values, so a layout seen valid once need not be
    checked again (bag/cdr.py's TopicReader).

    Raises:
        ContractError: naming the topic and what in the layout breaks the contract.
    """
    width = len(topic.fields) + 1
    if len(dims) not in (2, 3):
        raise ContractError(f'{topic.name}: layout has {len(dims)} dimensions, expected 2, '
                            'or 3 with the run identity')
    run_id = _run_of(topic, dims[2]) if len(dims) == 3 else ''
    (rows_label, rows, rows_stride), (labels, size, stride) = dims[:2]
    if labels != topic.labels:
        raise ContractError(f'{topic.name}: field labels {labels!r}, expected {topic.labels!r}')
    if rows_label != topic.rows_label or size != width or stride != width \
            or rows_stride != rows * width or rows < 1 or data_offset != 0:
        raise ContractError(f'{topic.name}: layout ({rows_label!r}, {rows}, {rows_stride}), '
                            f'({size}, {stride}), offset {data_offset} does not describe '
                            f'{topic.rows_label} rows of {width} values')
    if topic.rows_label == 'sample' and rows != 1:
        raise ContractError(f'{topic.name}: {rows} rows, expected 1')
    if n_data != rows * width:
        raise ContractError(f'{topic.name}: {n_data} values, layout says {rows * width}')
    return rows, run_id


def check_data(topic: Topic, table: NDArray[np.float64], run_id: str = '') -> Sample:
    """The sample of a (rows, 1 + fields) table of a valid layout: the other half of `decode`.

    Raises:
        ContractError: naming the topic, the field and the value that break the contract.
    """
    step = float(table[0, 0])
    if not (math.isfinite(step) and step >= 0 and step == int(step)):
        raise ContractError(f'{topic.name}: step={step!r} is not a step number')
    # (a single row's step is the one just checked: no comparison needed)
    if len(table) > 1 and not np.array_equal(table[:, 0], step + np.arange(len(table))):
        raise ContractError(f'{topic.name}: row steps {table[:, 0].tolist()} are not '
                            f'consecutive from {int(step)}')
    values = table[:, 1:]
    _check_values(topic, int(step), values)
    return Sample(int(step), values[0] if topic.rows_label == 'sample' else values, run_id)


def _run_of(topic: Topic, dim: Dimension) -> str:
    label, size, stride = dim
    run_id = label[len(RUN_LABEL_PREFIX):] if label.startswith(RUN_LABEL_PREFIX) else ''
    if not is_run_id(run_id) or size != 1 or stride != 1:
        raise ContractError(f'{topic.name}: third dimension ({label[:80]!r}, {size}, {stride}) '
                            f"is not a run identity ('{RUN_LABEL_PREFIX}<id>', 1, 1)")
    return run_id


def require_run(topic: Topic, sample: Sample, run_id: str) -> Sample:
    """`sample` if a node of run `run_id` sent it ('' : of no run, as a node started on its own
    names none), else ForeignMessageError naming both runs."""
    if sample.run_id != run_id:
        raise ForeignMessageError(
            f'{topic.name}: step {sample.step}: from run {sample.run_id or "(none)"}, not '
            f'this run ({run_id or "none"}): a node of another graph on the domain')
    return sample


@functools.cache
def _plausible_range(topic: Topic) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(low, high) of each field of `topic` (PLAUSIBLE), once per topic: every receiver checks
    every message, so this runs some fifteen times a step in the graph."""
    return (np.array([PLAUSIBLE[name][0] for name in topic.fields]),
            np.array([PLAUSIBLE[name][1] for name in topic.fields]))


def _check_values(topic: Topic, step: int, table: NDArray[np.float64], *,
                  plausible: bool = True) -> None:
    """Refuse a non-finite value, then (if `plausible`) one outside its field's range."""
    if plausible:
        low, high = _plausible_range(topic)
        if ((table >= low) & (table <= high)).all():   # the common case: nothing to name
            return
    elif np.isfinite(table).all():
        return
    _refuse_first(topic, step, table, ~np.isfinite(table), lambda col: 'is not finite')
    if plausible:
        _refuse_first(topic, step, table, (table < low) | (table > high),
                      lambda col: f'is outside its plausible range [{low[col]:g}, {high[col]:g}]')


def _refuse_first(topic: Topic, step: int, table: NDArray[np.float64], bad: NDArray[np.bool_],
                  reason: Callable[[int], str]) -> None:
    hits = np.argwhere(bad)
    if hits.size:
        row, col = (int(v) for v in hits[0])
        where = f'[{row}]' if topic.rows_label != 'sample' else ''
        raise ContractError(f'{topic.name}: step {step}{where}: {topic.fields[col]}='
                            f'{float(table[row, col])!r} {reason(col)}')

"""The graph's health, step by step, as ROS diagnostics judge it: OK, WARN or ERROR per node.

The nodes publish these as diagnostic_msgs/DiagnosticArray on /diagnostics (the topic
rqt_robot_monitor and Foxglove's diagnostics panels read); the recorder keeps them in the bag
and `score` reports the worst level per node. This module only decides; it knows no ROS.

Levels (diagnostic_msgs/DiagnosticStatus):
- nmpc_controller: OK when the controller's own optimum was applied within its time budget
  and its inputs were in range; WARN on a fallback to the previous plan, the van Henten MPC or
  the thermostat, on measured or forecast values outside the network's training range, on a
  solve over its wall-time budget, or on rejected input messages; ERROR when no controller
  produced a decision and the previous input was held.
- plant_sim: OK; WARN when a control was saturated to the actuators' range, when no control
  came for a step (the last stayed in force), or on rejected messages; ERROR when the state
  left its admissible box and was clamped (the model is outside what it describes).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntEnum

from greenhouse_ros.control.base import ControlStatus

HARDWARE_ID = 'greenhouse_ros'


class Level(IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels (the message's byte values)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Diagnostic:
    """One DiagnosticStatus: `name` is '<node>: <task>', values are shown as key: value."""

    name: str
    level: Level
    message: str
    values: tuple[tuple[str, str], ...] = ()

    @property
    def node(self) -> str:
        return self.name.split(':', 1)[0]


def controller_diagnostic(step: int, status: ControlStatus, *, max_wall_time_s: float,
                          rejected_messages: int = 0) -> Diagnostic:
    """The controller's health at `step` from its decision's status and the input messages
    it rejected since the previous step."""
    problems, level = [], Level.OK
    if not status.ok:
        level = Level.ERROR if status.fallback == 'hold' else Level.WARN
        problems.append(f'{status.reason or "not solved"}; fallback {status.fallback or "none"}')
    if status.solve_time_s > max_wall_time_s:
        level = max(level, Level.WARN)
        problems.append(f'solve {status.solve_time_s * 1e3:.0f} ms over the '
                        f'{max_wall_time_s * 1e3:.0f} ms budget')
    if status.warning:
        level = max(level, Level.WARN)
        problems.append(f'outside the training range: {status.warning}')
    if rejected_messages:
        level = max(level, Level.WARN)
        problems.append(f'{rejected_messages} input messages rejected')
    message = '; '.join(problems) or f'solved in {status.solve_time_s * 1e3:.1f} ms'
    return Diagnostic('nmpc_controller: decision', level, message, (
        ('step', str(step)), ('solve_time_ms', f'{status.solve_time_s * 1e3:.3f}'),
        ('iterations', str(status.iterations)), ('ok', str(status.ok).lower()),
        ('fallback', status.fallback or 'none'), ('reason', status.reason),
        ('out_of_training_range', str(bool(status.warning)).lower()),
        ('rejected_messages', str(rejected_messages))))


def plant_diagnostic(step: int, *, clamped: Iterable[str] = (), saturated: bool = False,
                     missed_control: bool = False, rejected_messages: int = 0) -> Diagnostic:
    """The plant's health over the step that ended at `step`."""
    clamped = tuple(clamped)
    problems, level = [], Level.OK
    if clamped:
        level = Level.ERROR
        problems.append(f'state clamped: {", ".join(clamped)}')
    if saturated:
        level = max(level, Level.WARN)
        problems.append('control saturated to the actuator range')
    if missed_control:
        level = max(level, Level.WARN)
        problems.append('no control for the step: the last one stayed in force')
    if rejected_messages:
        level = max(level, Level.WARN)
        problems.append(f'{rejected_messages} messages rejected')
    return Diagnostic('plant_sim: plant', level, '; '.join(problems) or 'ok', (
        ('step', str(step)), ('clamped', ','.join(clamped) or 'none'),
        ('saturated', str(saturated).lower()), ('missed_control', str(missed_control).lower()),
        ('rejected_messages', str(rejected_messages))))


@dataclass
class NodeHealth:
    """What a bag's /diagnostics say of one node: the worst level, statuses per level, and the
    first message at the worst level (where it first went wrong)."""

    worst: Level = Level.OK
    counts: dict[str, int] = field(default_factory=lambda: {lv.name: 0 for lv in Level})
    first_worst: str = ''

    def add(self, level: Level, message: str) -> None:
        self.counts[level.name] += 1
        if level > self.worst:
            self.worst, self.first_worst = level, message

    def as_dict(self) -> dict[str, object]:
        return {'worst': self.worst.name, 'statuses': dict(self.counts),
                'first_worst': self.first_worst}

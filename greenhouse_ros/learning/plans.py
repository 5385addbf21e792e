"""Dataset plans (config/datasets/<name>.yaml): a whole `dataset` command as a named file.

A plan holds what `greenhouse-ros dataset` takes on its command line: the weather sources
(files, relative to the working directory, or 'synthetic:SEED'), the crop-cycle length, the
seed, the exploration and the step responses. `dataset --plan NAME --out DIR` generates it,
resumably, on any executor; `paper-scale` is the paper's 20 years of MPC data.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from greenhouse_ros.config_files import named_file, read_mapping
from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.learning.dataset import plan_scenarios, Scenario

PLANS = ('paper-scale',)
"""The plans shipped with the package."""
PAPER_SAMPLES = 701_200
"""The paper's training data: 20 years of MPC closed loops at 15 min (SPEC §4)."""


@dataclass(frozen=True)
class DatasetPlan:
    """What one `dataset` run generates (the fields are its command-line options)."""

    weather: tuple[str, ...]
    days: float = 40.0
    seed: int = 0
    perturbation: float = 0.05
    excitation: int = 0
    on_policy: tuple[str, ...] = ()
    policy_checkpoint: str = ''
    step_responses: int = 0
    step_horizon: int = 24
    step_night_responses: int = 0
    no_variation: bool = False
    name: str = ''
    description: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'on_policy', tuple(self.on_policy))   # a list from YAML/argv
        require(len(self.weather) > 0, 'weather', list(self.weather), 'at least one source')
        require(self.days > 0, 'days', self.days, '> 0')
        require(self.excitation >= 0, 'excitation', self.excitation, '>= 0')
        require(self.step_responses >= 0, 'step_responses', self.step_responses, '>= 0')
        require(self.step_night_responses >= 0, 'step_night_responses',
                self.step_night_responses, '>= 0')
        if self.step_night_responses and not self.step_responses:
            raise ConfigError(f'step_night_responses={self.step_night_responses}: only beside '
                              'step_responses (the branches from any row)')

    def scenarios(self) -> list[Scenario]:
        return plan_scenarios(list(self.weather), days=self.days, seed=self.seed,
                              perturbation=self.perturbation, vary=not self.no_variation,
                              excitation=self.excitation, on_policy=tuple(self.on_policy),
                              policy_checkpoint=self.policy_checkpoint)


OPTIONS = tuple(f.name for f in fields(DatasetPlan) if f.name not in ('name', 'description'))


def plan_path(name: str) -> Path:
    return named_file(name, 'datasets', 'plan', PLANS)


def load_plan(name: str) -> DatasetPlan:
    """A plan by name (config/datasets) or file; unknown keys are refused, naming them."""
    path = plan_path(name)
    data = read_mapping(path, set(OPTIONS) | {'description'}, required=('weather',))
    weather = data['weather']
    if isinstance(weather, str):
        weather = [weather]
    values: dict[str, Any] = {**data, 'weather': tuple(str(w) for w in weather)}
    return DatasetPlan(name=path.stem, **values)


def plan_from_options(plan_name: str | None, given: dict[str, Any]) -> DatasetPlan:
    """The plan of a `dataset` command: a named plan, or the options alone. An option given
    beside a plan is refused, naming it: two answers to one setting are never merged."""
    given = {k: v for k, v in given.items() if v is not None}
    if plan_name is None:
        if 'weather' not in given:
            raise ConfigError('dataset: give --weather (the sources) or --plan (a named plan)')
        return DatasetPlan(**{**given, 'weather': tuple(given['weather'])})
    clash = sorted(given)
    if clash:
        options = ', '.join('--' + k.replace('_', '-') for k in clash)
        raise ConfigError(f'plan={plan_name!r} sets {options} already; drop them or the plan')
    return load_plan(plan_name)

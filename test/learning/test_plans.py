"""Dataset plans: paper-scale is the paper's size, and a plan never merges with options."""

import pytest

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.plans import (load_plan, PAPER_SAMPLES, plan_from_options, PLANS)


@pytest.mark.weather_data
def test_the_paper_scale_plan_is_twenty_years_of_mpc_with_excitation(shared_weather):
    plan = load_plan('paper-scale')
    assert plan.name == 'paper-scale' and 'paper-scale' in PLANS
    assert len(plan.weather) == 20 and not any('2009' in w for w in plan.weather)
    scenarios = plan.scenarios()
    mpc = [s for s in scenarios if s.policy == 'mpc']
    assert len(mpc) == 180 and len(scenarios) == 360
    assert abs(len(mpc) * 3840 - PAPER_SAMPLES) / PAPER_SAMPLES < 0.02
    assert len({s.episode_id for s in scenarios}) == 360


def test_an_option_beside_a_plan_is_refused_naming_it():
    with pytest.raises(ConfigError, match="plan='paper-scale' sets --days, --excitation"):
        plan_from_options('paper-scale', {'days': 2.0, 'excitation': 1, 'seed': None})
    with pytest.raises(ConfigError, match='give --weather'):
        plan_from_options(None, {'days': 2.0})
    plan = plan_from_options(None, {'weather': ['synthetic'], 'days': 2.0, 'seed': None})
    assert plan.weather == ('synthetic',) and plan.days == 2.0 and plan.seed == 0


def test_a_plan_file_with_an_unknown_key_is_refused(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text('weather: [synthetic:3]\ndays: 2\nexcitaton: 1\n')
    with pytest.raises(ConfigError, match="unknown key 'excitaton'"):
        load_plan(str(path))
    path.write_text('weather: synthetic:3\ndays: 2\n')
    plan = load_plan(str(path))
    assert plan.name == 'mine' and [s.episode_id for s in plan.scenarios()][:2] == [
        'synthetic3-20140101', 'synthetic3-20140103']
    with pytest.raises(ConfigError, match="plan='nowhere'"):
        load_plan('nowhere')


def test_on_policy_episodes_come_from_options_and_plan_files_alike(tmp_path):
    from_options = plan_from_options(None, {'weather': ['synthetic:3'], 'days': 20.0,
                                            'on_policy': ['gru'], 'policy_checkpoint': 'm/g'})
    path = tmp_path / 'dagger.yaml'
    path.write_text('weather: synthetic:3\ndays: 20\non_policy: [gru]\n'
                    'policy_checkpoint: m/g\n')
    from_file = load_plan(str(path))
    assert from_options.on_policy == from_file.on_policy == ('gru',)
    scenarios = from_file.scenarios()
    assert scenarios == from_options.scenarios()
    assert [(s.episode_id, s.policy, s.checkpoint) for s in scenarios[:2]] == [
        ('synthetic3-20140101', 'mpc', ''), ('synthetic3-20140101-gru', 'gru', 'm/g')]

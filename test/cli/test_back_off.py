"""`greenhouse-ros back-off` as a user runs it: show, set, clear, and refuse."""

from dataclasses import replace
import re
import shutil

import pytest

from greenhouse_ros.cli.main import main
from greenhouse_ros.learning.checkpoints import checkpoint_files, read_back_off
from greenhouse_ros.learning.default_models import default_checkpoint


@pytest.fixture
def model(tmp_path):
    """A copy of the shipped LSTM (it carries a back-off of its own)."""
    base = tmp_path / 'lstm_copy'
    for source, copy in zip(checkpoint_files(default_checkpoint('lstm')), checkpoint_files(base)):
        shutil.copyfile(source, copy)
    return base


def test_back_off_shows_sets_and_clears_a_checkpoints_margins(model, capsys):
    assert main(['back-off', 'lstm']) == 0
    shown = capsys.readouterr().out
    assert '| temp_c | 0.15 | 0.5 | checkpoint |' in shown
    assert '| output_correction | 0.0 |  | default |' in shown
    assert '| correction_mode | bounds |  | default |' in shown
    assert '| rh_pct | 0.5 | 1.0 | default |' in shown
    assert main(['back-off', str(model), '--rh-pct', '0.3', '0.8', '--co2-ppm', '10', '20']) == 0
    out = capsys.readouterr().out
    assert f'wrote {model}.json' in out and '| co2_ppm | 10.0 | 20.0 | checkpoint |' in out
    assert read_back_off(model) == {'temp_c': [0.15, 0.5], 'rh_pct': [0.3, 0.8],
                                    'co2_ppm': [10.0, 20.0]}   # the others kept
    assert main(['back-off', str(model), '--clear']) == 0
    assert '| temp_c | 0.22 | 0.5 | default |' in capsys.readouterr().out
    assert read_back_off(model) == {}


def test_back_off_sets_the_gain_of_the_offset_free_correction_beside_the_margins(
        model, capsys):
    from greenhouse_ros.wiring import neural_mpc_config
    assert main(['back-off', str(model), '--output-correction', '0.25']) == 0
    assert '| output_correction | 0.25 |  | checkpoint |' in capsys.readouterr().out
    assert read_back_off(model) == {'temp_c': [0.15, 0.5], 'output_correction': 0.25}
    config = neural_mpc_config('lstm', str(model))
    assert config.output_correction == 0.25 and config.tightening.temp_c == (0.15, 0.5)
    assert config.correction_mode == 'bounds'
    assert main(['back-off', str(model), '--correction-mode', 'window']) == 0
    assert '| correction_mode | window |  | checkpoint |' in capsys.readouterr().out
    assert neural_mpc_config('lstm', str(model)) == replace(config, correction_mode='window')
    assert main(['back-off', str(model), '--clear']) == 0
    assert '| output_correction | 0.0 |  | default |' in capsys.readouterr().out


@pytest.mark.parametrize('args, message', [
    (['MODEL', '--output-correction', '1.5'], r'mpc_back_off.output_correction=1.5: a gain in'),
    (['MODEL', '--output-correction', 'nan'], r'mpc_back_off.output_correction=nan: a gain in'),
    (['MODEL', '--correction-mode', 'state'],
     r"mpc_back_off.correction_mode='state': one of bounds, window, window_day_night"),
    (['lstm', '--temp-c', '0.1', '0.5'], "checkpoint='lstm': the shipped model is part of"),
    (['MODEL', '--temp-c', '3', '9'], r'lstm_copy.json: mpc_back_off: tightening.temp_c=\(3.0'),
    (['MODEL', '--rh-pct', '-1', '1'], r'mpc_back_off.rh_pct=\[-1.0, 1.0\]: \[first, last\]'),
    (['MODEL', '--clear', '--temp-c', '0.1', '0.5'], '--clear: with margins to set as well'),
    (['nowhere/model'], 'checkpoint metadata not found: nowhere/model.json'),
])
def test_back_off_refuses_a_bad_request_and_leaves_the_file_as_it_was(
        model, capsys, args, message):
    before = model.with_suffix('.json').read_bytes()
    args = [str(model) if a == 'MODEL' else a for a in args]
    assert main(['back-off', *args]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert model.with_suffix('.json').read_bytes() == before

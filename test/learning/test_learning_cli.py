"""dataset, train and crossval as a user runs them, on a tiny synthetic dataset."""

import json
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

EXE = shutil.which('greenhouse-ros', path=str(Path(sys.executable).parent))


def run(*args):
    result = subprocess.run([EXE, *args], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return result


@pytest.fixture(scope='module')
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp('data') / 'tiny'
    result = run('dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '4',
                 '--out', str(out), '--jobs', '2')
    assert 'generated 4 episodes (192 steps)' in result.stdout
    assert 'holds 4 episodes (192 steps)' in result.stdout
    assert len(list((out / 'episodes').glob('*.npz'))) == 4   # four ids, four files
    again = run('dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '4',
                '--out', str(out))
    assert 'generated 0 episodes' in again.stdout
    return out


def test_night_step_responses_are_a_setting_of_the_dataset(tiny_dataset, tmp_path):
    copy = tmp_path / 'copy'
    (copy / 'episodes').mkdir(parents=True)
    shutil.copy(tiny_dataset / 'manifest.json', copy)
    for episode in (tiny_dataset / 'episodes').glob('*.npz'):
        if not episode.name.endswith('.steps.npz'):
            shutil.copy(episode, copy / 'episodes')
    options = ('dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '4', '--out',
               str(copy), '--step-responses', '6', '--step-horizon', '4')
    # A settings file from before the option means none at night: the same settings.
    (copy / 'step_responses.json').write_text(json.dumps(
        {'count': 6, 'horizon': 4, 'size': [0.05, 0.3], 'first_row': 30, 'seed': 0}))
    assert 'got 6 branches of 4 steps' in run(*options).stdout
    refused = subprocess.run([EXE, *options, '--step-night-responses', '5'],
                             capture_output=True, text=True, timeout=600)
    assert refused.returncode != 0 and 'other settings are already there' in refused.stderr
    for path in [copy / 'step_responses.json', *(copy / 'episodes').glob('*.steps.npz')]:
        path.unlink()
    result = run(*options, '--step-night-responses', '5')
    assert 'got 6 branches and 5 from night rows of 4 steps each' in result.stdout
    # The count printed is of what is on disk.
    from greenhouse_ros.learning.dataset import load_step_responses
    on_disk = sum(len(b) for b in load_step_responses(copy) if b is not None)
    episodes, written, dropped = (int(v) for v in re.search(
        r'(\d+) episodes got .*; (\d+) written \((\d+) dropped', result.stdout).groups())
    assert written == on_disk and written + dropped == episodes * 11 and written > 0
    assert json.loads((copy / 'step_responses.json').read_text())['night_count'] == 5
    lone = subprocess.run([EXE, *options[:-4], '--step-night-responses', '5'],
                          capture_output=True, text=True, timeout=600)
    assert 'step_night_responses=5: only beside step_responses' in lone.stderr


def test_train_writes_a_checkpoint_and_reports_against_persistence(tiny_dataset, tmp_path):
    out = tmp_path / 'gru4'
    result = run('train', '--data', str(tiny_dataset), '--arch', 'gru', '--window', '4',
                 '--batch', '8', '--epochs', '2', '--out', str(out))
    assert '| network, 1 step |' in result.stdout and '| persistence, 1 step |' in result.stdout
    assert '24 steps autoregressive' in result.stdout
    meta = json.loads(out.with_suffix('.json').read_text())
    assert meta['architecture']['window'] == 4 and meta['fold'] == 9
    assert len(meta['history']['train_loss']) >= 1
    assert out.with_suffix('.pt').stat().st_size < 100_000


def test_rollout_training_from_step_responses_and_the_response_report(tiny_dataset, tmp_path):
    result = run('dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '4', '--out',
                 str(tiny_dataset), '--step-responses', '20', '--step-horizon', '8')
    assert 'got 20 branches of 8 steps' in result.stdout
    assert len(list((tiny_dataset / 'episodes').glob('*.steps.npz'))) >= 2
    first = tmp_path / 'gru4'
    result = run('train', '--data', str(tiny_dataset), '--arch', 'gru', '--window', '4',
                 '--epochs', '1', '--fold', '0', '--rollout-horizons', '2', '8',
                 '--pairs-per-epoch', '20', '--out', str(first), '--no-response-report')
    assert 'roll-out phase:' in result.stdout and 'response to a step' not in result.stdout
    meta = json.loads(first.with_suffix('.json').read_text())
    assert meta['rollout']['history']['horizon'] == [2, 8]
    assert 'input_response' not in meta
    # Fine-tuning a checkpoint: no one-step phase, its architecture kept, and the report;
    # not its back-off, a margin measured for the other model's errors.
    run('back-off', str(first), '--temp-c', '0.3', '0.6')
    assert json.loads(first.with_suffix('.json').read_text())['mpc_back_off'] == {
        'temp_c': [0.3, 0.6]}
    second = tmp_path / 'tuned'
    result = run('train', '--data', str(tiny_dataset), '--init', str(first), '--fold', '0',
                 '--rollout-horizons', '8', '--pairs-per-epoch', '20', '--out', str(second))
    assert 'one-step epochs' not in result.stdout and 'Input responses of gru' in result.stdout
    meta = json.loads(second.with_suffix('.json').read_text())
    assert meta['architecture']['window'] == 4 and meta['init']['checkpoint'] == str(first)
    assert 'mpc_back_off' not in meta
    assert [stage['history']['horizon'] for stage in meta['rollout_earlier']] == [[2, 8]]
    assert meta['rollout']['history']['horizon'] == [8]
    response = meta['input_response']
    assert 0 <= response['sign_agreement'] <= 1 and 'dw_co2_day_3h' in response['key_errors']
    assert len(response['pairs']) == 2 * 2 * 3 * 4   # day/night x horizons x inputs x outputs
    # The Jacobian phase: before the roll-out, recorded, and kept by a later fine-tuning.
    third = tmp_path / 'jacobian'
    result = run('train', '--data', str(tiny_dataset), '--init', str(first), '--fold', '0',
                 '--jacobian-steps', '20', '--jacobian-windows', '100', '--jacobian-batch', '16',
                 '--jacobian-young-crop-weight', '4', '--young-crop-below', '12',
                 '--out', str(third), '--no-response-report')
    assert 'Jacobian phase: 20 steps of 16 windows' in result.stdout
    assert "one-step derivative by each input vs the plant's" in result.stdout
    meta = json.loads(third.with_suffix('.json').read_text())
    assert meta['jacobian_phase']['history']['step'][-1] == 20
    assert meta['jacobian_phase']['config']['young_crop_weight'] == 4.0
    assert meta['jacobian_phase']['config']['young_crop_below'] == 12.0
    assert len(meta['test_jacobian']['last_row_error']) == 4
    # Dry weight's one-step change by crop stage, in the report and the record.
    assert "dry weight's change by crop stage" in result.stdout
    stages = meta['test_dry_weight_by_stage']
    assert stages and sum(r['windows'] for r in stages) == meta['test']['samples']
    fourth = tmp_path / 'after'
    run('train', '--data', str(tiny_dataset), '--init', str(third), '--fold', '0',
        '--rollout-horizons', '8', '--pairs-per-epoch', '20', '--out', str(fourth),
        '--rollout-young-crop-weight', '3', '--rollout-correction-gain', '0.25',
        '--rollout-correction-history', '4', '--no-response-report')
    meta = json.loads(fourth.with_suffix('.json').read_text())
    assert meta['rollout']['config']['correction_gain'] == 0.25
    assert meta['rollout']['config']['correction_history'] == 4
    assert meta['jacobian_phase']['config']['steps'] == 20 and 'rollout' in meta
    assert meta['rollout']['config']['young_crop_weight'] == 3.0
    assert meta['rollout']['config']['young_crop_below'] == 10.0
    wrong = subprocess.run([EXE, 'train', '--data', str(tiny_dataset), '--init', str(first),
                            '--window', '6', '--out', str(tmp_path / 'x')],
                           capture_output=True, text=True, timeout=600)
    assert wrong.returncode == 2 and 'window=6' in wrong.stderr


def test_average_of_two_seeds_fine_tuned_from_one_checkpoint(tiny_dataset, tmp_path):
    import torch
    base = tmp_path / 'base'
    run('train', '--data', str(tiny_dataset), '--arch', 'gru', '--window', '4', '--epochs', '1',
        '--out', str(base), '--no-response-report')
    seeds = []
    for seed in (1, 2):
        seeds.append(tmp_path / f'seed{seed}')
        run('train', '--data', str(tiny_dataset), '--init', str(base), '--jacobian-steps', '5',
            '--jacobian-windows', '50', '--jacobian-batch', '8', '--seed', str(seed),
            '--out', str(seeds[-1]), '--no-response-report')
        run('back-off', str(seeds[-1]), '--temp-c', '0.3', '0.6')
    out = tmp_path / 'average'
    result = run('average', *map(str, seeds), '--data', str(tiny_dataset), '--out', str(out),
                 '--no-response-report')
    assert f'average of 2 checkpoints fine-tuned from {base}' in result.stdout
    assert '| network, 1 step |' in result.stdout and 'fold 9 held out' in result.stdout
    meta = json.loads(out.with_suffix('.json').read_text())
    assert [m['checkpoint'] for m in meta['average_of']] == list(map(str, seeds))
    assert [m['jacobian_phase']['config']['seed'] for m in meta['average_of']] == [1, 2]
    assert meta['init']['checkpoint'] == str(base) and meta['fold'] == 9
    assert meta['mpc_back_off'] == {'temp_c': [0.3, 0.6]} and 'test' in meta
    states = [torch.load(p.with_suffix('.pt'), weights_only=True) for p in (*seeds, out)]
    for key, value in states[2].items():
        torch.testing.assert_close(value, (states[0][key] + states[1][key]) / 2)
    # A network trained from scratch, or the output over a member: refused, nothing written.
    written = seeds[1].with_suffix('.pt').read_bytes()
    for members, target, message in (((base, seeds[0]), tmp_path / 'x', 'no --init checkpoint'),
                                     (seeds, seeds[1], 'is one of the checkpoints'),
                                     (seeds, seeds[1].parent / 'sub' / '..' / seeds[1].name,
                                      'is one of the checkpoints')):
        wrong = subprocess.run([EXE, 'average', *map(str, members), '--data', str(tiny_dataset),
                                '--out', str(target)], capture_output=True, text=True,
                               timeout=600)
        assert wrong.returncode == 2 and message in wrong.stderr, wrong.stderr
    assert not (tmp_path / 'x.pt').exists()
    assert seeds[1].with_suffix('.pt').read_bytes() == written


def test_crossval_writes_tables_and_figures_and_resumes(tiny_dataset, tmp_path):
    out = tmp_path / 'cv'
    args = ['crossval', '--data', str(tiny_dataset), '--out', str(out), '--window', '4',
            '--batch', '16', '--folds', '3', '--epochs', '1']
    first = run(*args)
    assert 'Table 3' in first.stdout and '| GRU | 16 | 4 | 3 |' in first.stdout
    assert '| LSTM | 16 | 4 | 3 |' in first.stdout and 'Welch' in first.stdout
    lines = (out / 'results.csv').read_text().splitlines()
    assert len(lines) == 1 + 2 * 3
    run(*args)   # everything is there: nothing is trained again
    assert (out / 'results.csv').read_text().splitlines() == lines
    for name in ('table3.md', 'table4.md', 'figure3_boxplots.png'):
        assert (out / name).exists(), name
    # Killed while appending a row: the half row goes, and only that cell runs again.
    (out / 'results.csv').write_text('\n'.join(lines[:-1]) + '\n' + lines[-1][:20])
    run(*args)
    again = (out / 'results.csv').read_text().splitlines()
    assert again[:-1] == lines[:-1] and again[-1].split(',')[:4] == lines[-1].split(',')[:4]


def test_ctrl_c_stops_a_parallel_generation_cleanly_and_it_resumes(tmp_path, sigint_default):
    import signal
    import time
    out = tmp_path / 'data'
    args = [EXE, 'dataset', '--weather', 'synthetic', '--days', '1', '--limit', '6', '--out',
            str(out), '--jobs', '2']
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=sigint_default)
    episodes = out / 'episodes'
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list(episodes.glob('*[0-9].npz')):
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    process.communicate(timeout=60)
    assert process.returncode == 130
    assert time.monotonic() - t0 < 10, 'workers must stop at once, not finish their episodes'
    kept = {p.name for p in episodes.glob('*.npz')}
    assert kept and len(kept) < 6 and not any('partial' in name for name in kept)
    resumed = run(*args[1:])
    assert f'generated {6 - len(kept)} episodes' in resumed.stdout


def test_ctrl_c_stops_simulate_even_inside_ipopt(tmp_path, sigint_default):
    import signal
    import time
    process = subprocess.Popen([EXE, 'simulate', '--days', '5', '--out', str(tmp_path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=sigint_default)
    time.sleep(6.0)   # well into the loop, where nearly all time is spent in IPOPT
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130 and 'interrupted' in stderr

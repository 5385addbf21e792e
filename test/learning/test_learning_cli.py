"""dataset, train and crossval as a user runs them, on a tiny synthetic dataset."""

import json
from pathlib import Path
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
    again = run('dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '4',
                '--out', str(out))
    assert 'generated 0 episodes' in again.stdout
    return out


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

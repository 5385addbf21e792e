"""`dataset`, `crossval` and `bench table` on Ray, as a user runs them: the same files as the
local executor, and Ctrl-C leaves the cluster idle and the files resumable."""

import json
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import ray   # installed by tools/install.sh --test: these tests run, never skip, in CI

pytestmark = pytest.mark.slow   # about three minutes of CLI runs; CI runs them with the rest

BIN = Path(sys.executable).parent
EXE = shutil.which('greenhouse-ros', path=str(BIN))
RAY = shutil.which('ray', path=str(BIN))


def run(*args):
    result = subprocess.run([EXE, *args], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return result


@pytest.fixture(scope='module')
def cluster():
    """A one-node Ray cluster started as `ray start --head` starts a user's head node. With
    --block it stays this fixture's child and SIGTERM stops exactly its processes (`ray stop`
    would kill every Ray instance on the machine, a user's own included)."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    head = subprocess.Popen([RAY, 'start', '--head', f'--port={port}', '--num-cpus=2',
                             '--node-ip-address=127.0.0.1', '--include-dashboard=false',
                             '--disable-usage-stats', '--block'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    while True:   # the head's GCS port answers once the cluster is up
        assert head.poll() is None, 'ray start --head exited'
        assert time.monotonic() < deadline, 'the Ray head did not come up in 180 s'
        try:
            socket.create_connection(('127.0.0.1', port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.5)
    yield f'127.0.0.1:{port}'
    head.terminate()
    head.wait(timeout=120)


def arrays(folder):
    out = {}
    for path in sorted((folder / 'episodes').glob('*.npz')):
        with np.load(path) as data:
            out[path.name] = {k: data[k] for k in data.files}
    return out


DATASET = ['dataset', '--weather', 'synthetic', '--days', '0.5', '--limit', '3',
           '--step-responses', '10', '--step-horizon', '4']


@pytest.fixture(scope='module')
def local_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp('local') / 'data'
    run(*DATASET, '--out', str(out), '--jobs', '2')
    return out


def test_dataset_on_a_local_ray_instance_writes_the_local_executors_files(local_dataset,
                                                                          tmp_path):
    out = tmp_path / 'data'
    result = run(*DATASET, '--out', str(out), '--executor', 'ray', '--jobs', '2')
    assert 'in ray (local instance)' in result.stderr and 'ray: local instance, 2 CPUs' in \
        result.stderr
    assert 'generated 3 episodes (144 steps)' in result.stdout
    assert 'per core-second of the units: mpc' in result.stdout
    assert result.stderr.count('ray: local instance') == 1   # one instance for both sweeps
    ours, theirs = arrays(out), arrays(local_dataset)
    assert ours.keys() == theirs.keys() and len(ours) == 6   # episodes and step responses
    for name in ours:
        assert ours[name].keys() == theirs[name].keys()
        for key in ours[name]:
            np.testing.assert_array_equal(ours[name][key], theirs[name][key], err_msg=name)
    assert (out / 'manifest.json').read_text() == (local_dataset / 'manifest.json').read_text()


def test_crossval_on_a_cluster_gives_the_local_rows(cluster, local_dataset, tmp_path):
    args = ['crossval', '--data', str(local_dataset), '--window', '4', '--batch', '16',
            '--folds', '2', '--epochs', '1', '--learning-curve']
    run(*args, '--out', str(tmp_path / 'local'))
    result = run(*args, '--out', str(tmp_path / 'ray'), '--executor', 'ray', '--address',
                 cluster)
    assert f'ray: {cluster}, 2 CPUs' in result.stderr and 'Table 3' in result.stdout
    assert result.stderr.count('ray: ') == 1   # one connection for the cells and the curve

    def rows(folder):
        from greenhouse_ros.learning.cross_validation import read_results
        found = read_results(folder / 'results.csv')
        return sorted(({k: v for k, v in r.items() if k != 'seconds'} for r in found),
                      key=lambda r: (r['arch'], r['fold']))
    assert rows(tmp_path / 'ray') == rows(tmp_path / 'local') and len(rows(tmp_path / 'ray')) == 4
    curve = (tmp_path / 'ray' / 'figure4_learning_curve.csv').read_text()
    assert curve == (tmp_path / 'local' / 'figure4_learning_curve.csv').read_text()
    assert len(curve.splitlines()) == 1 + 2 * 7   # GRU and LSTM at seven shares of the data
    assert (tmp_path / 'ray' / 'figure4_learning_curve.png').stat().st_size > 10_000


def test_bench_table_on_a_cluster_scores_as_in_this_process(cluster, tmp_path):
    args = ['bench', 'table', '--scenario', 'synthetic', '--days', '0.1', '--models', 'gru',
            '--horizons', '6', '--no-figures']
    run(*args, '--out', str(tmp_path / 'here'))
    result = run(*args, '--out', str(tmp_path / 'ray'), '--executor', 'ray', '--address',
                 cluster)
    assert '| GRU6 |' in result.stdout

    def scores(folder):
        rows = json.loads((folder / 'synthetic' / 'table5.json').read_text())['ours']
        return [{k: v for k, v in row.items() if 'time' not in k} for row in rows]
    assert scores(tmp_path / 'ray') == scores(tmp_path / 'here')
    assert [row['controller'] for row in scores(tmp_path / 'ray')] == [
        'oracle', 'mpc24', 'rule', 'gru6']


@pytest.mark.parametrize('signum, status', [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=['ctrl-c', 'sigterm'])
def test_a_stop_cancels_the_clusters_episodes_and_the_dataset_resumes(cluster, tmp_path,
                                                                      sigint_default, signum,
                                                                      status):
    out = tmp_path / 'data'
    args = [EXE, 'dataset', '--weather', 'synthetic', '--days', '1', '--limit', '6', '--out',
            str(out), '--executor', 'ray', '--address', cluster]
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, preexec_fn=sigint_default)
    episodes = out / 'episodes'
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not list(episodes.glob('*[0-9].npz')):
        time.sleep(0.2)
    process.send_signal(signum)
    t0 = time.monotonic()
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == status, stderr
    assert time.monotonic() - t0 < 20, 'the driver must stop at once'
    kept = {p.name for p in episodes.glob('*.npz')}
    assert kept and len(kept) < 6 and not any('partial' in name for name in kept)
    ray.init(address=cluster, logging_level='ERROR')
    try:   # the cancelled episodes give their CPUs back: nothing runs on for a dead driver
        deadline = time.monotonic() + 30
        while ray.available_resources().get('CPU', 0) < 2:
            assert time.monotonic() < deadline, 'the cluster still runs the cancelled units'
            time.sleep(0.5)
    finally:
        ray.shutdown()
    resumed = run(*args[1:])
    assert f'generated {6 - len(kept)} episodes' in resumed.stdout

"""run_units: a sweep's units in this process, in local worker processes and on Ray."""

import os
import signal
import time

import pytest

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.sweeps import ExecutorConfig, run_units, SweepError, Unit


def square_plus(x, shared):
    if x == 3:
        raise ValueError(f'x={x}: three is refused')
    return x * x + (shared or 0)


def die_on_two(x, shared):
    if x == 2:
        os._exit(1)   # a worker killed (for memory, say): no exception reaches anyone
    time.sleep(0.5)
    return x


UNITS = [Unit(f'unit {i}', i) for i in range(6)]


@pytest.mark.parametrize('jobs', [1, 2])
def test_every_unit_but_the_failing_one_is_delivered_then_it_is_named(jobs):
    delivered = {}
    with pytest.raises(SweepError) as caught:
        for unit, result in run_units(square_plus, UNITS, ExecutorConfig(jobs=jobs), shared=10):
            delivered[unit.name] = result
    assert delivered == {f'unit {i}': i * i + 10 for i in (0, 1, 2, 4, 5)}
    assert caught.value.failures == [('unit 3', 'ValueError: x=3: three is refused')]
    assert '1 of 6 units failed' in str(caught.value) and 'unit 3' in str(caught.value)


def test_a_dead_local_worker_names_the_units_it_left_unfinished():
    delivered = []
    with pytest.raises(SweepError) as caught:
        for unit, _ in run_units(die_on_two, UNITS[:4], ExecutorConfig(jobs=2)):
            delivered.append(unit.name)
    failed = [name for name, _ in caught.value.failures]
    assert 'unit 2' in failed and not set(failed) & set(delivered)
    assert all('worker process died' in error for _, error in caught.value.failures)


def test_duplicate_unit_names_and_bad_settings_are_refused():
    with pytest.raises(ConfigError, match="names \\['a'\\] occur twice"):
        list(run_units(square_plus, [Unit('a', 1), Unit('a', 2)], ExecutorConfig()))
    with pytest.raises(ConfigError, match="executor='slurm'"):
        ExecutorConfig(kind='slurm')
    with pytest.raises(ConfigError, match='jobs=0'):
        ExecutorConfig(jobs=0)


def test_an_interrupt_a_solver_swallowed_drops_that_units_result():
    ran = []

    def swallowing(x, shared):   # as IPOPT does: the interrupt becomes a failed solve
        ran.append(x)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        return 'polluted'

    delivered = []
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        for unit, result in run_units(swallowing, UNITS, ExecutorConfig()):
            delivered.append(result)
    assert ran == [0] and delivered == []
    assert signal.getsignal(signal.SIGINT) is before


# Ray: one local cluster for the module, joined as a user joins theirs.

@pytest.fixture(scope='module')
def ray_cluster():
    import ray   # installed by tools/install.sh --test
    from greenhouse_ros.sweeps import connect_ray
    connect_ray(ExecutorConfig(kind='ray', jobs=2))
    yield ray
    ray.shutdown()


def counting(path):
    """A unit function that records each attempt in `path` and fails as told."""
    def unit(x, shared):
        with open(path / f'{x}.attempts', 'a') as f:
            f.write('.')
        attempts = len((path / f'{x}.attempts').read_text())
        if x == 'raise-once' and attempts == 1:
            raise RuntimeError('first attempt fails')
        if x == 'die-once' and attempts == 1:
            os._exit(1)
        if x == 'always':
            raise RuntimeError(f'attempt {attempts} fails too')
        return (x, shared)
    return unit


def test_ray_delivers_every_unit_with_the_shared_data(ray_cluster):
    config = ExecutorConfig(kind='ray')
    results = dict(run_units(lambda x, shared: x * x + shared['offset'], UNITS[:4], config,
                             shared={'offset': 10}))
    assert {unit.name: value for unit, value in results.items()} == {
        f'unit {i}': i * i + 10 for i in range(4)}


def test_ray_retries_a_raising_unit_and_a_dead_worker_then_names_what_still_fails(
        ray_cluster, tmp_path):
    units = [Unit(name, name) for name in ('fine', 'raise-once', 'die-once', 'always')]
    delivered = {}
    with pytest.raises(SweepError) as caught:
        for unit, result in run_units(counting(tmp_path), units,
                                      ExecutorConfig(kind='ray', retries=1), shared='s'):
            delivered[unit.name] = result
    assert delivered == {'fine': ('fine', 's'), 'raise-once': ('raise-once', 's'),
                         'die-once': ('die-once', 's')}
    assert caught.value.failures == [('always', 'RuntimeError: attempt 2 fails too')]
    attempts = {u.name: len((tmp_path / f'{u.name}.attempts').read_text()) for u in units}
    assert attempts == {'fine': 1, 'raise-once': 2, 'die-once': 2, 'always': 2}


def test_stopping_a_ray_sweep_ends_its_job_so_no_task_runs_on(ray_cluster, tmp_path):
    def slow(x, shared):
        if x == 0:
            return x
        time.sleep(120)
        (tmp_path / f'{x}.finished').write_text('')
        return x

    with pytest.raises(KeyboardInterrupt):
        for _ in run_units(slow, UNITS[:4], ExecutorConfig(kind='ray')):
            raise KeyboardInterrupt   # Ctrl-C after the first result
    # The driver left the cluster, which stops its job's tasks (that the cluster's CPUs are
    # free again is checked with a cluster that outlives the driver: test_ray_sweeps.py).
    assert not ray_cluster.is_initialized()
    assert not list(tmp_path.glob('*.finished'))


def test_ray_missing_says_how_to_install_it(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, 'ray', None)   # import ray now raises ImportError
    with pytest.raises(ConfigError, match='tools/install.sh --ray'):
        list(run_units(square_plus, UNITS, ExecutorConfig(kind='ray')))


def test_an_address_where_no_cluster_answers_is_refused_at_once():
    from greenhouse_ros.sweeps import _probe   # ray.init alone retries it for minutes
    with pytest.raises(ConfigError, match="address='ray://127.0.0.1:1': no Ray cluster answers"):
        _probe('ray://127.0.0.1:1')
    _probe('auto')   # Ray's own lookup: nothing to probe

"""The graph end to end: separate processes over DDS, bags, equality with the in-process loop."""

from collections import Counter
from datetime import datetime
import json
import os
import re
import signal
import subprocess
import time

from graph_helpers import child_pid, executable
import injector
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from greenhouse_ros.bag import BagFormatError, BagRunError, BagWriter, cdr, contract, read_bag
from greenhouse_ros.bag.contract import ForeignMessageError
from greenhouse_ros.closed_loop import run_closed_loop, Trajectory
from greenhouse_ros.diagnostics import Level
from greenhouse_ros.errors import ContractError
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import fault_kind, to_msg
from greenhouse_ros.scores import score
from greenhouse_ros.wiring import make_controller, make_weather

pytestmark = pytest.mark.ros


def simulate(controller: str, days: float, horizon: int = 24) -> Trajectory:
    weather = make_weather('synthetic', days=days)
    return run_closed_loop(make_controller(controller, horizon=horizon), weather,
                           forecast_steps=horizon)


def assert_same_trajectory(graph_run: Trajectory, reference: Trajectory, rows=None):
    rows = rows or len(reference)
    assert len(graph_run) >= rows
    for name in ('d', 'x', 'y'):
        worst = np.abs(getattr(graph_run, name)[:rows] - getattr(reference, name)[:rows]).max()
        assert worst < 1e-9, f'{name} differs by {worst:.3e}'
    worst_u = np.abs(graph_run.u[:rows - 1] - reference.u[:rows - 1]).max()
    assert worst_u < 1e-9, f'u differs by {worst_u:.3e}'


def start_up_repeats(bag, steps: int) -> dict[str, int]:
    """Per recorded topic, the messages beyond one a step (N control steps, N + 1 measured
    rows): step 0 said again at start-up. Each is a duplicate of the bag's meta, the plant's
    state among them (it is said with each measurement), and /clock is said with the weather."""
    expected = {'/greenhouse/measurement': steps + 1, '/greenhouse/state': steps + 1,
                '/greenhouse/weather': steps + 1, '/greenhouse/control': steps,
                '/greenhouse/applied_control': steps, '/greenhouse/weather_forecast': steps,
                '/greenhouse/controller_status': steps}
    extra = {topic: bag.counts[topic] - n for topic, n in expected.items()}
    assert sum(extra.values()) == bag.trajectory.meta['duplicate_messages'], extra
    assert 0 <= bag.counts['/clock'] - (steps + 1) == extra['/greenhouse/weather']
    return extra


@pytest.mark.parametrize('days, layout', [
    (1, []), (1, ['--single-process']), pytest.param(7, [], marks=pytest.mark.slow)])
def test_run_mpc_matches_the_in_process_simulator(ros_env, tmp_path, days, layout):
    """A process per node, or the four in one (greenhouse_graph): the same messages and bag."""
    out = tmp_path / 'run'
    result = subprocess.run([executable('greenhouse-ros'), 'run', '--controller', 'mpc',
                             '--days', str(days), '--horizon', '12', '--out', str(out),
                             '--timeout-s', '400', *layout],
                            env=ros_env, capture_output=True, text=True, timeout=500)
    assert result.returncode == 0, result.stderr + '\n'.join(
        p.read_text() for p in (out / 'logs').glob('*.log'))
    assert '| mpc12 |' in result.stdout
    assert {'run.mcap', 'trajectory.csv', 'scores.json', 'states.png'} <= {
        p.name for p in out.iterdir()}
    bag = read_bag(out / 'run.mcap')
    # One message per step: N control steps, and N + 1 measured rows (the last one final);
    # beyond that only step 0 said again at start-up (a node slow to match), to the bit.
    steps = 96 * days
    extra = start_up_repeats(bag, steps)
    assert min(extra.values()) == 0 and max(extra.values()) <= 3, (extra, bag.counts)
    assert_same_trajectory(bag.trajectory, simulate('mpc', days, horizon=12))
    decoded, metrics = Counter(), {}
    with AnyReader([out]) as reader:   # the run's folder is a rosbag2 bag for ROS tools too
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            decoded[connection.topic] += 1
            if connection.topic == '/greenhouse/metrics':
                metrics[int(msg.data[0])] = msg.data[1:]
    assert decoded == bag.counts
    # The recorder's running metrics of the last step are the bag's scores.
    final = dict(zip(contract.METRIC_FIELDS, metrics[steps]))
    for name, value in vars(score(bag.trajectory)).items():
        if name in final and name != 'rejected_messages':
            assert final[name] == pytest.approx(value, rel=1e-9, abs=1e-9), name
    # /diagnostics: one status per node and step, all OK in a clean run.
    assert bag.counts['/diagnostics'] >= 2 * steps + 1
    assert {node: (h.worst.name, sum(h.counts.values())) for node, h in bag.health.items()} \
        == {'nmpc_controller': ('OK', steps), 'plant_sim': ('OK', steps + 1)}
    assert 'health (/diagnostics): nmpc_controller OK, plant_sim OK' in result.stderr
    logs = {p.stem for p in (out / 'logs').glob('*.log')}
    assert logs == ({'greenhouse_graph'} if layout else
                    {'weather_replayer', 'plant_sim', 'nmpc_controller', 'metrics_recorder'})
    scores = json.loads((out / 'scores.json').read_text())
    assert scores['steps'] == steps and scores['controller'] == 'mpc12'
    csv = Trajectory.read_csv(out / 'trajectory.csv')
    np.testing.assert_array_equal(csv.y, bag.trajectory.y)


def test_run_gru_matches_the_in_process_simulator(ros_env, tmp_path):
    """The neural MPC through the graph steers as in process, bit for bit: the controller
    node carries what the loop carries from step to step (the warm start, the history
    window, and the shipped GRU's offset-free correction, the filtered error of its last
    prediction)."""
    out = tmp_path / 'run'
    result = subprocess.run([executable('greenhouse-ros'), 'run', '--controller', 'gru',
                             '--days', '0.5', '--horizon', '6', '--out', str(out),
                             '--no-figures', '--timeout-s', '400'],
                            env=ros_env, capture_output=True, text=True, timeout=500)
    assert result.returncode == 0, result.stderr + '\n'.join(
        p.read_text() for p in (out / 'logs').glob('*.log'))
    assert 'output correction 0.25 (window)' in (
        out / 'logs' / 'nmpc_controller.log').read_text()
    bag = read_bag(out / 'run.mcap')
    assert bag.trajectory.meta['conflicting_messages'] == 0
    controller = make_controller('gru', horizon=6)
    reference = run_closed_loop(controller, make_weather('synthetic', days=0.5),
                                forecast_steps=6)
    assert reference.ok.all()   # every step the network's own plan: no fallback hides it
    assert np.abs(controller.primary.output_bias).max() > 0   # the correction was at work
    assert_same_trajectory(bag.trajectory, reference)


@pytest.mark.slow   # three C builds of a few seconds each
def test_run_with_generated_code_compiles_in_the_controller_and_matches_simulate(
        ros_env, tmp_path, monkeypatch):
    """`run --generated-code` reaches the controller node (it builds IPOPT's three functions
    into the cache before step 0) and steers as the in-process loop with the same libraries."""
    cache = tmp_path / 'cache'
    env = dict(ros_env, GREENHOUSE_ROS_CACHE=str(cache))
    out = tmp_path / 'run'
    result = subprocess.run([executable('greenhouse-ros'), 'run', '--controller', 'mpc',
                             '--days', '0.25', '--horizon', '4', '--generated-code',
                             '--out', str(out), '--no-figures', '--timeout-s', '400'],
                            env=env, capture_output=True, text=True, timeout=500)
    assert result.returncode == 0, result.stderr + '\n'.join(
        p.read_text() for p in (out / 'logs').glob('*.log'))
    assert 'compiles its NLP' in result.stderr
    assert sorted(p.name.split('-')[0] for p in (cache / 'codegen').glob('*.so')) == [
        'nlp_grad_f', 'nlp_hess_l', 'nlp_jac_g']
    monkeypatch.setenv('GREENHOUSE_ROS_CACHE', str(cache))   # the node's libraries, loaded
    reference = run_closed_loop(make_controller('mpc', horizon=4, generated_code=True),
                                make_weather('synthetic', days=0.25), forecast_steps=4)
    assert_same_trajectory(read_bag(out / 'run.mcap').trajectory, reference)


def test_two_runs_on_one_domain_do_not_steer_each_other(ros_env, tmp_path):
    """Two seasons through two graphs on one ROS domain at once (before run identities, one
    bag was refused for 196 conflicting messages and the other run hung at step 0): each
    trajectory is its own in-process run's, bit for bit, and each bag counts the other's."""
    runs = {}
    for seed in (1, 2):
        out = tmp_path / f'seed{seed}'
        runs[seed] = (out, subprocess.Popen(
            [executable('greenhouse-ros'), 'run', '--controller', 'rule', '--days', '2',
             '--seed', str(seed), '--out', str(out), '--no-figures', '--timeout-s', '200'],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    bags = {}
    for seed, (out, process) in runs.items():
        _, stderr = process.communicate(timeout=300)
        assert process.returncode == 0, stderr
        bags[seed] = bag = read_bag(out / 'run.mcap')
        assert f'(run {bag.trajectory.meta["run_id"]})' in stderr
        weather = make_weather('synthetic', days=2, seed=seed)
        reference = run_closed_loop(make_controller('rule'), weather, forecast_steps=24)
        assert_same_trajectory(bag.trajectory, reference)
        # Its health is its own nodes': one status per step each.
        assert {node: sum(h.counts.values()) for node, h in bag.health.items()} \
            == {'nmpc_controller': 2 * 96, 'plant_sim': 2 * 96 + 1}
    assert bags[1].trajectory.meta['run_id'] != bags[2].trajectory.meta['run_id']
    # They did hear each other: the recorders kept the other run's messages, left out.
    assert sum(b.trajectory.meta['foreign_messages'] for b in bags.values()) > 0


def test_a_plant_that_starts_after_step_0_still_hears_it(graph, tmp_path):
    """The replayer says step 0 again every second until its run's plant measures it: its
    readiness check counts nodes, not runs (another graph on the domain satisfies it), and
    the plant's volatile reader never hears a step said before it started. Without that the
    season below would wait for step_timeout_s, an hour."""
    bag_path = tmp_path / 'late.mcap'
    run = f'run_id:={injector.RUN}'
    graph.start('weather_replayer', 'days:=0.5', 'wait_for_graph:=false',
                'step_timeout_s:=3600.0', run)
    graph.start('metrics_recorder', f'bag_path:={bag_path}', run)
    time.sleep(3.0)   # step 0 is said before the plant and the controller exist
    graph.start('plant_sim', run)
    graph.start('nmpc_controller', 'model:=rule', run)
    assert graph.wait('weather_replayer', timeout=120) == 0, graph.log('weather_replayer')
    graph.stop()
    assert 'no measurement of step 0 yet: publishing it again' in graph.log('weather_replayer')
    bag = read_bag(bag_path)
    assert bag.trajectory.meta['conflicting_messages'] == 0
    assert start_up_repeats(bag, 48)['/greenhouse/weather'] >= 1
    assert_same_trajectory(bag.trajectory, simulate('rule', 0.5))


def test_a_recorder_that_starts_last_records_every_rows_step_0_ahead_of_later_steps(
        graph, tmp_path):
    """The start-up waits for both ends of every row topic to match (nodes/_qos.py), so the
    bag holds step 0 of each row's topic ahead of any later step, in the first chunk a kill
    leaves (a plant matched 75 steps late once reached the file after step 75; killed before
    its next chunk, such a bag has no complete step)."""
    bag_path = tmp_path / 'last.mcap'
    run = f'run_id:={injector.RUN}'
    graph.start('weather_replayer', 'days:=0.5', run)
    graph.start('plant_sim', run)
    graph.start('nmpc_controller', 'model:=rule', run)
    time.sleep(3.0)
    assert 'day 0 of' not in graph.log('weather_replayer')   # no step 0 without a recorder
    graph.start('metrics_recorder', f'bag_path:={bag_path}', run)
    assert graph.wait('weather_replayer', timeout=120) == 0, graph.log('weather_replayer')
    graph.stop()
    assert 'without matching' not in graph.log('plant_sim') + graph.log('metrics_recorder')
    # Between writers a message may pass one sent just before it (a bag once had applied
    # control 0 after weather 1): late history comes after dozens of steps.
    order = _file_order(bag_path)
    later = next(i for i, (_, step) in enumerate(order) if step >= 4)
    for topic in (contract.WEATHER, contract.MEASUREMENT, contract.STATE,
                  contract.APPLIED_CONTROL):
        assert order.index((topic.name, 0)) < later, (topic.name, order[:later + 1])
    assert_same_trajectory(read_bag(bag_path).trajectory, simulate('rule', 0.5))


def _file_order(path):
    """(topic, step) of each contract message of an MCAP file, in file order."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    topics, order = {}, []
    with path.open('rb') as stream:
        for record in StreamReader(stream, skip_magic=False).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message) and topics[record.channel_id] in contract.BY_NAME:
                order.append((topics[record.channel_id], record.log_time // (900 * 10 ** 9)))
    return order


def test_the_injectors_kinds_each_break_the_contract_their_own_way():
    """The stranger's 21 kinds, decoded offline: each refused with its own reason on every
    input topic, but the foreign step, which is valid (and only foreign to the season); its
    forgeries of the current step are valid but of another run (or of none)."""
    assert len(injector.KINDS) >= 15
    for kind, (make, reason) in injector.KINDS.items():
        for topic in injector.TOPICS:
            dims, data, offset = make(topic)
            if reason is None:
                sample = contract.decode(topic, dims, data, offset)
                assert (sample.step, sample.run_id) == (injector.FOREIGN_STEP, injector.RUN)
                continue
            with pytest.raises(ContractError) as refused:
                contract.decode(topic, dims, data, offset)
            assert reason in str(refused.value), (kind, topic.name, str(refused.value))
    for kind, (make, reason) in injector.RAW_KINDS.items():   # bytes: refused before the contract
        for topic in injector.TOPICS:
            with pytest.raises(ContractError, match=f'^{topic.name}: .*{re.escape(reason)}'):
                cdr.decode(make(topic), topic.name)
    for kind, run_id in injector.FORGERIES.items():
        for topic in injector.TOPICS:
            sample = contract.decode(topic, *injector._valid(topic, 7, run_id))
            with pytest.raises(ForeignMessageError, match=f'step 7: from run '
                               f'{run_id or "[(]none[)]"}, not this run [(]{injector.RUN}[)]'):
                contract.require_run(topic, sample, injector.RUN)


def test_bad_messages_on_every_input_topic_are_rejected_and_the_run_completes(graph, tmp_path):
    """21 kinds of bad or foreign message on every input topic before and during a season,
    and valid, plausible forgeries of every step the graph reaches (of no run, of another):
    the bag's trajectory and scores are simulate's, bit for bit."""
    bag_path = tmp_path / 'dirty.mcap'
    run = f'run_id:={injector.RUN}'
    stranger = subprocess.Popen([executable('python'), injector.__file__, '20'], env=graph.env,
                                stdout=subprocess.PIPE, text=True)
    graph.start('metrics_recorder', f'bag_path:={bag_path}', run)
    graph.start('plant_sim', run)
    graph.start('nmpc_controller', 'model:=rule', run)
    time.sleep(3.0)   # let the bad messages flow before and during the season
    graph.start('weather_replayer', 'days:=10.0', run)
    assert graph.wait('weather_replayer', timeout=120) == 0, graph.log('weather_replayer')
    sent, forged = (int(n) for n in stranger.communicate(timeout=60)[0].split())
    graph.stop()
    assert sent > 1000 and forged > 100 * len(injector.TOPICS), (sent, forged)
    bag = read_bag(bag_path)
    assert bag.trajectory.steps == 960, bag.counts
    assert bag.trajectory.meta['rejected_messages'] > 100
    assert bag.trajectory.meta['conflicting_messages'] == 0
    assert bag.trajectory.meta['run_id'] == injector.RUN
    assert bag.trajectory.meta['foreign_messages'] > 100   # recorded, and left out of the run
    reference = simulate('rule', 10)
    for name in ('d', 'x', 'y'):
        np.testing.assert_array_equal(getattr(bag.trajectory, name), getattr(reference, name))
    np.testing.assert_array_equal(bag.trajectory.u[:-1], reference.u[:-1])
    ours, theirs = score(bag.trajectory).as_dict(), score(reference).as_dict()
    timing = {'solve_time_median_ms', 'solve_time_p95_ms', 'solve_time_total_s', 'controller',
              'scenario'}
    assert {k: v for k, v in ours.items() if k not in timing} \
        == {k: v for k, v in theirs.items() if k not in timing}
    plant_log, controller_log = graph.log('plant_sim'), graph.log('nmpc_controller')
    named = [fault_kind(line) for line in plant_log.splitlines()
             if 'dropped: /greenhouse/control: ' in line]
    # The first of each kind is named (kinds that differ only in numbers are one kind).
    for kind, (_, reason) in [*injector.KINDS.items(), *injector.RAW_KINDS.items()]:
        if reason is not None:
            assert any(fault_kind(reason) in line for line in named), kind
    assert 'messages on /greenhouse/control so far' in plant_log   # floods are summarised
    assert f'/greenhouse/weather: step {injector.FOREIGN_STEP} after step' in plant_log
    for run_id in injector.FORGERIES.values():   # the forgeries: refused, and named as such
        said = f'from run {run_id or "(none)"}, not this run ({injector.RUN})'
        assert fault_kind(said) in ' '.join(named), said
        assert said in controller_log, said
    for topic in ('measurement', 'weather_forecast', 'applied_control'):
        assert f'dropped: /greenhouse/{topic}: ' in controller_log, topic
    assert 'dropped: /greenhouse/applied_control: ' in graph.log('weather_replayer')
    assert ('/greenhouse/control: a publisher offers a QoS this recorder cannot match'
            in graph.log('metrics_recorder'))
    for node in ('plant_sim', 'nmpc_controller'):   # rejections show in /diagnostics
        assert bag.health[node].worst is Level.WARN, bag.health[node]
        assert 'messages rejected' in bag.health[node].first_worst


@pytest.mark.parametrize('sig, code, layout', [
    (signal.SIGINT, 130, []), (signal.SIGTERM, 143, []),
    (signal.SIGTERM, 143, ['--single-process'])])
def test_sigint_leaves_a_bag_the_scorer_reads_up_to_the_last_step(ros_env, tmp_path,
                                                                  sigint_default, sig, code,
                                                                  layout):
    """SIGINT (Ctrl-C) and SIGTERM (kill, a service manager) stop the graph alike, in one
    process or four."""
    out = tmp_path / 'cut'
    run = subprocess.Popen([executable('greenhouse-ros'), 'run', '--controller', 'mpc',
                            '--days', '5', '--horizon', '8', '--out', str(out), *layout],
                           env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, preexec_fn=sigint_default)
    log = out / 'logs' / f'{"greenhouse_graph" if layout else "weather_replayer"}.log'
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and 'day 1 of 5' not in (
            log.read_text() if log.exists() else ''):
        time.sleep(0.2)
    time.sleep(1.0)
    run.send_signal(sig)
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == code, stderr
    bag = read_bag(out / 'run.mcap')
    assert not bag.truncated
    assert 96 < bag.trajectory.steps < 480
    assert_same_trajectory(bag.trajectory, simulate('mpc', 5, horizon=8),
                           rows=len(bag.trajectory))
    score = subprocess.run([executable('greenhouse-ros'), 'score', str(out / 'run.mcap')],
                           capture_output=True, text=True, timeout=60)
    assert score.returncode == 0 and f'{bag.trajectory.steps} steps' in score.stderr


@pytest.mark.parametrize('node', ['weather_replayer', 'plant_sim', 'nmpc_controller',
                                  'metrics_recorder', 'greenhouse_graph'])
def test_a_node_killed_mid_run_fails_the_run_by_name_and_its_bag_still_scores(ros_env, tmp_path,
                                                                              node):
    """kill -9 of any node: `run` exits 2 naming it; the recorder, stopped cleanly, finalises
    the bag, and a recorder killed itself (or with the process of all four, greenhouse_graph,
    `run --single-process`) leaves every complete chunk (256 KiB, about 640 steps) for
    --allow-truncated."""
    out = tmp_path / 'killed'
    single = node == 'greenhouse_graph'
    days = 30 if single else 10   # one process runs a thermostat day in ~0.3 s: room to kill
    run = subprocess.Popen([executable('greenhouse-ros'), 'run', '--controller', 'rule',
                            '--days', str(days), '--out', str(out), '--no-figures',
                            *(['--single-process'] if single else [])], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / 'logs' / f'{node if single else "weather_replayer"}.log'
    deadline = time.monotonic() + 180
    while f'day 8 of {days}' not in (log.read_text() if log.exists() else ''):
        assert time.monotonic() < deadline and run.poll() is None, run.stderr
        time.sleep(0.1)
    os.kill(child_pid(run.pid, node), signal.SIGKILL)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2 and f'{node} exited with -9' in stderr, stderr
    killed_recorder = node in ('metrics_recorder', 'greenhouse_graph')
    if killed_recorder:
        with pytest.raises(BagFormatError, match='truncated or corrupt'):
            read_bag(out / 'run.mcap')
    try:
        bag = read_bag(out / 'run.mcap', allow_truncated=killed_recorder)
    except BagFormatError as error:   # seen once in a dozen runs (2026-12-25): keep the facts
        log = out / 'logs' / 'metrics_recorder.log'
        tail = log.read_text()[-2000:] if log.exists() else '(none)'
        raise AssertionError(f'{error}\nrecovered: {_recovered(out / "run.mcap")}\n'
                             f'recorder log: {tail}') from None
    assert bag.truncated == killed_recorder
    assert 600 <= bag.trajectory.steps < 96 * days
    assert_same_trajectory(bag.trajectory, simulate('rule', days), rows=len(bag.trajectory))


def _recovered(path):
    """Per topic of what a cut-short MCAP file still holds: message count, first and last
    step (log time over 900 s), in file order, and where the reading stopped."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    topics, steps = {}, {}
    try:
        with path.open('rb') as stream:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    steps.setdefault(topics[record.channel_id], []).append(
                        record.log_time // (900 * 10 ** 9))
        stopped = 'at the end'
    except Exception as error:   # the cut: what stopped the reader is the finding
        stopped = f'at {type(error).__name__} after {path.stat().st_size} bytes'
    return {'stopped': stopped, **{t: (len(s), s[0], s[-1]) for t, s in steps.items()}}


def test_real_time_mode_keeps_the_last_control_when_the_controller_is_late(graph, tmp_path):
    bag_path = tmp_path / 'late.mcap'
    graph.start('metrics_recorder', f'bag_path:={bag_path}')
    graph.start('plant_sim')
    graph.start('nmpc_controller', 'horizon:=24')
    # 900 s in 3 ms of wall time: far less than an MPC solve, so deadlines are missed.
    graph.start('weather_replayer', 'days:=0.5', 'real_time_factor:=300000.0')
    assert graph.wait('weather_replayer', timeout=120) == 0, graph.log('weather_replayer')
    time.sleep(1.0)
    graph.stop()
    assert 'no control for step' in graph.log('plant_sim')
    trajectory = read_bag(bag_path).trajectory
    assert trajectory.steps == 48 and np.isfinite(trajectory.u[:-1]).all()
    held = [k for k in range(1, 48) if np.array_equal(trajectory.u[k], trajectory.u[k - 1])]
    assert held, 'a late controller must leave the previous control in force'


def test_replay_feeds_a_live_recorder_the_same_run(graph, tmp_path):
    """The replayed messages name the run that recorded them: a live recorder of that run
    takes them (replay says which)."""
    original = tmp_path / 'original' / 'run.mcap'
    run = f'run_id:={injector.RUN}'
    graph.start('metrics_recorder', f'bag_path:={original}', 'controller:=rule', run)
    graph.start('plant_sim', run)
    graph.start('nmpc_controller', 'model:=rule', run)
    graph.start('weather_replayer', 'days:=0.5', run)
    assert graph.wait('weather_replayer', timeout=120) == 0
    graph.stop()
    copy = tmp_path / 'replayed' / 'run.mcap'
    graph.start('recorder2', f'bag_path:={copy}', run, executable_name='metrics_recorder')
    replay = subprocess.run([executable('greenhouse-ros'), 'replay', str(original),
                             '--skip-metrics', '--wait-s', '3'], env=graph.env,
                            capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert f'of run {injector.RUN} (a live node takes them with {run})' in replay.stderr
    time.sleep(1.0)
    graph.stop()
    a, b = read_bag(original), read_bag(copy)
    assert_same_trajectory(b.trajectory, a.trajectory)
    assert b.counts['/greenhouse/metrics'] > 0   # the live recorder scored the replay


def test_replay_plays_a_bag_of_several_runs_as_recorded(ros_env, tmp_path):
    """Scoring such a bag needs --run; replaying it does not: every message goes out."""
    from rclpy.serialization import serialize_message
    path = tmp_path / 'runs' / 'run.mcap'
    writer = BagWriter(path, metadata={'controller': 'rule'})   # names no run
    topics = (contract.WEATHER, contract.MEASUREMENT)
    for topic in topics:
        writer.add_topic(topic.name, contract.FLOAT64_MULTI_ARRAY, _qos.OFFERED)
    values = {contract.WEATHER: [0.0, 7e-4, 5.0, 5e-3], contract.MEASUREMENT: [3.5, 500, 15, 80]}
    for run_id in ('ra', 'rb'):
        for k in range(3):
            for topic in topics:
                writer.write(topic.name, serialize_message(to_msg(topic, k, values[topic],
                                                                  run_id)), k * 900 * 10 ** 9)
    writer.close()
    with pytest.raises(BagRunError):
        read_bag(path)
    replay = subprocess.run([executable('greenhouse-ros'), 'replay', str(path), '--wait-s', '0'],
                            env=ros_env, capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert 'replayed 12 messages of several runs' in replay.stderr


@pytest.mark.parametrize('node, param, message', [
    ('weather_replayer', 'days:=-3.0', 'days=-3.0: must be in'),
    ('weather_replayer', 'weather:=/nonexistent.csv', 'weather file not found'),
    ('nmpc_controller', 'model:=transformer', "model='transformer'"),
    ('weather_replayer', 'start:=2014-13-01', "start='2014-13-01': expected YYYY-MM-DD"),
])
def test_nodes_refuse_bad_parameters_at_start(ros_env, node, param, message):
    result = subprocess.run([executable(node), '--ros-args', '-p', param], env=ros_env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert message in result.stdout + result.stderr


def test_a_node_refuses_an_unknown_executor_by_name(ros_env):
    result = subprocess.run([executable('plant_sim')],
                            env=dict(ros_env, GREENHOUSE_ROS_EXECUTOR='multi'),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "GREENHOUSE_ROS_EXECUTOR='multi': expected events or single" in result.stderr


def test_the_embedded_synthetic_start_is_the_benchmark_season():
    assert make_weather('synthetic', days=1).start == datetime(2014, 2, 9)

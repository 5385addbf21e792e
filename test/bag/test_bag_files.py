"""Bags on disk: a foreign writer of the same contract, cut-off files, foreign files."""

from datetime import datetime
import subprocess
import sys

from mcap.writer import Writer as RawWriter
from mcap_ros2.writer import Writer as Ros2Writer
import numpy as np
import pytest

from greenhouse_ros.bag import (BagConflictError, BagFormatError, BagRunError, contract,
                                read_bag, Sample, TrajectoryAssembler)
from greenhouse_ros.bag.schema import message_definition
from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import RuleBasedController
from greenhouse_ros.errors import ContractError
from greenhouse_ros.scores import score
from greenhouse_ros.weather import synthetic_weather

STEP_NS = 900 * 10 ** 9


@pytest.fixture(scope='module')
def known_run():
    weather = synthetic_weather(start=datetime(2014, 4, 1), days=0.5)
    return run_closed_loop(RuleBasedController(), weather, scenario='hand', forecast_steps=6)


def message(topic, step, values, run_id=''):
    dims, data = contract.encode(topic, step, values, run_id)
    return {'layout': {'dim': [{'label': label, 'size': size, 'stride': stride}
                               for label, size, stride in dims], 'data_offset': 0},
            'data': data}


def write_foreign_bag(path, trajectory, *, extra=(), run_id='', recorded_run=None):
    """The run written by another program (mcap_ros2's writer) that follows the contract: its
    messages name run `run_id`, its metadata `recorded_run` (None: names no run)."""
    with path.open('wb') as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef(contract.FLOAT64_MULTI_ARRAY,
                                        message_definition(contract.FLOAT64_MULTI_ARRAY))
        run = {} if recorded_run is None else {'run_id': recorded_run}
        writer._writer.add_metadata('greenhouse_ros', {'controller': 'foreign',
                                                       'scenario': 'hand', **run})
        for k in range(len(trajectory)):
            rows = [(contract.WEATHER, trajectory.d[k]), (contract.MEASUREMENT, trajectory.y[k]),
                    (contract.STATE, trajectory.x[k])]
            if k < trajectory.steps:
                rows += [(contract.APPLIED_CONTROL, trajectory.u[k]),
                         (contract.CONTROLLER_STATUS, [trajectory.solve_time_s[k], 0, 1, 0, 0])]
            for topic, values in rows:
                writer.write_message(topic.name, schema, message(topic, k, values, run_id),
                                     log_time=k * STEP_NS)
        for topic_name, msg in extra:
            writer.write_message(topic_name, schema, msg, log_time=0)
        writer.finish()


def test_a_foreign_writer_with_the_same_contract_scores_the_same(tmp_path, known_run):
    path = tmp_path / 'foreign.mcap'
    write_foreign_bag(path, known_run)
    bag = read_bag(path)
    for name in ('d', 'x', 'y'):
        np.testing.assert_array_equal(getattr(bag.trajectory, name), getattr(known_run, name))
    np.testing.assert_array_equal(bag.trajectory.u[:-1], known_run.u[:-1])
    assert bag.metadata['controller'] == 'foreign' and not bag.truncated
    ours, theirs = score(known_run).as_dict(), score(bag.trajectory).as_dict()
    for key in ('temp_violation_pct', 'hum_violation_pct', 'epi_hfl_m2', 'dry_matter_g_m2',
                'heating_kwh_m2', 'co2_kg_m2', 'steps'):
        assert theirs[key] == ours[key], key


def test_messages_that_break_the_contract_are_counted_and_skipped(tmp_path, known_run):
    path = tmp_path / 'dirty.mcap'
    bad = message(contract.MEASUREMENT, 1, [1.0, 2.0, 3.0, 4.0])
    bad['data'][2] = float('nan')
    wrong_labels = message(contract.APPLIED_CONTROL, 2, [9.0, 9.0, 9.0])
    wrong_labels['layout']['dim'][1]['label'] = 'step,a,b,c'
    write_foreign_bag(path, known_run, extra=[(contract.MEASUREMENT.name, bad),
                                              (contract.APPLIED_CONTROL.name, wrong_labels)])
    bag = read_bag(path)
    assert bag.trajectory.meta['rejected_messages'] == 2
    np.testing.assert_array_equal(bag.trajectory.y, known_run.y)


def test_different_messages_for_one_step_refuse_the_bag_unless_told(tmp_path, known_run):
    """A forged, plausible measurement of step 1 beside the plant's: never picked silently."""
    path = tmp_path / 'forged.mcap'
    forged = message(contract.MEASUREMENT, 1, known_run.y[1] + [0.0, 0.0, 1.0, 0.0])
    repeated = message(contract.WEATHER, 2, known_run.d[2])   # said again, to the bit
    write_foreign_bag(path, known_run, extra=[(contract.MEASUREMENT.name, forged),
                                              (contract.WEATHER.name, repeated)])
    with pytest.raises(BagConflictError,
                       match=r'1 messages differ .* \(/greenhouse/measurement step 1\)'):
        read_bag(path)
    kept = read_bag(path, on_conflict='first')
    np.testing.assert_array_equal(kept.trajectory.y, known_run.y)   # the plant's came first
    assert kept.trajectory.meta['conflicting_messages'] == 1
    assert kept.trajectory.meta['duplicate_messages'] == 1
    cli = subprocess.run([sys.executable, '-m', 'greenhouse_ros.cli.main', 'score', str(path)],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2 and '/greenhouse/measurement step 1' in cli.stderr
    cli = subprocess.run([sys.executable, '-m', 'greenhouse_ros.cli.main', 'score', str(path),
                          '--on-conflict', 'first'], capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0 and '1 conflicting messages (the first kept)' in cli.stderr


def _other_runs_steps(trajectory, steps=(1, 2)):
    """Plausible measurements and applied controls of other runs (another graph on the domain,
    and a node of none) for steps the run has too, each different from the run's own."""
    return [(topic.name, message(topic, k, values + 1.0, run_id))
            for run_id in ('rother', '') for k in steps
            for topic, values in ((contract.MEASUREMENT, trajectory.y[k]),
                                  (contract.APPLIED_CONTROL, trajectory.u[k]))]


def test_a_bag_is_scored_on_the_run_its_recorder_names(tmp_path, known_run):
    """The recorder of one of two graphs on a domain keeps the other's messages too: they are
    counted as foreign and left out, neither conflicts nor the trajectory."""
    path = tmp_path / 'two_runs.mcap'
    extra = _other_runs_steps(known_run)
    write_foreign_bag(path, known_run, extra=extra, run_id='rours', recorded_run='rours')
    bag = read_bag(path)
    np.testing.assert_array_equal(bag.trajectory.y, known_run.y)
    np.testing.assert_array_equal(bag.trajectory.u[:-1], known_run.u[:-1])
    meta = bag.trajectory.meta
    assert (meta['run_id'], meta['foreign_messages'], meta['conflicting_messages']) \
        == ('rours', len(extra), 0)
    cli = subprocess.run([sys.executable, '-m', 'greenhouse_ros.cli.main', 'score', str(path)],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert f'run rours: {known_run.steps} steps, 0 rejected messages, {len(extra)} messages ' \
        'of other runs skipped' in cli.stderr


def test_a_bag_of_several_runs_naming_none_is_refused_unless_told_which(tmp_path, known_run):
    """Recorded by another tool, which names no run: which run the bag is the record of is not
    the reader's call (`--run` says it); a bag of one run needs no choice."""
    path = tmp_path / 'runs.mcap'
    write_foreign_bag(path, known_run, extra=_other_runs_steps(known_run), run_id='rours')
    with pytest.raises(BagRunError, match=r'messages of 3 runs \(\(none\): 4, rother: 4, '
                                          r'rours: \d+\) and no run recorded.*--run ID'):
        read_bag(path)
    bag = read_bag(path, run='rours')
    np.testing.assert_array_equal(bag.trajectory.y, known_run.y)
    assert bag.trajectory.meta['foreign_messages'] == 8
    with pytest.raises(BagRunError, match="no messages of run 'rnone'"):
        read_bag(path, run='rnone')
    score_cli = [sys.executable, '-m', 'greenhouse_ros.cli.main', 'score', str(path)]
    cli = subprocess.run(score_cli, capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2 and '--run ID says which one' in cli.stderr, cli.stderr
    cli = subprocess.run(score_cli + ['--run', 'rours'], capture_output=True, text=True,
                         timeout=120)
    assert cli.returncode == 0 and '8 messages of other runs skipped' in cli.stderr, cli.stderr
    alone = tmp_path / 'alone.mcap'
    write_foreign_bag(alone, known_run, run_id='rours')
    assert read_bag(alone).trajectory.meta['run_id'] == 'rours'


def test_a_cut_off_bag_is_a_clear_error_unless_asked_to_recover(tmp_path, known_run):
    path = tmp_path / 'cut.mcap'
    with path.open('wb') as f:   # small chunks, as the recorder writes them
        writer = Ros2Writer(f, chunk_size=2048)
        schema = writer.register_msgdef(contract.FLOAT64_MULTI_ARRAY,
                                        message_definition(contract.FLOAT64_MULTI_ARRAY))
        for k in range(known_run.steps):
            for topic, values in [(contract.WEATHER, known_run.d[k]),
                                  (contract.MEASUREMENT, known_run.y[k]),
                                  (contract.APPLIED_CONTROL, known_run.u[k])]:
                writer.write_message(topic.name, schema, message(topic, k, values),
                                     log_time=k * STEP_NS)
        writer.finish()
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagFormatError, match='truncated or corrupt.*--allow-truncated'):
        read_bag(path)
    bag = read_bag(path, allow_truncated=True)
    assert bag.truncated and 0 < bag.trajectory.steps < known_run.steps
    rows = len(bag.trajectory)
    np.testing.assert_array_equal(bag.trajectory.y, known_run.y[:rows])


def test_foreign_files_get_a_clear_error(tmp_path):
    text = tmp_path / 'notes.mcap'
    text.write_text('hello')
    with pytest.raises(BagFormatError, match='not an MCAP file'):
        read_bag(text)
    other = tmp_path / 'other.mcap'
    with other.open('wb') as f:
        writer = RawWriter(f)
        writer.start(profile='ros2')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        channel = writer.register_channel('/chatter', 'cdr', schema)
        writer.add_message(channel, 0, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00', 0)
        writer.finish()
    with pytest.raises(BagFormatError, match=r'holds none of the greenhouse topics \(/chatter\)'):
        read_bag(other)
    with pytest.raises(FileNotFoundError, match='bag not found'):
        read_bag(tmp_path / 'missing.mcap')
    # A contract topic in another encoding than CDR: named, not read as CDR.
    json_bag = tmp_path / 'json.mcap'
    with json_bag.open('wb') as f:
        writer = RawWriter(f)
        writer.start(profile='ros2')
        schema = writer.register_schema(contract.FLOAT64_MULTI_ARRAY, 'ros2msg',
                                        message_definition(contract.FLOAT64_MULTI_ARRAY).encode())
        channel = writer.register_channel(contract.MEASUREMENT.name, 'json', schema)
        writer.add_message(channel, 0, b'{"data": [1, 2, 3, 4]}', 0)
        writer.finish()
    with pytest.raises(BagFormatError, match=r"cannot decode 'json' with 'ros2msg' schemas"):
        read_bag(json_bag)


def test_schema_text_is_the_full_concatenated_definition():
    text = message_definition(contract.FLOAT64_MULTI_ARRAY)
    assert 'float64[]' in text and 'MultiArrayLayout' in text
    sections = text.split('=' * 80 + '\n')
    assert [s.splitlines()[0] for s in sections[1:]] == [
        'MSG: std_msgs/msg/MultiArrayLayout', 'MSG: std_msgs/msg/MultiArrayDimension']
    assert 'MSG: builtin_interfaces/msg/Time' in message_definition(contract.CLOCK_TYPE)


def test_a_step_whose_state_was_not_recorded_is_not_a_complete_row(known_run):
    """A run stopped between a step's measurement and its state ends one row earlier."""
    assembler = TrajectoryAssembler()
    for k in range(4):
        assembler.add(contract.WEATHER, Sample(k, known_run.d[k]))
        assembler.add(contract.MEASUREMENT, Sample(k, known_run.y[k]))
        if k < 3:
            assembler.add(contract.STATE, Sample(k, known_run.x[k]))
            assembler.add(contract.APPLIED_CONTROL, Sample(k, known_run.u[k]))
    assert assembler.last_complete_step() == 2 and assembler.row(3) is None
    assert assembler.missing(3) == [contract.STATE.name]
    assert assembler.missing(4) == [contract.MEASUREMENT.name, contract.WEATHER.name,
                                    contract.APPLIED_CONTROL.name, contract.STATE.name]
    trajectory = assembler.trajectory()
    assert len(trajectory) == 3 and np.isfinite(trajectory.x).all()
    assembler.add(contract.STATE, Sample(3, known_run.x[3]))
    assert assembler.last_complete_step() == 3
    assembler.forget_before(2)   # what the recorder does once rows 0..2 are scored
    assert assembler.row(3) is not None and assembler.row(2) is None
    assert min(min(per_step) for per_step in assembler.samples.values()) == 2


def test_a_record_without_step_0_names_what_step_0_lacks(known_run):
    """What a recorder killed before the plant's step 0 reached a chunk leaves (the replayer's
    messages without the plant's): the error says which topics, not a fixed pair."""
    assembler = TrajectoryAssembler()
    for k in range(3):
        assembler.add(contract.WEATHER, Sample(k, known_run.d[k]))
    with pytest.raises(ContractError, match=r'step 0 has no /greenhouse/measurement$'):
        assembler.trajectory()
    assembler.add(contract.STATE, Sample(1, known_run.x[1]))
    with pytest.raises(ContractError, match='step 0 has no /greenhouse/measurement, '
                                            '/greenhouse/state$'):
        assembler.trajectory()

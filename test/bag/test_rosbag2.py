"""Bags as rosbag2 writes them: metadata.yaml and the 'rosbag2' MCAP record, read by rosbags."""

from pathlib import Path

from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
import yaml

from greenhouse_ros.bag import BagWriter, cdr, contract, read_bag, rosbag2
from greenhouse_ros.diagnostics import Diagnostic, Level, plant_diagnostic
from greenhouse_ros.errors import GreenhouseError
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import to_diagnostic_array, to_diagnostic_cdr, to_msg
from greenhouse_ros.wiring import make_weather

STEP_NS = 900 * 10 ** 9
RUN = 'rtest'
"""The run every message names: a third layout dimension, which rosbags decodes as any other."""


def write_small_bag(path: Path, steps: int = 3, *, diagnostics: bool = False,
                    extra_diagnostics: tuple[bytes, ...] = ()) -> dict[str, int]:
    """A bag of `steps` control steps on four topics (and, if `diagnostics`, the plant's
    health of this run, OK, after another run's and a runless node's, clamped; then each of
    `extra_diagnostics` at the last step); returns the messages per topic."""
    writer = BagWriter(path, metadata={'controller': 'rule', 'scenario': 'test', 'run_id': RUN})
    if diagnostics:
        writer.add_topic(contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTIC_ARRAY, _qos.OFFERED)
    writer.add_topic(contract.CLOCK_TOPIC, contract.CLOCK_TYPE, _qos.OFFERED)
    for topic in (contract.WEATHER, contract.MEASUREMENT, contract.APPLIED_CONTROL):
        writer.add_topic(topic.name, contract.FLOAT64_MULTI_ARRAY, _qos.OFFERED)
    weather = make_weather('synthetic', days=1)
    y, u = np.array([30.0, 600.0, 15.0, 70.0]), np.array([0.5, 1.0, 50.0])
    for k in range(steps + 1):
        clock = Clock()
        clock.clock.sec = k * 900
        writer.write(contract.CLOCK_TOPIC, serialize_message(clock), k * STEP_NS)
        d = weather.forecast(k, 1)[0]
        writer.write(contract.WEATHER.name,
                     serialize_message(to_msg(contract.WEATHER, k, d, RUN)), k * STEP_NS)
        writer.write(contract.MEASUREMENT.name,
                     serialize_message(to_msg(contract.MEASUREMENT, k, y + k, RUN)), k * STEP_NS)
        for run_id, clamped in (('rother', ('x_temp',)), ('', ('x_dw',)), (RUN, ())):
            if diagnostics:
                health = to_diagnostic_array(k, [plant_diagnostic(k, clamped=clamped)], run_id)
                writer.write(contract.DIAGNOSTICS_TOPIC, serialize_message(health), k * STEP_NS)
        if diagnostics and k == steps:
            for data in extra_diagnostics:
                writer.write(contract.DIAGNOSTICS_TOPIC, data, k * STEP_NS)
        if k < steps:
            writer.write(contract.APPLIED_CONTROL.name,
                         serialize_message(to_msg(contract.APPLIED_CONTROL, k, u, RUN)),
                         k * STEP_NS)
    writer.close()
    return {contract.CLOCK_TOPIC: steps + 1, contract.WEATHER.name: steps + 1,
            contract.MEASUREMENT.name: steps + 1, contract.APPLIED_CONTROL.name: steps}


def test_the_folder_and_the_file_open_in_rosbags_and_every_message_decodes(tmp_path):
    path = tmp_path / 'run' / 'run.mcap'
    counts = write_small_bag(path)
    for source in (path.parent, path):   # the rosbag2 folder, and the raw MCAP file
        with AnyReader([source]) as reader:
            assert {c.topic: c.msgcount for c in reader.connections} == counts
            seen: dict[str, int] = {}
            for connection, timestamp, raw in reader.messages():
                msg = reader.deserialize(raw, connection.msgtype)
                seen[connection.topic] = seen.get(connection.topic, 0) + 1
                if connection.topic == contract.MEASUREMENT.name:
                    step = timestamp // STEP_NS
                    assert msg.data[0] == step   # the contract's leading step field
                    assert msg.layout.dim[2].label == f'run:{RUN}'
                    assert msg.data[1] == pytest.approx(30.0 + step)
                if connection.topic == contract.CLOCK_TOPIC:
                    assert msg.clock.sec * 10 ** 9 == timestamp
            assert seen == counts
            assert reader.duration == 3 * STEP_NS + 1


def test_a_bags_health_is_its_runs_own(tmp_path):
    """Statuses of another run (another graph on the domain) and of a node of none, for the
    same node name and steps, are left out of the bag's health."""
    path = tmp_path / 'run' / 'run.mcap'
    write_small_bag(path, diagnostics=True)
    health = read_bag(path).health
    assert set(health) == {'plant_sim'}
    assert health['plant_sim'].worst is Level.OK
    assert health['plant_sim'].counts[Level.OK.name] == 4


def test_diagnostics_that_are_no_message_or_name_no_level_are_rejected_not_counted(tmp_path):
    """A DiagnosticArray cut short, and a status whose level is none of diagnostic_msgs' (7),
    beside a valid ERROR of a new node: the two count as rejected messages, the ERROR as
    health, and the run's trajectory is read as without them."""
    path = tmp_path / 'run' / 'run.mcap'
    error = Diagnostic('nmpc_controller: step 3', Level.ERROR, 'solver failed', ())
    valid = to_diagnostic_cdr(3, [error], RUN)
    no_level = cdr.encode_diagnostic_array(3 * 900, [
        (7, 'plant_sim: health', '', 'greenhouse_ros', [(contract.RUN_ID_KEY, RUN)])])
    assert cdr.decode_diagnostic_array(no_level)[0][0] == 7   # read, then refused by level
    write_small_bag(path, diagnostics=True, extra_diagnostics=(valid[:-9], no_level, valid))
    bag = read_bag(path)
    assert bag.trajectory.meta['rejected_messages'] == 2
    assert bag.health['plant_sim'].counts[Level.OK.name] == 4
    assert bag.health['nmpc_controller'].worst is Level.ERROR
    assert bag.health['nmpc_controller'].first_worst == 'solver failed'
    np.testing.assert_array_equal(bag.trajectory.y, read_bag(_plain(tmp_path)).trajectory.y)


def _plain(tmp_path: Path) -> Path:
    path = tmp_path / 'plain' / 'run.mcap'
    write_small_bag(path)
    return path


def test_metadata_is_rosbag2s_version_9_in_the_folder_and_in_the_file(tmp_path):
    path = tmp_path / 'run' / 'run.mcap'
    counts = write_small_bag(path)
    text = (path.parent / rosbag2.METADATA_FILE).read_text()
    assert '&id' not in text and '*id' not in text   # plain YAML, no anchors, as rosbag2's
    folder = yaml.safe_load(text)
    info = folder['rosbag2_bagfile_information']
    with path.open('rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert yaml.safe_load(records['rosbag2']['serialized_metadata']) == info
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run.mcap']
    assert info['message_count'] == sum(counts.values())
    assert info['custom_data']['controller'] == 'rule'
    listed = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert {name: t['message_count'] for name, t in listed.items()} == counts
    measurement = listed[contract.MEASUREMENT.name]['topic_metadata']
    assert measurement['type'] == contract.FLOAT64_MULTI_ARRAY
    assert measurement['type_description_hash'].startswith('RIHS01_')
    # The folder lists the same QoS profile the channel's metadata carries, as the nodes use.
    assert measurement['offered_qos_profiles'] == yaml.safe_load(_qos.OFFERED.yaml())
    assert measurement['offered_qos_profiles'][0]['durability'] == 'transient_local'
    with Reader(path.parent) as reader:   # rosbags parses the QoS into its own profile
        profile = next(c for c in reader.connections
                       if c.topic == contract.MEASUREMENT.name).ext.offered_qos_profiles[0]
        assert profile.depth == _qos.DEPTH


def test_score_reads_the_folder_as_it_reads_the_file(tmp_path):
    path = tmp_path / 'run' / 'run.mcap'
    write_small_bag(path)
    by_folder, by_file = read_bag(path.parent), read_bag(path)
    assert by_folder.path == path
    np.testing.assert_array_equal(by_folder.trajectory.y, by_file.trajectory.y)


def test_a_folder_that_holds_another_bag_is_refused_before_recording(tmp_path):
    write_small_bag(tmp_path / 'first.mcap')
    with pytest.raises(GreenhouseError, match=r'bag_path=.*second\.mcap.*first\.mcap'):
        BagWriter(tmp_path / 'second.mcap')
    assert not (tmp_path / 'second.mcap').exists()
    write_small_bag(tmp_path / 'first.mcap')   # the same file again: its own folder, rewritten


def test_a_folder_without_metadata_is_not_a_bag(tmp_path):
    with pytest.raises(FileNotFoundError, match='without metadata.yaml'):
        read_bag(tmp_path)


def test_run_exits_2_when_the_bag_holds_fewer_steps_than_the_season(
        tmp_path, monkeypatch, capsys):
    """Every node exiting 0 is not taken as a complete season: `run` counts the bag's steps,
    writes what it holds, and fails naming the shortfall."""
    from greenhouse_ros.cli import main as cli
    from greenhouse_ros.cli import run as run_cli

    def short_season(args, out, *, progress=None):
        write_small_bag(out / 'run.mcap', steps=3)
        return out / 'run.mcap', 96
    monkeypatch.setattr(run_cli, 'run_graph', short_season)
    out = tmp_path / 'short'
    assert cli.main(['run', '--days', '1', '--no-figures', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert "the bag holds 3 of the season's 96 steps" in err, err
    assert {'trajectory.csv', 'scores.json'} <= {p.name for p in out.iterdir()}

    def full_season(args, out, *, progress=None):
        write_small_bag(out / 'run.mcap', steps=3)
        return out / 'run.mcap', 3
    monkeypatch.setattr(run_cli, 'run_graph', full_season)
    assert cli.main(['run', '--days', '1', '--no-figures', '--out', str(tmp_path / 'full')]) == 0

"""The Foxglove layout in config/foxglove plots what the message contract carries."""

import json
from pathlib import Path
import re

from greenhouse_ros.bag import contract
from greenhouse_ros.diagnostics import HARDWARE_ID

LAYOUT = Path(__file__).resolve().parents[1] / 'config' / 'foxglove' / 'greenhouse_run.json'
TOPICS = {t.name: t for t in vars(contract).values() if isinstance(t, contract.Topic)}


def _panel_ids(node):
    if isinstance(node, str):
        return [node]
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def test_every_panel_is_placed_and_every_placed_panel_is_configured():
    layout = json.loads(LAYOUT.read_text())
    placed = _panel_ids(layout['layout'])
    assert sorted(placed) == sorted(layout['configById']), (placed, list(layout['configById']))


def test_every_plotted_path_is_a_contract_field_with_its_own_name():
    layout = json.loads(LAYOUT.read_text())
    paths = [p for key, panel in layout['configById'].items() if key.startswith('Plot!')
             for p in panel['paths']]
    assert len(paths) >= 10
    for path in paths:
        match = re.fullmatch(r'(/[\w/]+)\.data\[(\d+)\]', path['value'])
        assert match, path
        topic = TOPICS[match.group(1)]
        # data[0] is the step; the label must be the field at that index (SPEC §7 layouts)
        assert ('step', *topic.fields)[int(match.group(2))] == path['label'], path
    raw = [panel['topicPath'] for key, panel in layout['configById'].items()
           if key.startswith('RawMessages!')]
    assert raw and all(topic in TOPICS for topic in raw)


def test_the_diagnostics_panel_shows_the_nodes_health_topic():
    layout = json.loads(LAYOUT.read_text())
    panels = [panel for key, panel in layout['configById'].items()
              if key.startswith('DiagnosticSummary!')]
    assert [p['topicToRender'] for p in panels] == [contract.DIAGNOSTICS_TOPIC]
    assert panels[0]['hardwareIdFilter'] == HARDWARE_ID

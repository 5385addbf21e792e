"""The core never imports rclpy, and the stages import only stages to their left (STYLE §2)."""

import ast
from pathlib import Path
import subprocess
import sys

PACKAGE = Path(__file__).resolve().parents[1] / 'greenhouse_ros'
PIPELINE = ['errors', 'config_files', 'interrupt', 'sweeps', 'plant', 'weather', 'control',
            'diagnostics', 'closed_loop', 'learning', 'scores', 'bag']


def test_core_does_not_import_rclpy():
    probe = ('import sys, greenhouse_ros.closed_loop, greenhouse_ros.scores, '
             'greenhouse_ros.bag, greenhouse_ros.graph_config, greenhouse_ros.wiring, '
             'greenhouse_ros.cli.main; print("rclpy" in sys.modules)')
    assert subprocess.check_output([sys.executable, '-c', probe], text=True).strip() == 'False'


def stage_of(module: str) -> str | None:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[0] == 'greenhouse_ros' else None


def test_stages_import_only_stages_to_their_left():
    offences = []
    for path in PACKAGE.rglob('*.py'):
        own = path.relative_to(PACKAGE).parts[0].removesuffix('.py')
        if own not in PIPELINE:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                other = stage_of(name)
                if other in PIPELINE and PIPELINE.index(other) > PIPELINE.index(own):
                    offences.append(f'{path.relative_to(PACKAGE)} imports {name}')
    assert not offences, offences

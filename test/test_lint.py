"""Lint with the configuration of setup.cfg, which mirrors ament_flake8 (99 columns, Google)."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_flake8():
    result = subprocess.run([sys.executable, '-m', 'flake8', 'greenhouse_ros', 'test', 'bench',
                             'tools'], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy():
    result = subprocess.run([sys.executable, '-m', 'mypy', 'greenhouse_ros'], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr

"""Wall time of a season through the ROS graph against the in-process simulator, side by side.

Usage: python bench/bench_graph_vs_simulate.py [--days 40] [--controller mpc]
Runs `greenhouse-ros simulate` and `greenhouse-ros run` on the same scenario (embedded
synthetic weather) one after the other, checks that they give the same trajectory, and prints
both wall times and their ratio.
"""

import argparse
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from greenhouse_ros.closed_loop import Trajectory


def timed(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=40.0)
    parser.add_argument('--controller', default='mpc', choices=('mpc', 'rule'))
    args = parser.parse_args()
    exe = shutil.which('greenhouse-ros', path=str(Path(sys.executable).parent))
    if exe is None:
        raise SystemExit('greenhouse-ros is not installed beside this Python (tools/install.sh)')
    with tempfile.TemporaryDirectory() as tmp:
        common = ['--controller', args.controller, '--days', str(args.days), '--no-figures']
        t_sim = timed([exe, 'simulate', *common, '--out', f'{tmp}/sim'])
        t_graph = timed([exe, 'run', *common, '--out', f'{tmp}/graph'])
        a = Trajectory.read_csv(f'{tmp}/sim/trajectory.csv')
        b = Trajectory.read_csv(f'{tmp}/graph/trajectory.csv')
        worst = float(np.abs(a.y - b.y).max())
    print(f'{args.controller}, {args.days:g} synthetic days ({a.steps} steps), whole commands:')
    print('| loop | wall time [s] | per step [ms] |')
    print('|---|---:|---:|')
    print(f'| in-process (simulate) | {t_sim:.1f} | {1e3 * t_sim / a.steps:.1f} |')
    print(f'| ROS graph (run) | {t_graph:.1f} | {1e3 * t_graph / a.steps:.1f} |')
    print(f'ratio graph / in-process: {t_graph / t_sim:.2f}; max |y difference| {worst:.1e}')


if __name__ == '__main__':
    main()

"""Soak: a long season through the ROS graph beside the in-process loop; memory, bag, time.

Usage: python bench/bench_soak.py [--days 365] [--controller mpc] [--horizon 24]
Runs `greenhouse-ros simulate` and then `greenhouse-ros run` on the same scenario (embedded
synthetic weather), and while the graph runs samples each node's resident memory
(/proc/<pid>/status VmRSS) and CPU time (/proc/<pid>/stat) as the replayer announces each
simulated day. Prints per node the memory after day 1 and on the last day with its growth,
the CPU seconds spent in day 2 and in the last day (equal if a node's work per step does not
grow with the season), the bag's size, both wall times and their ratio, and whether the two
trajectories agree.
"""

import argparse
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from greenhouse_ros.closed_loop import Trajectory

NODES = ('weather_replayer', 'plant_sim', 'nmpc_controller', 'metrics_recorder')
_DAY = re.compile(r'day (\d+(?:\.\d+)?) of')
_TICKS = float(os.sysconf('SC_CLK_TCK'))   # clock ticks per second of /proc/<pid>/stat


def children(pid: int) -> dict[str, int]:
    """The node processes `run` started: name -> pid."""
    found = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) != pid:
                continue
            command = (stat.parent / 'cmdline').read_bytes().decode(errors='replace')
        except (OSError, IndexError, ValueError):
            continue   # the process ended while we looked
        for name in NODES:
            if name in command:
                found[name] = int(stat.parent.name)
    return found


def sample(pid: int) -> tuple[float, float] | None:
    """(resident memory [MiB], CPU time [s]) of a process, None once it has ended (a zombie,
    exited but not yet reaped by `run`, has a status without VmRSS)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    rss = re.search(r'VmRSS:\s+(\d+)', status)
    if rss is None:
        return None
    return int(rss.group(1)) / 1024.0, (int(fields[11]) + int(fields[12])) / _TICKS


def run_graph(exe: str, common: list[str], out: Path
              ) -> tuple[float, dict[str, dict[int, tuple[float, float]]]]:
    """Wall time, and per node its (RSS, CPU) first seen in each simulated day."""
    log = out / 'logs' / 'weather_replayer.log'
    t0 = time.perf_counter()
    process = subprocess.Popen([exe, 'run', *common, '--out', str(out)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    by_day: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in NODES}
    while process.poll() is None:
        seen = _DAY.findall(log.read_text(errors='replace')) if log.exists() else []
        day = int(float(seen[-1])) if seen else 0
        for name, pid in children(process.pid).items():
            now = sample(pid)
            if now is not None and day not in by_day[name]:
                by_day[name][day] = now
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    if process.returncode != 0:
        raise SystemExit(f'run failed ({process.returncode}); see {out}/logs')
    return wall, by_day


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=365.0)
    parser.add_argument('--controller', default='mpc', choices=('mpc', 'rule', 'gru', 'lstm'))
    parser.add_argument('--horizon', type=int, default=24)
    args = parser.parse_args()
    exe = shutil.which('greenhouse-ros', path=str(Path(sys.executable).parent))
    if exe is None:
        raise SystemExit('greenhouse-ros is not installed beside this Python (tools/install.sh)')
    common = ['--controller', args.controller, '--days', str(args.days), '--horizon',
              str(args.horizon), '--no-figures']
    with tempfile.TemporaryDirectory() as tmp:
        print(f'in-process: {args.controller}{args.horizon}, {args.days:g} days ...',
              file=sys.stderr)
        t0 = time.perf_counter()
        subprocess.run([exe, 'simulate', *common, '--out', f'{tmp}/sim'], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_sim = time.perf_counter() - t0
        print(f'in-process: {t_sim:.0f} s; graph ...', file=sys.stderr)
        t_graph, by_day = run_graph(exe, common, Path(tmp) / 'graph')
        a = Trajectory.read_csv(f'{tmp}/sim/trajectory.csv')
        b = Trajectory.read_csv(f'{tmp}/graph/trajectory.csv')
        bag_mib = (Path(tmp) / 'graph' / 'run.mcap').stat().st_size / 2 ** 20
    same = len(a) == len(b) and float(np.abs(a.y - b.y).max()) < 1e-9
    print(f'{args.controller}{args.horizon}, {args.days:g} synthetic days ({a.steps} steps); '
          'each node sampled as the replayer announces each day:')
    print('| node | RSS after day 1 [MiB] | RSS on the last day [MiB] | growth | '
          'CPU s in day 2 | CPU s in the last day |')
    print('|---|---:|---:|---:|---:|---:|')
    for name in NODES:
        days = sorted(by_day[name])
        if len(days) < 3 or days[0] > 1:
            print(f'| {name} | not sampled ({len(days)} days seen) | | | | |')
            continue
        first, last = by_day[name][1], by_day[name][days[-1]]
        day_2 = by_day[name][2][1] - first[1]
        last_day = last[1] - by_day[name][days[-2]][1]
        growth = 100 * (last[0] / first[0] - 1)
        print(f'| {name} | {first[0]:.0f} | {last[0]:.0f} | {growth:+.1f} % | {day_2:.2f} | '
              f'{last_day:.2f} |')
    print(f'bag: {bag_mib:.1f} MiB ({1024 * bag_mib / a.steps:.1f} KiB per step)')
    print(f'wall time: in-process {t_sim:.0f} s, graph {t_graph:.0f} s, ratio graph / '
          f'in-process {t_graph / t_sim:.2f}')
    print(f'trajectories {"agree (max |y difference| < 1e-9)" if same else "DIFFER"}')


if __name__ == '__main__':
    main()

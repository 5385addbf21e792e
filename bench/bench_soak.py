"""Soak: a long season through the ROS graph beside the in-process loop; memory, bag, time.

Usage: python bench/bench_soak.py [--days 365] [--controller mpc] [--horizon 24]
       [--layouts processes single-process] [--rounds 1]
Runs `greenhouse-ros simulate` and then `greenhouse-ros run` on the same scenario (embedded
synthetic weather), once per layout: a process per node (`run`), and the four nodes in one
process (`run --single-process`, greenhouse_graph). With --rounds N it does that N times
over, so a layout's ratio is taken against the in-process run beside it, and prints the median
of the rounds' ratios with each round's (this machine's speed drifts by more than the
difference between layouts over minutes). While the graph runs it samples each
process's resident memory (/proc/<pid>/status VmRSS) and CPU time (/proc/<pid>/stat) as the
replayer announces each simulated day. Prints per process the memory after day 1 and on the
last day with its growth, the CPU seconds spent in day 2 and in the last day (equal if a
node's work per step does not grow with the season), the bag's size, the wall times and each
layout's ratio to the in-process loop, and whether the trajectories agree (memory and CPU: the
last round). And where each layout's wall time went (the last round, from the replayer's log
stamps): start-up (process start to step 0, discovery included), stepping (step 0 to the
season's last measurement) and after it (the recorder's drain, the processes' exit, `run`
reading the bag back and scoring it), so that a ratio's fixed costs are told from its cost a
step.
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
GRAPH_PROCESS = 'greenhouse_graph'
LAYOUTS = {'processes': [], 'single-process': ['--single-process']}
_DAY = re.compile(r'day (\d+(?:\.\d+)?) of')
_STAMP = r'\[INFO\] \[(\d+\.\d+)\] \[weather_replayer\]: '
_FIRST_STEP = re.compile(_STAMP + r'day 0 of')
_COMPLETE = re.compile(_STAMP + r'season complete')
_TICKS = float(os.sysconf('SC_CLK_TCK'))   # clock ticks per second of /proc/<pid>/stat


def children(pid: int, names: tuple[str, ...]) -> dict[str, int]:
    """The processes `run` started whose command line names one of `names`: name -> pid."""
    found = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) != pid:
                continue
            command = (stat.parent / 'cmdline').read_bytes().decode(errors='replace')
        except (OSError, IndexError, ValueError):
            continue   # the process ended while we looked
        for name in names:
            if name in command:
                found[name] = int(stat.parent.name)
                break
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


def phases(log_text: str, started: float, ended: float) -> tuple[float, float, float]:
    """(start-up, stepping, after the season) [s] of a run that began at `started` and ended at
    `ended` (s since the epoch, as the ROS log stamps), from the replayer's log lines."""
    first, complete = _FIRST_STEP.search(log_text), _COMPLETE.search(log_text)
    if first is None or complete is None:
        raise SystemExit("the replayer's log has no 'day 0 of' or 'season complete' line")
    step_0, last = float(first.group(1)), float(complete.group(1))
    return step_0 - started, last - step_0, ended - last


def run_graph(exe: str, common: list[str], out: Path, layout: str
              ) -> tuple[float, dict[str, dict[int, tuple[float, float]]],
                         tuple[float, float, float]]:
    """Wall time, per process its (RSS, CPU) first seen in each simulated day, and the phases
    of the wall time."""
    names = (GRAPH_PROCESS,) if LAYOUTS[layout] else NODES
    log = out / 'logs' / f'{names[0]}.log'   # the one that holds the replayer
    started = time.time()   # the log's clock, for the phases
    t0 = time.perf_counter()
    process = subprocess.Popen([exe, 'run', *common, *LAYOUTS[layout], '--out', str(out)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    by_day: dict[str, dict[int, tuple[float, float]]] = {name: {} for name in names}
    pids: dict[str, int] = {}
    while process.poll() is None:
        seen = _DAY.findall(log.read_text(errors='replace')) if log.exists() else []
        day = int(float(seen[-1])) if seen else 0
        if len(pids) < len(names):   # scan /proc until every process is found, then not:
            pids = children(process.pid, names)   # a fast graph's days last a fraction
        for name, pid in pids.items():            # of a second, and each must be sampled
            now = sample(pid)
            if now is not None and day not in by_day[name]:
                by_day[name][day] = now
        time.sleep(0.05)
    wall = time.perf_counter() - t0
    ended = time.time()
    if process.returncode != 0:
        raise SystemExit(f'run failed ({process.returncode}); see {out}/logs')
    return wall, by_day, phases(log.read_text(errors='replace'), started, ended)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=365.0)
    parser.add_argument('--controller', default='mpc', choices=('mpc', 'rule', 'gru', 'lstm'))
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--layouts', nargs='+', choices=tuple(LAYOUTS), default=list(LAYOUTS))
    parser.add_argument('--rounds', type=int, default=1)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f'--rounds {args.rounds}: expected at least 1')
    exe = shutil.which('greenhouse-ros', path=str(Path(sys.executable).parent))
    if exe is None:
        raise SystemExit('greenhouse-ros is not installed beside this Python (tools/install.sh)')
    common = ['--controller', args.controller, '--days', str(args.days), '--horizon',
              str(args.horizon), '--no-figures']
    sims: list[float] = []
    walls: dict[str, list[float]] = {layout: [] for layout in args.layouts}
    samples, agree, bags, split = {}, {layout: True for layout in args.layouts}, {}, {}
    for round_ in range(args.rounds):
        with tempfile.TemporaryDirectory() as tmp:
            print(f'round {round_ + 1} of {args.rounds}, in-process: {args.controller}'
                  f'{args.horizon}, {args.days:g} days ...', file=sys.stderr)
            t0 = time.perf_counter()
            subprocess.run([exe, 'simulate', *common, '--out', f'{tmp}/sim'], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            sims.append(time.perf_counter() - t0)
            a = Trajectory.read_csv(f'{tmp}/sim/trajectory.csv')
            print(f'in-process: {sims[-1]:.0f} s', file=sys.stderr)
            for layout in args.layouts:
                print(f'graph ({layout}) ...', file=sys.stderr)
                out = Path(tmp) / layout
                wall, samples[layout], split[layout] = run_graph(exe, common, out, layout)
                walls[layout].append(wall)
                b = Trajectory.read_csv(out / 'trajectory.csv')
                agree[layout] &= len(a) == len(b) and float(np.abs(a.y - b.y).max()) < 1e-9
                bags[layout] = (out / 'run.mcap').stat().st_size / 2 ** 20
    print(f'{args.controller}{args.horizon}, {args.days:g} synthetic days ({a.steps} steps); '
          'each process sampled as the replayer announces each day:')
    print('| layout | process | RSS after day 1 [MiB] | RSS on the last day [MiB] | growth | '
          'CPU s in day 2 | CPU s in the last day |')
    print('|---|---|---:|---:|---:|---:|---:|')
    for layout, by_day in samples.items():
        for name in by_day:
            days = sorted(by_day[name])
            if len(days) < 3 or days[0] > 1:
                print(f'| {layout} | {name} | not sampled ({len(days)} days seen) | | | | |')
                continue
            first, last = by_day[name][1], by_day[name][days[-1]]
            day_2 = by_day[name][2][1] - first[1]
            last_day = last[1] - by_day[name][days[-2]][1]
            growth = 100 * (last[0] / first[0] - 1)
            print(f'| {layout} | {name} | {first[0]:.0f} | {last[0]:.0f} | {growth:+.1f} % | '
                  f'{day_2:.2f} | {last_day:.2f} |')
    print()
    each = ' (median of rounds)' if args.rounds > 1 else ''
    print(f'| loop | wall time [s]{each} | per step [ms] | ratio to in-process{each} | '
          'ratio in each round | bag [MiB] | trajectory |')
    print('|---|---:|---:|---:|---|---:|---|')
    t_sim = float(np.median(sims))
    print(f'| in-process (simulate) | {t_sim:.0f} | {1e3 * t_sim / a.steps:.1f} | 1.00 | '
          f'{", ".join(f"{t:.0f} s" for t in sims)} | | |')
    for layout, times in walls.items():
        wall = float(np.median(times))
        ratios = [t / sim for t, sim in zip(times, sims)]
        print(f'| graph, {layout} | {wall:.0f} | {1e3 * wall / a.steps:.1f} | '
              f'{float(np.median(ratios)):.2f} | {", ".join(f"{r:.2f}" for r in ratios)} | '
              f'{bags[layout]:.1f} | '
              f'{"agrees (max |y difference| < 1e-9)" if agree[layout] else "DIFFERS"} |')

    print()
    print('| layout (last round) | start-up [s] | stepping [s] | stepping per step [ms] | '
          'after the season [s] |')
    print('|---|---:|---:|---:|---:|')
    for layout, (start_up, stepping, after) in split.items():
        print(f'| {layout} | {start_up:.2f} | {stepping:.2f} | {1e3 * stepping / a.steps:.2f} | '
              f'{after:.2f} |')


if __name__ == '__main__':
    main()

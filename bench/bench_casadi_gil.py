"""Whether CasADi lets another Python thread run, and what a busy one costs an IPOPT solve.

Usage: python bench/bench_casadi_gil.py [--size 400] [--map 20000]
A thread counts in a Python loop (a busy thread: it never waits) beside, in turn: a sleep of
the main thread (its rate alone), a mapped CasADi Function call, and an IPOPT solve (MUMPS, a
chained Rosenbrock problem of --size variables, as cold each time). Printed side by side in one
run: the counting thread's rate during each, and each call's wall time alone, beside the
counter, and beside it with Python's switch interval cut from 5 ms to 0.1 ms. A thread that
counts at its full rate during a call means the call released the GIL; a call that is slower
beside it only at the long interval waits for the GIL to come back (README, "Soak").
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Callable

import casadi as ca
import numpy as np


class Counter:
    """A thread that counts in a loop until stopped."""

    def __init__(self) -> None:
        self.count = 0
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop:
            self.count += 1

    def __enter__(self) -> 'Counter':
        self._thread.start()
        time.sleep(0.05)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop = True
        self._thread.join()


def timed(call: Callable[[], object]) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def beside_counter(call: Callable[[], object]) -> tuple[float, float]:
    """(wall time [s] of `call`, the counter's rate [1/s] meanwhile)."""
    with Counter() as counter:
        before = counter.count
        seconds = timed(call)
        return seconds, (counter.count - before) / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--size', type=int, default=400, help='IPOPT variables')
    parser.add_argument('--map', type=int, default=20000, help='columns of the mapped call')
    args = parser.parse_args()

    x = ca.MX.sym('x', 200)
    mapped = ca.Function('f', [x], [ca.sum1(ca.sin(x) ** 2)]).map(args.map, 'serial')
    columns = ca.DM(np.random.default_rng(0).uniform(size=(200, args.map)))
    z = ca.MX.sym('z', args.size)
    rosenbrock = ca.sum1(100 * (z[1:] - z[:-1] ** 2) ** 2 + (1 - z[:-1]) ** 2)
    solver = ca.nlpsol('rosenbrock', 'ipopt', {'x': z, 'f': rosenbrock},
                       {'ipopt.print_level': 0, 'ipopt.sb': 'yes', 'print_time': False})
    start = np.full(args.size, -1.2)
    calls = {'CasADi Function call (mapped)': lambda: mapped(columns),
             'IPOPT solve': lambda: solver(x0=start)}

    def sleep() -> None:
        time.sleep(0.3)
    _, alone_rate = beside_counter(sleep)
    print(f'counting thread alone: {alone_rate / 1e6:.1f} M counts/s')
    print()
    print('| call | alone [ms] | beside a busy thread [ms] | its count rate meanwhile '
          '[M/s] | beside it, switch interval 0.1 ms [ms] | slowdown beside | slowdown at '
          '0.1 ms |')
    print('|---|---:|---:|---:|---:|---:|---:|')
    interval = sys.getswitchinterval()
    for name, call in calls.items():
        call()   # warm
        alone = min(timed(call) for _ in range(3))
        beside, rate = beside_counter(call)
        sys.setswitchinterval(1e-4)
        try:
            short, _ = beside_counter(call)
        finally:
            sys.setswitchinterval(interval)
        print(f'| {name} | {1e3 * alone:.1f} | {1e3 * beside:.1f} | {rate / 1e6:.1f} | '
              f'{1e3 * short:.1f} | {beside / alone:.2f} | {short / alone:.2f} |')
    print()
    print(f"IPOPT iterations a solve: {solver.stats()['iter_count']}")


if __name__ == '__main__':
    main()

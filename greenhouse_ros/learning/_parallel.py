"""Parallel map for long jobs that Ctrl-C stops cleanly.

Workers ignore SIGINT: CasADi turns an interrupt inside IPOPT into a failed solve, which the
MPC would answer with a fallback and carry on, so an interrupted worker could finish and save
a polluted episode. The parent alone takes the interrupt and terminates the workers; whatever
they were computing is lost, never half-written.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import multiprocessing
import signal
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar('T')
R = TypeVar('R')


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The CLI turns SIGTERM into an interrupt (cli/main.py); a worker, which the parent stops
    # with SIGTERM, must simply die of it.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def parallel_map(func: Callable[[T], R], tasks: Iterable[T], jobs: int) -> Iterator[R]:
    """Results of func over tasks in order, with `jobs` worker processes (1: in-process).

    A worker that dies (e.g. killed for memory) raises BrokenProcessPool here instead of
    leaving the caller waiting for its task forever.
    """
    if jobs <= 1:
        yield from map(func, tasks)
        return
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint,
                               mp_context=multiprocessing.get_context('fork'))
    try:
        yield from pool.map(func, tasks)
    except BaseException:
        workers = list(getattr(pool, '_processes', {}).values())   # no public way to stop them
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in workers:
            worker.terminate()
        raise
    finally:
        pool.shutdown(wait=True)

"""Where the units of a sweep run: worker processes on this machine, or tasks on a Ray cluster.

A sweep (the episodes of `dataset`, the cells of `crossval`, the controller x scenario runs of
`bench table`) is a list of independent units. `run_units` runs a function over them and
yields each result as it finishes; the caller, in the driver process, writes it to the sweep's
resumable files, so a unit's output is either whole on disk or absent, whichever executor ran
it, and a cluster's workers need no shared file system.

local (the default): `jobs` worker processes forked from this one (1: in this process).
Workers ignore SIGINT: CasADi turns an interrupt inside IPOPT into a failed solve, which the
MPC answers with a fallback and carries on, so an interrupted worker could finish a polluted
unit. The driver alone takes the interrupt and terminates the workers.

ray: each unit is a Ray task with declared resources (CPUs, GPUs) on the cluster at `address`
(default: $RAY_ADDRESS; neither: a local instance of `jobs` CPUs). This package's code travels
with the tasks (a runtime_env `py_modules`), so the workers run the driver's version; the
cluster's nodes need its dependencies installed (requirements.txt). A task that raises or whose
worker dies is retried `retries` times by Ray. Ctrl-C ends the driver's Ray job, which stops
every unfinished task on the cluster (and disconnects this process from it).

Either way a unit that still fails does not stop the others: their results land, and once the
sweep is over `SweepError` names every failed unit with its error.
"""

from __future__ import annotations

from concurrent.futures import as_completed, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
import multiprocessing
import os
from pathlib import Path
import signal
import socket
import sys
import threading
from typing import Any, Callable, Generic, Iterable, Iterator, TypeVar

from greenhouse_ros.errors import ConfigError, GreenhouseError, require
from greenhouse_ros.interrupt import Interruptible

A = TypeVar('A')
R = TypeVar('R')
EXECUTORS = ('local', 'ray')


@dataclass(frozen=True)
class ExecutorConfig:
    """How and where a sweep's units run."""

    kind: str = 'local'
    """'local' (worker processes on this machine) or 'ray' (tasks on a Ray cluster)."""
    jobs: int = 1
    """local: worker processes (1: in this process). ray without an address: the CPUs of the
    local instance it starts (1 or less: all of this machine's)."""
    address: str | None = None
    """ray: the cluster to join ('auto', 'HOST:PORT', 'ray://HOST:PORT'); None: $RAY_ADDRESS,
    and without it a local instance."""
    retries: int = 2
    """ray: how often a unit that raised or whose worker died is run again."""
    cpus_per_task: float = 1.0
    """ray: CPUs each task reserves (the solvers and training run one thread per unit)."""
    gpus_per_task: float = 0.0
    """ray: GPUs each task reserves (training cells use CUDA when given one)."""

    def __post_init__(self) -> None:
        require(self.kind in EXECUTORS, 'executor', self.kind, f'one of {", ".join(EXECUTORS)}')
        require(self.jobs >= 1, 'jobs', self.jobs, '>= 1')
        require(self.retries >= 0, 'retries', self.retries, '>= 0')
        require(self.cpus_per_task > 0, 'cpus_per_task', self.cpus_per_task, '> 0')
        require(self.gpus_per_task >= 0, 'gpus_per_task', self.gpus_per_task, '>= 0')

    def describe(self) -> str:
        if self.kind == 'local':
            return f'{self.jobs} local process(es)' if self.jobs > 1 else 'this process'
        return f'ray ({self.address or os.environ.get("RAY_ADDRESS") or "local instance"})'


@dataclass(frozen=True)
class Unit(Generic[A]):
    """One independent piece of a sweep: how messages name it, and its function's argument."""

    name: str
    args: A


class SweepError(GreenhouseError):
    """Units that failed (after their retries); every other unit's result was delivered."""

    def __init__(self, failures: list[tuple[str, str]], total: int):
        self.failures = failures
        lines = [f'{name}: {error}' for name, error in failures]
        super().__init__(f'{len(failures)} of {total} units failed:\n  ' + '\n  '.join(lines))


def run_units(func: Callable[[A, Any], R], units: Iterable[Unit[A]], config: ExecutorConfig,
              shared: object = None) -> Iterator[tuple[Unit[A], R]]:
    """(unit, func(unit.args, shared)) for every unit, in the order they finish.

    `shared` is data every unit reads (a dataset, weather records): sent once, to each worker
    process by fork or into the cluster's object store, not once per unit. Raises SweepError
    after the last unit if any failed.
    """
    units = list(units)
    names = [unit.name for unit in units]
    if len(set(names)) != len(names):   # a report that names a failed unit must name one
        twice = sorted({name for name in names if names.count(name) > 1})
        raise ConfigError(f'units: names {twice} occur twice; each unit needs its own')
    failures: list[tuple[str, str]] = []
    if not units:
        return
    if config.kind == 'ray':
        runner = _run_ray(func, units, config, shared, failures)
    elif config.jobs <= 1:
        runner = _run_here(func, units, shared, failures)
    else:
        runner = _run_pool(func, units, config.jobs, shared, failures)
    yield from runner
    if failures:
        raise SweepError(failures, len(units))


def _error_text(error: BaseException) -> str:
    text = str(error).strip() or type(error).__name__
    return f'{type(error).__name__}: {text.splitlines()[-1] if text else ""}'


def _run_here(func: Callable[[A, Any], R], units: list[Unit[A]], shared: object,
              failures: list[tuple[str, str]]) -> Iterator[tuple[Unit[A], R]]:
    with Interruptible() as interrupt:
        for unit in units:
            try:
                result = func(unit.args, shared)
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as error:   # reported with the others, after the sweep
                interrupt.check()
                failures.append((unit.name, _error_text(error)))
                continue
            # An interrupt that a solver swallowed (IPOPT answers it with a failed solve, the
            # MPC with a fallback) left a result that may be polluted: it is dropped.
            interrupt.check()
            yield unit, result


_SHARED: object = None
"""What run_units' `shared` was, in a forked worker process."""


def _init_worker(shared: object) -> None:
    global _SHARED
    _SHARED = shared
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The CLI turns SIGTERM into an interrupt (cli/main.py); a worker, which the driver stops
    # with SIGTERM, must simply die of it.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _call_in_worker(func: Callable[[A, Any], R], args: A) -> R:
    return func(args, _SHARED)


def _run_pool(func: Callable[[A, Any], R], units: list[Unit[A]], jobs: int, shared: object,
              failures: list[tuple[str, str]]) -> Iterator[tuple[Unit[A], R]]:
    # fork: the workers inherit `shared` and the loaded modules instead of unpickling them.
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_init_worker, initargs=(shared,),
                               mp_context=multiprocessing.get_context('fork'))
    try:
        futures: dict[Future[R], Unit[A]] = {
            pool.submit(_call_in_worker, func, unit.args): unit for unit in units}
        for future in as_completed(futures):
            unit = futures[future]
            try:
                result = future.result()
            except BrokenProcessPool:
                unfinished = [u.name for f, u in futures.items() if not f.done()
                              or isinstance(f.exception(), BrokenProcessPool)]
                raise SweepError([(name, 'a worker process died (killed for memory?) while '
                                   'this unit was unfinished') for name in unfinished],
                                 len(units)) from None
            except Exception as error:
                failures.append((unit.name, _error_text(error)))
                continue
            yield unit, result
    except BaseException:
        workers = list(getattr(pool, '_processes', {}).values())   # no public way to stop them
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in workers:
            worker.terminate()
        raise
    finally:
        pool.shutdown(wait=True)


def import_ray() -> Any:
    """The ray module, or a ConfigError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError('executor=ray: Ray is not installed; install it with '
                          '`tools/install.sh --ray` (requirements-ray.txt)') from None
    return ray


def connect_ray(config: ExecutorConfig) -> tuple[Any, bool]:
    """(ray, started): joins the cluster of `config`, or starts a local instance (started
    True: the caller shuts it down). Already connected: that connection, not started."""
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    address = config.address or os.environ.get('RAY_ADDRESS') or None
    package = Path(__file__).resolve().parent
    options: dict[str, Any] = {
        'runtime_env': {'py_modules': [str(package)], 'excludes': ['__pycache__']},
        'log_to_driver': False,   # tqdm owns the terminal; a failure's traceback comes back
        'logging_level': 'WARNING',
    }
    if address is None:   # 'local': a new instance, even where another runs on this machine
        options.update(include_dashboard=False,
                       num_cpus=config.jobs if config.jobs > 1 else os.cpu_count())
    if address is not None:
        _probe(address)
    in_main = threading.current_thread() is threading.main_thread()
    sigterm = signal.getsignal(signal.SIGTERM) if in_main else None
    try:
        ray.init(address=address or 'local', **options)
    except ConnectionError as error:
        raise ConfigError(f'address={address!r}: no Ray cluster there ({error})') from None
    finally:
        # ray.init replaces the SIGTERM handler with its own exit, which would skip cancelling
        # the tasks; SIGTERM stays what the CLI made it (an interrupt: cancel, exit 143).
        if in_main and sigterm is not None:
            signal.signal(signal.SIGTERM, sigterm)
    resources = ray.cluster_resources()
    print(f'ray: {address or "local instance"}, {resources.get("CPU", 0):g} CPUs, '
          f'{resources.get("GPU", 0):g} GPUs', file=sys.stderr)
    return ray, address is None


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """Refuse an address where nothing listens: ray.init retries a dead one for minutes."""
    host, sep, port = address.removeprefix('ray://').rpartition(':')
    if not sep or not port.isdigit():   # 'auto' and the like: Ray's own lookup
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise ConfigError(f'address={address!r}: no Ray cluster answers there ({error}); start '
                          'one with `ray start --head` or leave --address out for a local '
                          'instance') from None


@contextmanager
def session(config: ExecutorConfig) -> Iterator[None]:
    """One Ray connection for several sweeps of one command (a local instance started once, not
    per sweep); nothing for the local executor."""
    if config.kind != 'ray':
        yield
        return
    ray, started = connect_ray(config)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _run_ray(func: Callable[[A, Any], R], units: list[Unit[A]], config: ExecutorConfig,
             shared: object, failures: list[tuple[str, str]]) -> Iterator[tuple[Unit[A], R]]:
    ray, started = connect_ray(config)
    pending: dict[Any, Unit[A]] = {}
    try:
        task = ray.remote(_call_task)
        shared_ref = ray.put(shared)
        for unit in units:
            ref = task.options(num_cpus=config.cpus_per_task, num_gpus=config.gpus_per_task,
                               max_retries=config.retries, retry_exceptions=True,
                               name=unit.name).remote(func, unit.args, shared_ref)
            pending[ref] = unit
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            unit = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayError as error:
                failures.append((unit.name, _ray_error_text(error)))
                continue
            yield unit, result
    except BaseException:
        # Ctrl-C, or the caller stopped: nothing may run on for us. Ending the driver's Ray job
        # stops all its tasks on the cluster; ray.cancel(force=True) would too, but a task that
        # finishes as it is cancelled trips a fatal check in Ray 2.61's task manager, and the
        # driver dies with status 1 (seen in 3 of 15 stops).
        ray.shutdown()
        raise
    finally:
        if started:
            ray.shutdown()


def _call_task(func: Callable[[A, Any], R], args: A, shared: object) -> R:
    return func(args, shared)


def _ray_error_text(error: BaseException) -> str:
    cause = getattr(error, 'cause', None)   # RayTaskError carries the unit's own exception
    if isinstance(cause, BaseException):
        return _error_text(cause)
    return _error_text(error)

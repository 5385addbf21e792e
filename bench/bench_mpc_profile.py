"""Where one MPC step's time goes, per controller: the solver's function evaluations (network
and Jacobian, Hessian), the QP, the line search, the solver's own work, and the Python around.

Usage: python bench/bench_mpc_profile.py [--controllers gru24 lstm24 mpc24]
       [--scenario season-40] [--start 2014-03-04] [--days 0.5] [--backend casadi]
       [--rti-method sqpmethod direct] [--qp-solver piqp highs]
`--rti-method` and `--qp-solver` profile each neural controller once per real-time-iteration
method (MPCConfig.rti_method) and QP solver (MPCConfig.qp_solver); the van Henten MPC solves
with IPOPT either way.
Runs each controller's closed loop (`simulate`'s, in-process) over the same stretch, one after
the other, and prints per component the median and p95 over the steps [ms] and its share of
the median step. Components come from CasADi's own solver statistics (wall time per function,
summed over a step's solver calls); sqpmethod's line search contains its `nlp_fg` evaluations,
so `nlp_fg` is listed inside it, not added. "solver, own work" is the solver call minus its
functions (IPOPT's linear algebra in MUMPS, sqpmethod's bookkeeping); "set-up" builds the
parameters, bounds and warm start; "Python around" is the rest of act() (history, checks,
projection) and of the fallback chain. The first step (a cold start of up to ten iterations)
is left out of the statistics and shown apart. Fallbacks are counted: a profile of steps that
did not solve would time the wrong thing.
"""

import argparse
from collections import defaultdict
from dataclasses import replace
import re
import time
from typing import Any, Callable

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import EconomicMPC
from greenhouse_ros.control.economic_mpc import RTI_METHODS
from greenhouse_ros.control.prediction import NETWORK_BACKENDS
from greenhouse_ros.scenarios import load_scenario, ScenarioConfig
from greenhouse_ros.scores import score
from greenhouse_ros.wiring import make_controller, NEURAL, NEURAL_MPC, neural_mpc_config

LAST = ('solver, own work', 'set-up', 'Python around', 'step')
NESTED = {'nlp_fg': 'linesearch'}
"""Functions whose time a reported component already contains (sqpmethod's line search)."""


class Profiler:
    """Wraps one EconomicMPC's act(), argument set-up and solver calls, one record per step."""

    def __init__(self, controller: Any, mpc: EconomicMPC):
        self.steps: list[dict[str, float]] = []
        self.line_search_unmet = 0   # the direct RTI's own count (sqpmethod reports none)
        self._current: dict[str, float] = defaultdict(float)
        act, arguments, solver = controller.act, mpc.ocp.arguments, mpc.solver.function

        def timed_act(*args: Any, **kwargs: Any) -> Any:
            self._current = defaultdict(float)
            t0 = time.perf_counter()
            result = act(*args, **kwargs)
            self._current['step'] = time.perf_counter() - t0
            self._current['fallback'] = float(not result[1].ok)
            self.steps.append(dict(self._current))
            return result

        def timed_arguments(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            result = arguments(*args, **kwargs)
            self._current['set-up'] += time.perf_counter() - t0
            return result

        def timed_solver(**kwargs: Any) -> Any:
            t0 = time.perf_counter()
            result = solver(**kwargs)
            self._current['solver call'] += time.perf_counter() - t0
            self.line_search_unmet += int(solver.stats().get('line_search_unmet', 0))
            for key, value in solver.stats().items():
                match = re.fullmatch(r't_wall_(.+)', key)
                if match and isinstance(value, float) and value > 0:
                    self._current[match.group(1)] += value
            return result

        # Instance attributes shadow the methods: this profiler's timers, nothing else changes.
        controller.act = timed_act
        setattr(mpc.ocp, 'arguments', timed_arguments)
        mpc.solver.function = _SolverProxy(solver, timed_solver)


class _SolverProxy:
    """Calls go through the timer; stats() and everything else reach the real solver."""

    def __init__(self, solver: Any, call: Callable[..., Any]):
        self._solver, self._call = solver, call

    def __call__(self, **kwargs: Any) -> Any:
        return self._call(**kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._solver, name)


def components(step: dict[str, float]) -> dict[str, float]:
    """One step's exclusive components [s]: nested functions folded into their parent."""
    functions = {k: v for k, v in step.items()
                 if k not in ('step', 'fallback', 'set-up', 'solver call')}
    own = step.get('solver call', 0.0) - sum(v for k, v in functions.items()
                                             if NESTED.get(k) not in functions)
    out = {name if NESTED.get(name) not in functions else f'{name} (in {NESTED[name]})': v
           for name, v in functions.items()}
    out.update({'solver, own work': own, 'set-up': step.get('set-up', 0.0),
                'Python around': step['step'] - step.get('solver call', 0.0)
                - step.get('set-up', 0.0), 'step': step['step']})
    return out


def split_name(name: str) -> tuple[str, int]:
    match = re.fullmatch(r'([a-z_]+?)(\d+)', name)
    if not match:
        raise SystemExit(f'--controllers: {name!r} is not FAMILY+HORIZON, e.g. gru24 or mpc24')
    return match.group(1), int(match.group(2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controllers', nargs='+', default=['gru24', 'lstm24', 'mpc24'])
    parser.add_argument('--scenario', default='season-40')
    parser.add_argument('--start', help="override the scenario's start (YYYY-MM-DD)")
    parser.add_argument('--days', type=float, default=0.5)
    parser.add_argument('--backend', choices=NETWORK_BACKENDS, default='casadi')
    parser.add_argument('--rti-method', nargs='+', choices=RTI_METHODS,
                        default=[NEURAL_MPC.rti_method])
    parser.add_argument('--qp-solver', nargs='+', default=[NEURAL_MPC.qp_solver])
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    overrides: dict[str, Any] = {'days': args.days}
    if args.start:
        overrides['start'] = args.start
    weather = ScenarioConfig(**{**vars(scenario), **overrides}).make_weather()
    print(f'{args.scenario}: {weather.start:%Y-%m-%d} +{len(weather) / 96:g} d '
          f'({len(weather)} steps), {args.backend} back-end; times in ms\n')
    runs = [(name, method, qp) for name in args.controllers
            for method, qp in ([(m, q) for m in args.rti_method for q in args.qp_solver]
                               if split_name(name)[0] in NEURAL else [('', '')])]
    for name, method, qp in runs:
        family, horizon = split_name(name)
        config = (replace(neural_mpc_config(family), rti_method=method, qp_solver=qp)
                  if method else None)
        controller = make_controller(family, horizon=horizon, backend=args.backend,
                                     mpc_config=config, weather=weather)
        mpc = getattr(controller, 'primary', controller)
        if not isinstance(mpc, EconomicMPC):
            raise SystemExit(f'{name}: not an economic MPC, nothing to profile')
        profiler = Profiler(controller, mpc)
        trajectory = run_closed_loop(controller, weather, forecast_steps=horizon)
        first, rest = profiler.steps[0], profiler.steps[1:]
        rows = [components(step) for step in rest]
        medians = {k: float(np.median([r.get(k, 0.0) for r in rows]))
                   for k in {k for r in rows for k in r}}
        keys = sorted(medians, key=lambda k: (k in LAST, LAST.index(k) if k in LAST else 0,
                                              -medians[k]))
        median_step = float(np.median([r['step'] for r in rows]))
        fallbacks = sum(step['fallback'] for step in profiler.steps)
        label = f'{name}, {method}, {qp}' if method else name
        print(f'### {label}: {len(rest)} steps after the first (that one: '
              f'{1e3 * first["step"]:.0f} ms), fallbacks {fallbacks:.0f}, line searches '
              f'without sufficient decrease {profiler.line_search_unmet}, EPI '
              f'{score(trajectory).epi_hfl_m2:.3f}\n')
        print('| component | median | p95 | share of the median step [%] |')
        print('|---|---:|---:|---:|')
        for key in keys:
            values = np.array([r.get(key, 0.0) for r in rows]) * 1e3
            median = float(np.median(values))
            label = f'**{key}**' if key == 'step' else key
            share = f'{100 * median / (1e3 * median_step):.0f}'
            print(f'| {label} | {median:.2f} | {np.percentile(values, 95):.2f} | '
                  + (f'({share}) |' if '(in ' in key else f'{share} |'))
        print()


if __name__ == '__main__':
    main()

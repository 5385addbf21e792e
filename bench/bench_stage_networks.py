"""The MPC's N stage networks, batched against mapped, side by side in one run.

Usage: python bench/bench_stage_networks.py [--arch gru lstm] [--horizon 24] [--repeat 30]
       [--l4casadi] [--jit-optimize]
Evaluates the shipped network on N random windows inside its training range, as the MPC's
constraint Jacobian does (outputs and their Jacobian by the windows), for each way of
composing the N stages: the one-window network mapped over the stages on one or two threads
(as before 2026-12-18), the batched graph in one batch, and the batched graph in two batches
on two threads (`NeuralPrediction.batched_network(N, 2)`, the default); with --l4casadi also
L4CasADi's one-window external mapped and its batched build. The variants run in turn,
`repeat` times (this machine's speed drifts within minutes), and the table gives each one's
first call, median forward and forward-plus-Jacobian time, its ratio to the default and its
largest difference from the mapped casadi network (values and Jacobian, relative to the
largest entry). --jit-optimize turns TorchScript's graph optimiser back on for this thread
after the l4casadi builds are loaded (they turn it off; `learning/l4casadi_network.py`).
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from greenhouse_ros.learning.casadi_network import network_function
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.learning.neural_prediction import NeuralPrediction

DEFAULT = 'casadi, batched, 2 batches on 2 threads (default)'


def variants(arch: str, horizon: int, with_l4casadi: bool) -> dict[str, ca.Function]:
    """Each composition of the N stages: windows (11, L N) -> outputs (4, N)."""
    predictor = load_default(arch)
    one = network_function(predictor)
    found = {
        'casadi, mapped, 1 thread': one.map(horizon),
        'casadi, mapped, 2 threads': one.map(horizon, 'thread', 2),
        'casadi, batched, 1 batch': network_function(predictor, batch=horizon),
        DEFAULT: NeuralPrediction(predictor).batched_network(horizon, 2),
    }
    if with_l4casadi:
        l4 = NeuralPrediction(predictor, backend='l4casadi')
        found['l4casadi, one-window external mapped'] = l4.network.map(horizon)
        found['l4casadi, batched build'] = l4.batched_network(horizon)
    return {label: f for label, f in found.items() if f is not None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--arch', nargs='+', choices=('gru', 'lstm'), default=['gru', 'lstm'])
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--repeat', type=int, default=30)
    parser.add_argument('--l4casadi', action='store_true', help='also the l4casadi back-end')
    parser.add_argument('--jit-optimize', action='store_true',
                        help="TorchScript's graph optimiser on for the l4casadi variants")
    args = parser.parse_args()
    for arch in args.arch:
        functions = variants(arch, args.horizon, args.l4casadi)
        if args.jit_optimize:
            import torch
            torch._C._set_graph_executor_optimize(True)
        prediction = NeuralPrediction(load_default(arch))
        low, high = prediction.feature_low, prediction.feature_high
        windows = low[:, None] + (high - low)[:, None] * np.random.default_rng(0).uniform(
            0.1, 0.9, (11, prediction.window * args.horizon))
        w = ca.MX.sym('w', *windows.shape)
        jacobians = {label: ca.Function('J', [w], [f(w), ca.jacobian(ca.vec(f(w)), ca.vec(w))])
                     for label, f in functions.items()}
        first: dict[str, list[float]] = {label: [] for label in functions}
        forward: dict[str, list[float]] = {label: [] for label in functions}
        both: dict[str, list[float]] = {label: [] for label in functions}
        results = {}
        for label in functions:   # the first call apart: a TorchScript graph's profiling
            t0 = time.perf_counter()
            results[label] = [np.array(r) for r in jacobians[label](windows)]
            first[label].append(time.perf_counter() - t0)
        for _ in range(args.repeat):
            for label, f in functions.items():
                t0 = time.perf_counter()
                f(windows)
                forward[label].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                jacobians[label](windows)
                both[label].append(time.perf_counter() - t0)
        y_ref, j_ref = results['casadi, mapped, 1 thread']
        reference = float(np.median(both[DEFAULT]))
        print(f'\n{arch.upper()}, {args.horizon} stages, {args.repeat} calls of each in turn'
              f'{" (TorchScript optimiser on)" if args.jit_optimize else ""}; times in ms\n')
        print('| variant | first call | forward | forward + Jacobian | ratio | '
              'max difference (values, Jacobian) |')
        print('|---|---:|---:|---:|---:|---|')
        for label in functions:
            y, j = results[label]
            dy = np.abs(y - y_ref).max() / np.abs(y_ref).max()
            dj = np.abs(j - j_ref).max() / np.abs(j_ref).max()
            median = float(np.median(both[label]))
            print(f'| {label} | {1000 * first[label][0]:.1f} | '
                  f'{1000 * np.median(forward[label]):.2f} | {1000 * median:.2f} | '
                  f'{median / reference:.2f} | {dy:.1e}, {dj:.1e} |')


if __name__ == '__main__':
    main()

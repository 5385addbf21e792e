"""How the networks answer a change of input, against the van Henten model they stand in for.

Usage: python bench/bench_model_response.py [--weather FILE --start 2014-01-10] [--days 7]
       [--steps 12] [--samples 200] [--checkpoint PATH ...]
Runs the van Henten MPC over the weather (default: the embedded synthetic one), then from
`--samples` of its states by day and by night holds each input `--steps` steps above the MPC's
own inputs and prints the change that makes in dry weight, CO2, temperature and humidity after
those steps: van Henten (the truth) beside each network rolled out autoregressively. The
economic MPC sums dry weight over its horizon, so a network's error in the dry-weight column is
what it pays or saves for, e.g. heating at night for growth that van Henten does not give.
"""

import argparse
from datetime import datetime

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.plant.integrate import rk4
from greenhouse_ros.plant.plant import ACTUATOR_MAX as U_MAX
from greenhouse_ros.plant.van_henten import output
from greenhouse_ros.weather.weather import NIGHT_RADIATION
from greenhouse_ros.wiring import make_controller, make_weather

CHANGES = {'CO2 +0.1 mg m-2 s-1': np.array([0.1, 0.0, 0.0]),
           'ventilation +1 mm s-1': np.array([0.0, 1.0, 0.0]),
           'heating +10 W m-2': np.array([0.0, 0.0, 10.0])}


def van_henten_after(x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """y after len(u) steps of the plant model from state x."""
    for u_k, d_k in zip(u, d):
        x = np.asarray(rk4(x, u_k, d_k)).ravel()
    return np.asarray(output(x)).ravel()


def network_after(predictor: Predictor, features: np.ndarray, starts: np.ndarray,
                  change: np.ndarray, steps: int) -> np.ndarray:
    """y after `steps` autoregressive predictions from each start, inputs raised by change."""
    length = predictor.architecture.window
    window = np.stack([features[k - length + 1:k + 1] for k in starts]).copy()
    window[:, -1, :3] = np.clip(window[:, -1, :3] + change, 0, U_MAX)
    for j in range(steps):
        y_next = predictor.predict(window)
        if j == steps - 1:
            return y_next
        column = features[starts + j + 1].copy()
        column[:, 3:7] = y_next
        column[:, :3] = np.clip(column[:, :3] + change, 0, U_MAX)
        window = np.concatenate([window[:, 1:], column[:, None]], axis=1)
    raise ValueError(f'steps={steps}: expected >= 1')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--weather', default='synthetic')
    parser.add_argument('--start', type=lambda s: datetime.strptime(s, '%Y-%m-%d'),
                        default=None)
    parser.add_argument('--days', type=float, default=7.0)
    parser.add_argument('--steps', type=int, default=12)
    parser.add_argument('--samples', type=int, default=200)
    parser.add_argument('--checkpoint', nargs='*', default=[],
                        help='checkpoints to compare (default: the shipped GRU and LSTM)')
    args = parser.parse_args()
    weather = make_weather(args.weather, start=args.start, days=args.days)
    trajectory = run_closed_loop(make_controller('mpc'), weather)
    u = trajectory.u.copy()
    u[-1] = u[-2]
    features = np.hstack([u, trajectory.y, trajectory.d])
    models = {name: load_default(name) for name in ('gru', 'lstm')} if not args.checkpoint \
        else {path: load_checkpoint(path) for path in args.checkpoint}
    first = max(p.architecture.window for p in models.values())
    candidates = np.arange(first, len(trajectory) - args.steps - 1)
    rng = np.random.default_rng(0)
    print(f'{args.weather} {weather.start:%Y-%m-%d} +{args.days:g} d; change of y after '
          f'{args.steps} steps held, mean over {args.samples} van Henten MPC states')
    print(f'{"":8s}{"input raised":24s}{"model":12s}{"dw g m-2":>10s}{"CO2 ppm":>9s}'
          f'{"temp °C":>9s}{"RH %":>8s}')
    for period, night in (('day', False), ('night', True)):
        pool = candidates[(trajectory.d[candidates, 0] < NIGHT_RADIATION) == night]
        starts = rng.choice(pool, min(args.samples, len(pool)), replace=False)
        held = [slice(k, k + args.steps) for k in starts]
        base_vh = np.stack([van_henten_after(trajectory.x[k], u[s], trajectory.d[s])
                            for k, s in zip(starts, held)])
        base_net = {name: network_after(p, features, starts, np.zeros(3), args.steps)
                    for name, p in models.items()}
        for label, change in CHANGES.items():
            raised = np.stack([van_henten_after(trajectory.x[k],
                                                np.clip(u[s] + change, 0, U_MAX),
                                                trajectory.d[s])
                               for k, s in zip(starts, held)])
            rows = {'van Henten': (raised - base_vh).mean(axis=0)}
            for name, p in models.items():
                rows[name] = (network_after(p, features, starts, change, args.steps)
                              - base_net[name]).mean(axis=0)
            for name, r in rows.items():
                print(f'{period:8s}{label:24s}{name[-12:]:12s}{r[0]:10.3f}{r[1]:9.1f}'
                      f'{r[2]:9.2f}{r[3]:8.2f}')


if __name__ == '__main__':
    main()

"""A network's 24-step errors on held-out step-response pairs, by the policy of their episode.

Usage: python bench/bench_errors_by_policy.py --data DIR [DIR ...] [--checkpoint PATH ...]
       [--horizon 24] [--fold 9]
For each dataset and checkpoint (default: the shipped GRU), the test fold's pairs (as `train`
holds them out) are split by the policy of the episode they branch from ('mpc', 'excitation',
'gru', ...), and one markdown row per policy gives the error of the roll-out's level after
--horizon steps and of the response to the step (branch - base), per output, beside the RMS of
that response. A network errs most where its data is thinnest; for a neural MPC that is where
its own closed loop goes (README, Neural MPC, on-policy data).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor
from greenhouse_ros.learning.dataset import load_dataset, load_step_responses
from greenhouse_ros.learning.default_models import DEFAULTS, load_default
from greenhouse_ros.learning.rollout_training import pair_split, PairIndex, rollout_rmse_pairs

OUTPUTS = ('dw [g m-2]', 'CO2 [ppm]', 'T [°C]', 'RH [%]')


def episode_policies(folder: Path) -> list[str]:
    """The policy of every episode on disk, in `load_dataset`'s order."""
    manifest = json.loads((folder / 'manifest.json').read_text())
    return [s.get('policy', 'mpc') for s in manifest['scenarios']
            if (folder / 'episodes' / f"{s['episode_id']}.npz").exists()]


def rows(folder: Path, name: str, predictor: Predictor, horizon: int, fold: int) -> list[str]:
    episodes, steps = load_dataset(folder), load_step_responses(folder)
    policies = episode_policies(folder)
    _, test = pair_split(episodes, steps, predictor.architecture.window, horizon, fold)
    lines = []
    for policy in sorted(set(policies)):
        keep = np.array([policies[e] == policy for e in test.rows[:, 0]], dtype=bool)
        if not keep.any():
            continue
        r = rollout_rmse_pairs(predictor, episodes, steps, PairIndex(test.rows[keep]), horizon)
        cells = [f'{v:.3g}' for v in r['rollout'] + r['response'] + r['response_true_rms']]
        lines.append(f'| {folder.name} | {name} | {policy} | {int(keep.sum())} | '
                     + ' | '.join(cells) + ' |')
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, nargs='+', required=True)
    parser.add_argument('--checkpoint', nargs='+', default=[],
                        help='checkpoints without suffix (default: the shipped GRU)')
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--fold', type=int, default=9)
    args = parser.parse_args()
    models = ([(Path(c).name, load_checkpoint(c)) for c in args.checkpoint]
              or [(DEFAULTS['gru'], load_default('gru'))])
    print('| data | model | policy | pairs | '
          + ' | '.join(f'level {o}' for o in OUTPUTS) + ' | '
          + ' | '.join(f'response {o}' for o in OUTPUTS) + ' | '
          + ' | '.join(f'response RMS {o}' for o in OUTPUTS) + ' |')
    print('|---|---|---|---:|' + '---:|' * 12)
    for folder in args.data:
        for name, predictor in models:
            for line in rows(folder, name, predictor, args.horizon, args.fold):
                print(line, flush=True)


if __name__ == '__main__':
    main()

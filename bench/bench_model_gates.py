"""Would a checkpoint pass as the default? The gates of `learning.acceptance`, side by side.

Usage: python bench/bench_model_gates.py [--checkpoint PATH ...] [--no-response]
For each checkpoint (default: the shipped GRU and LSTM), one step ahead on two records no
shipped model saw (two days of the van Henten MPC on the embedded synthetic weather from its
planting, and two days under an outdoor CO2 that varies as measured): each output's RMSE over
persistence's against the limit that `test/learning/test_default_models.py` holds the default
to; then the input-response gates (signs of the climate's answers, dry weight's answers to
heating at night and to CO2 by day, all signs; about 30 s per model). A failed gate is marked
✗; a gate marked "(reported)" holds nothing. Exit status 1 when any model fails a gate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from greenhouse_ros.learning.acceptance import (all_passed, gates_markdown, one_step_gates,
                                                response_gates)
from greenhouse_ros.learning.checkpoints import load_checkpoint
from greenhouse_ros.learning.default_models import DEFAULTS, load_default


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', nargs='+', default=[],
                        help='checkpoints without suffix (default: the shipped GRU and LSTM)')
    parser.add_argument('--no-response', action='store_true',
                        help='the one-step gates alone')
    args = parser.parse_args()
    models = ([(Path(c).name, load_checkpoint(c)) for c in args.checkpoint]
              or [(DEFAULTS[a], load_default(a)) for a in ('gru', 'lstm')])
    gates = {}
    for name, predictor in models:
        gates[name] = one_step_gates(predictor)
        if not args.no_response:
            gates[name] += response_gates(predictor, predictor.architecture.arch)
    print(gates_markdown(gates))
    return 0 if all(all_passed(row) for row in gates.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())

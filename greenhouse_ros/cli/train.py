"""`greenhouse-ros train`: fit one predictor on a dataset and score it on held-out data."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from greenhouse_ros.learning.checkpoints import save_checkpoint
from greenhouse_ros.learning.dataset import load_dataset, TARGETS
from greenhouse_ros.learning.networks import Architecture
from greenhouse_ros.learning.train import evaluate, fold_split, rollout_rmse, train, TrainConfig

UNITS = ('g m-2', 'ppm', '°C', '%')


def add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """Optimisation flags shared by train and crossval; unset ones come from the preset."""
    parser.add_argument('--preset', choices=('ours', 'paper'), default='ours',
                        help='paper: Adam 3e-5, StepLR, 15 epochs; ours: Adam 2e-3, StepLR, '
                             'early stopping on a 10 %% validation split, at most 30 epochs')
    parser.add_argument('--epochs', type=int, default=None)
    parser.add_argument('--lr', type=float, default=None, help='Adam learning rate')
    parser.add_argument('--max-train-windows', type=int, default=0,
                        help='use at most this many training windows, evenly spread (0: all)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--device', default='auto', help="'auto' (CUDA when present), 'cpu'")
    parser.add_argument('--residual', action=argparse.BooleanOptionalAction, default=True,
                        help='predict the change of y (ours, default) or y itself (as the '
                             'paper, --no-residual); the same parameters either way')
    parser.add_argument('--standardize-change', action=argparse.BooleanOptionalAction,
                        default=False,
                        help="residual only: scale each output's change by its standard "
                             'deviation and weigh the loss alike, so that slow dry weight '
                             'counts as much as temperature (the shipped models use it)')
    parser.add_argument('--output-weights', type=float, nargs=4, default=(1.0, 1.0, 1.0, 1.0),
                        metavar=('DW', 'CO2', 'TEMP', 'RH'),
                        help="factor on each output's squared error (default 1 1 1 1)")


def training_config(args: argparse.Namespace, **fixed: object) -> TrainConfig:
    overrides = {k: v for k, v in (('epochs', args.epochs), ('lr', args.lr)) if v is not None}
    preset = TrainConfig.paper if args.preset == 'paper' else TrainConfig.ours
    return preset(**overrides, max_train_windows=args.max_train_windows, seed=args.seed,
                  device=args.device, standardize_change=args.standardize_change,
                  output_weights=tuple(args.output_weights), **fixed)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--data', type=Path, required=True, help='dataset folder')
    parser.add_argument('--arch', choices=('gru', 'lstm'), default='gru')
    parser.add_argument('--window', type=int, default=18, help='input window [steps]')
    parser.add_argument('--batch', type=int, default=8)
    parser.add_argument('--fold', type=int, default=9,
                        help='held-out fold of 10 contiguous folds (default: the last 10 %%)')
    parser.add_argument('--out', type=Path, required=True,
                        help='checkpoint path (writes OUT.pt and OUT.json)')
    add_training_arguments(parser)


def main(args: argparse.Namespace) -> int:
    episodes = load_dataset(args.data)
    split = fold_split(episodes, args.window, args.fold)
    config = training_config(args, batch=args.batch)
    architecture = Architecture(arch=args.arch, window=args.window, residual=args.residual)
    from tqdm import tqdm
    batches = -(-min(len(split.train), config.max_train_windows or len(split.train))
                // config.batch)
    with tqdm(total=config.epochs * batches, unit='batch', file=sys.stderr,
              mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
        def progress(epoch: int, done: int, loss: float) -> None:
            bar.set_postfix(epoch=epoch + 1, loss=f'{loss:.5f}', refresh=False)
            bar.update(epoch * batches + (done if done >= 0 else batches) - bar.n)
        predictor, history = train(episodes, split.train, architecture, config,
                                   progress=progress)
    result = evaluate(predictor, episodes, split.test)
    multi = rollout_rmse(predictor, episodes, split.test[::max(1, len(split.test) // 2000)])
    predictor.info.update({
        'data': str(args.data), 'fold': args.fold, 'train_windows': len(split.train),
        'config': {k: v for k, v in vars(config).items()},
        'history': {'train_loss': history.train_loss, 'validation_loss':
                    history.validation_loss, 'best_epoch': history.best_epoch,
                    'seconds': history.seconds},
        'test': result.as_dict(), 'rollout_24_rmse_physical': multi.tolist()})
    save_checkpoint(predictor, args.out)
    print(f'{args.arch.upper()} WS {args.window} BS {args.batch}: fold {args.fold} held out, '
          f'{len(history.train_loss)} epochs in {history.seconds:.0f} s\n')
    print('| | RMSE (scaled) | ' + ' | '.join(f'{t} [{u}]' for t, u in zip(TARGETS, UNITS))
          + ' |\n|---|---:|' + '---:|' * 4)
    print(f'| network, 1 step | {result.rmse_scaled:.5f} | '
          + ' | '.join(f'{v:.4g}' for v in result.rmse_physical) + ' |')
    print(f'| persistence, 1 step | {result.persistence_rmse_scaled:.5f} | '
          + ' | '.join(f'{v:.4g}' for v in result.persistence_rmse_physical) + ' |')
    print('| network, 24 steps autoregressive | – | '
          + ' | '.join(f'{v:.4g}' for v in multi) + ' |')
    print(f'\nwrote {args.out.with_suffix(".pt")} and {args.out.with_suffix(".json")}',
          file=sys.stderr)
    return 0

"""`greenhouse-ros train`: fit one predictor on a dataset and score it on held-out data."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import (BACK_OFF, load_checkpoint, Predictor,
                                                 save_checkpoint)
from greenhouse_ros.learning.dataset import (Episode, load_dataset, load_step_responses,
                                             StepResponses, TARGETS)
from greenhouse_ros.learning.jacobian_training import JacobianConfig, train_jacobian
from greenhouse_ros.learning.networks import Architecture
from greenhouse_ros.learning.rollout_training import (jacobian_fidelity, jacobian_markdown,
                                                      pair_split, rollout_rmse_pairs,
                                                      RolloutConfig, train_rollout)
from greenhouse_ros.learning.train import (evaluate, evaluate_growth_by_stage, fold_split,
                                           growth_by_stage_markdown, rollout_rmse, train,
                                           TrainConfig, with_relative_dry_weight,
                                           with_vapour_head, with_vapour_input)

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
    parser.add_argument('--dry-weight-relative', action='store_true',
                        help="residual only: dry weight's change proportional to the crop "
                             '(the network learns the relative growth rate); with --init, '
                             "the checkpoint's network is given that head, its weights kept")
    parser.add_argument('--dry-weight-saturation', type=float, default=None, metavar='G_M2',
                        help='with --dry-weight-relative and --init: the crop factor saturates '
                             'at this dry weight [g m-2] as a canopy closes (default: linear)')
    parser.add_argument('--vapour-head', action='store_true',
                        help="residual only: RH's change predicted as the air's vapour "
                             "density's, RH from it and the predicted temperature by van "
                             "Henten's output map; with --init, the checkpoint's network is "
                             'given that head, its weights kept')
    parser.add_argument('--vapour-input', action='store_true',
                        help="the indoor air's water vapour density less the outdoor air's "
                             'as one more input of every window row, computed inside the '
                             "network (the NLP's window is unchanged); with --init, the "
                             "checkpoint's network is given it, its weights kept and the new "
                             "input's zero")


def training_config(args: argparse.Namespace, **fixed: object) -> TrainConfig:
    overrides = {k: v for k, v in (('epochs', args.epochs), ('lr', args.lr)) if v is not None}
    preset = TrainConfig.paper if args.preset == 'paper' else TrainConfig.ours
    return preset(**overrides, max_train_windows=args.max_train_windows, seed=args.seed,
                  device=args.device, standardize_change=args.standardize_change,
                  output_weights=tuple(args.output_weights),
                  dry_weight_relative=args.dry_weight_relative,
                  vapour_head=args.vapour_head, vapour_input=args.vapour_input, **fixed)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--data', type=Path, nargs='+', required=True,
                        help='dataset folders (their episodes are taken in the order given)')
    parser.add_argument('--arch', choices=('gru', 'lstm'), default=None,
                        help="default gru (or --init's)")
    parser.add_argument('--window', type=int, default=None,
                        help="input window [steps] (default 18, or --init's)")
    parser.add_argument('--batch', type=int, default=8)
    parser.add_argument('--fold', type=int, default=9,
                        help='held-out fold of 10 contiguous folds (default: the last 10 %%)')
    parser.add_argument('--out', type=Path, required=True,
                        help='checkpoint path (writes OUT.pt and OUT.json)')
    parser.add_argument('--init', type=Path, default=None,
                        help='start from this checkpoint (its scalers and architecture) and '
                             'skip the one-step phase')
    add_training_arguments(parser)
    jacobian = parser.add_argument_group(
        'Jacobian phase', 'after the one-step phase (or from --init), before the roll-out: one '
        "step ahead with the plant's exact one-step derivative as a label (what the neural "
        "MPC's QP sees of the network)")
    jacobian.add_argument('--jacobian-steps', type=int, default=0,
                          help='optimiser steps (0: no Jacobian phase)')
    jacobian.add_argument('--jacobian-lr', type=float, default=JacobianConfig.lr,
                          help='first learning rate, annealed to 0 along a cosine')
    jacobian.add_argument('--jacobian-batch', type=int, default=JacobianConfig.batch)
    jacobian.add_argument('--jacobian-phase-weight', type=float, default=JacobianConfig.weight,
                          help='weight of the Jacobian term beside the one-step error')
    jacobian.add_argument('--jacobian-rarer-sign-weight', type=float,
                          default=JacobianConfig.rarer_sign_weight, metavar='W',
                          help="factor on each derivative entry's Jacobian error at the windows "
                               "where the plant's derivative has its rarer sign (default 1)")
    jacobian.add_argument('--jacobian-windows', type=int, default=JacobianConfig.windows,
                          help='training windows drawn for the phase')
    jacobian.add_argument('--jacobian-output-weights', type=float, nargs=4,
                          default=JacobianConfig.output_weights,
                          metavar=('DW', 'CO2', 'TEMP', 'RH'),
                          help="weights of each output's one-step error in the phase")
    jacobian.add_argument('--jacobian-young-crop-weight', type=float,
                          default=JacobianConfig.young_crop_weight,
                          help='factor on the one-step error of windows that end with a young '
                               'crop (dry weight below --young-crop-below)')
    rollout = parser.add_argument_group(
        'roll-out phase', 'after the one-step phase (or from --init): the loss along the '
        "MPC's own autoregressive roll-out, on the datasets' step responses")
    rollout.add_argument('--rollout-horizons', type=int, nargs='*', default=[], metavar='H',
                         help='roll-out length of each epoch, e.g. 4 8 16 24 24 (none: no '
                              'roll-out phase)')
    rollout.add_argument('--rollout-lr', type=float, default=RolloutConfig.lr)
    rollout.add_argument('--rollout-lr-gamma', type=float, default=RolloutConfig.lr_gamma,
                         help='factor on the learning rate after each roll-out epoch')
    rollout.add_argument('--rollout-batch', type=int, default=RolloutConfig.batch,
                         help='pairs per optimiser step')
    rollout.add_argument('--pairs-per-epoch', type=int, default=RolloutConfig.pairs_per_epoch)
    rollout.add_argument('--response-weight', type=float, default=RolloutConfig.response_weight,
                         help='weight of the response term (branch - base) beside the '
                              'roll-out terms')
    rollout.add_argument('--dw-sum-weight', type=float, default=RolloutConfig.dw_sum_weight,
                         help='weight of the error of the dry-weight response summed over the '
                              "horizon (what the economic MPC's objective adds up)")
    rollout.add_argument('--jacobian-weight', type=float, default=RolloutConfig.jacobian_weight,
                         help="weight of the error of the network's one-step Jacobian by every "
                              "u and y of the window against the plant's exact one (zero on "
                              'the older rows); 0: off')
    rollout.add_argument('--level-tolerance', type=float, nargs=4,
                         default=RolloutConfig.level_tolerance,
                         metavar=('DW', 'CO2', 'TEMP', 'RH'),
                         help='roll-out error of each output that counts as 1 [g m-2, ppm, '
                              '°C, %%] (default 0.5 20 0.25 0.5)')
    rollout.add_argument('--rollout-output-weights', type=float, nargs=4,
                         default=RolloutConfig.output_weights,
                         metavar=('DW', 'CO2', 'TEMP', 'RH'))
    rollout.add_argument('--rollout-input-weights', type=float, nargs=3,
                         default=RolloutConfig.input_weights, metavar=('CO2', 'VENT', 'HEAT'),
                         help='factor on the response and dry-weight-sum terms of the pairs '
                              'that step each input (default 1 1 1)')
    rollout.add_argument('--rollout-young-crop-weight', type=float,
                         default=RolloutConfig.young_crop_weight,
                         help='factor on the terms of pairs that start from a young crop (dry '
                              'weight below --young-crop-below)')
    rollout.add_argument('--rollout-correction-gain', type=float,
                         default=RolloutConfig.correction_gain, metavar='GAIN',
                         help="train on the roll-out as the neural MPC's offset-free "
                              "correction (correction_mode 'window') corrects it with this gain: "
                              "the filtered one-step error of the steps before a pair's start "
                              'added to every stage (0: off)')
    rollout.add_argument('--rollout-correction-history', type=int,
                         default=RolloutConfig.correction_history, metavar='STEPS',
                         help='steps of one-step errors that correction filters (default 16)')
    rollout.add_argument('--rollout-correction-anchor-weight', type=float,
                         default=RolloutConfig.correction_anchor_weight, metavar='W',
                         help="with --rollout-correction-gain: weight of the network's plain "
                              'one-step error over those steps, which the correction would '
                              'leave free to drift by a constant (0: off)')
    parser.add_argument('--young-crop-below', type=float,
                        default=RolloutConfig.young_crop_below,
                        help='dry weight [g m-2] below which the young-crop weights apply '
                             '(default 10)')
    rollout.add_argument('--threads', type=int, default=0, help='torch threads (0: default)')
    parser.add_argument('--no-response-report', action='store_true',
                        help='skip the input-response benchmark (about 30 s)')


def load_data(folders: list[Path]) -> tuple[list[Episode], list[StepResponses | None]]:
    """Episodes and their step responses of several dataset folders, in order."""
    episodes: list[Episode] = []
    steps: list[StepResponses | None] = []
    for folder in folders:
        episodes += load_dataset(folder)
        steps += load_step_responses(folder)
    if not episodes:
        raise ConfigError(f'data={[str(f) for f in folders]}: no episodes found')
    return episodes, steps


def main(args: argparse.Namespace) -> int:
    episodes, steps = load_data(args.data)
    init = load_checkpoint(args.init) if args.init else None
    if args.dry_weight_saturation is not None and (
            init is None or not args.dry_weight_relative
            or init.architecture.dry_weight_relative is not None):
        raise ConfigError(f'--dry-weight-saturation={args.dry_weight_saturation!r}: only with '
                          '--dry-weight-relative, converting an --init checkpoint without '
                          'that head')
    if init is not None:
        a = init.architecture
        for name, value in (('arch', a.arch), ('window', a.window)):
            if getattr(args, name) not in (None, value):
                raise ConfigError(f'{name}={getattr(args, name)!r}: --init {args.init} has '
                                  f'{name}={value!r}')
        architecture = a
    else:
        architecture = Architecture(arch=args.arch or 'gru', window=args.window or 18,
                                    residual=args.residual)
    split = fold_split(episodes, architecture.window, args.fold)
    config = training_config(args, batch=args.batch)
    from tqdm import tqdm
    info: dict[str, object] = {'data': [str(d) for d in args.data], 'fold': args.fold,
                               'train_windows': len(split.train)}
    if init is None:
        batches = -(-min(len(split.train), config.max_train_windows or len(split.train))
                    // config.batch)
        with tqdm(total=config.epochs * batches, unit='batch', file=sys.stderr,
                  mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
            def progress(epoch: int, done: int, loss: float) -> None:
                bar.set_postfix(epoch=epoch + 1, loss=f'{loss:.5f}', refresh=False)
                bar.update(epoch * batches + (done if done >= 0 else batches) - bar.n)
            predictor, history = train(episodes, split.train, architecture, config,
                                       progress=progress)
        info.update({
            'config': {k: v for k, v in vars(config).items()},
            'history': {'train_loss': history.train_loss, 'validation_loss':
                        history.validation_loss, 'best_epoch': history.best_epoch,
                        'seconds': history.seconds}})
        print(f'{architecture.arch.upper()} WS {architecture.window} BS {args.batch}: fold '
              f'{args.fold} held out, {len(history.train_loss)} one-step epochs in '
              f'{history.seconds:.0f} s\n')
    else:
        predictor = init
        if args.dry_weight_relative and init.architecture.dry_weight_relative is None:
            predictor = with_relative_dry_weight(init, episodes, split.train,
                                                 saturation_g_m2=args.dry_weight_saturation)
            info['dry_weight_relative_from'] = str(args.init)
        if args.vapour_head and predictor.architecture.vapour_head is None:
            predictor = with_vapour_head(predictor)
            info['vapour_head_from'] = str(args.init)
        if args.vapour_input and predictor.architecture.vapour_input is None:
            predictor = with_vapour_input(predictor)
            info['vapour_input_from'] = str(args.init)
        info.update({k: init.info[k] for k in ('config', 'history') if k in init.info})
        info['init'] = {'checkpoint': str(args.init), 'data': init.info.get('data')}
        # The roll-out phases the checkpoint went through before this one, oldest first.
        earlier = list(init.info.get('rollout_earlier', []))
        if 'rollout' in init.info:
            earlier.append(init.info['rollout'])
        if earlier:
            info['rollout_earlier'] = earlier
        if 'jacobian_phase' in init.info:   # kept unless this run has its own
            info['jacobian_phase'] = init.info['jacobian_phase']
    if args.jacobian_steps:
        jacobian_config = JacobianConfig(
            steps=args.jacobian_steps, batch=args.jacobian_batch, lr=args.jacobian_lr,
            weight=args.jacobian_phase_weight, windows=args.jacobian_windows, seed=args.seed,
            output_weights=tuple(args.jacobian_output_weights),
            young_crop_weight=args.jacobian_young_crop_weight,
            young_crop_below=args.young_crop_below,
            rarer_sign_weight=args.jacobian_rarer_sign_weight,
            device=args.device, threads=args.threads)
        with tqdm(total=jacobian_config.steps, unit='step', file=sys.stderr,
                  mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
            def jacobian_progress(step: int, one_step: float, jacobian: float) -> None:
                bar.set_postfix(one_step=f'{one_step:.4f}', jacobian=f'{jacobian:.3f}',
                                refresh=False)
                bar.update(step - bar.n)
            predictor, jacobian_history = train_jacobian(predictor, episodes, split.train,
                                                         jacobian_config,
                                                         progress=jacobian_progress)
        info['jacobian_phase'] = {'config': vars(jacobian_config),
                                  'history': vars(jacobian_history)}
        print(f'Jacobian phase: {jacobian_config.steps} steps of {jacobian_config.batch} '
              f'windows in {jacobian_history.seconds:.0f} s; held-out terms one-step '
              f'{jacobian_history.validation_one_step[0]:.4f} -> '
              f'{jacobian_history.validation_one_step[-1]:.4f}, Jacobian '
              f'{jacobian_history.validation_jacobian[0]:.3f} -> '
              f'{jacobian_history.validation_jacobian[-1]:.3f}\n')
    if args.rollout_horizons:
        rollout_config = RolloutConfig(
            horizons=tuple(args.rollout_horizons), batch=args.rollout_batch, lr=args.rollout_lr,
            lr_gamma=args.rollout_lr_gamma,
            pairs_per_epoch=args.pairs_per_epoch, response_weight=args.response_weight,
            dw_sum_weight=args.dw_sum_weight, jacobian_weight=args.jacobian_weight,
            level_tolerance=tuple(args.level_tolerance),
            output_weights=tuple(args.rollout_output_weights),
            input_weights=tuple(args.rollout_input_weights),
            young_crop_weight=args.rollout_young_crop_weight,
            young_crop_below=args.young_crop_below,
            correction_gain=args.rollout_correction_gain,
            correction_history=args.rollout_correction_history,
            correction_anchor_weight=args.rollout_correction_anchor_weight, seed=args.seed,
            device=args.device, threads=args.threads)
        train_pairs, _ = pair_split(episodes, steps, architecture.window,
                                    rollout_config.max_horizon, args.fold,
                                    history=rollout_config.history)
        if len(train_pairs.rows) < 2:
            raise ConfigError(f'data={[str(d) for d in args.data]}: no step responses of '
                              f'{rollout_config.max_horizon} steps to train the roll-out on; '
                              'make them with `greenhouse-ros dataset --step-responses K`')
        draws = [min(rollout_config.pairs_per_epoch, len(train_pairs.rows))] * len(
            rollout_config.horizons)
        with tqdm(total=sum(draws), unit='pair', file=sys.stderr,
                  mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
            def rollout_progress(epoch: int, done: int, loss: float) -> None:
                bar.set_postfix(epoch=epoch + 1, horizon=rollout_config.horizons[epoch],
                                loss=f'{loss:.4f}', refresh=False)
                bar.update(sum(draws[:epoch]) + (done if done >= 0 else draws[epoch]) - bar.n)
            predictor, rollout_history = train_rollout(predictor, episodes, steps, train_pairs,
                                                       rollout_config,
                                                       progress=rollout_progress)
        info['rollout'] = {'config': vars(rollout_config), 'pairs': len(train_pairs.rows),
                           'history': vars(rollout_history)}
        print(f'roll-out phase: {len(train_pairs.rows)} training pairs, horizons '
              f'{" ".join(map(str, rollout_config.horizons))}, best epoch '
              f'{rollout_history.best_epoch + 1}, {rollout_history.seconds:.0f} s\n')
    # What was measured of the --init model is not this one's: its back-off (a margin for
    # that model's errors) least of all.
    predictor.info = {k: v for k, v in predictor.info.items()
                      if k not in ('input_response', 'rollout', 'rollout_earlier', 'init',
                                   'test_jacobian', 'test_dry_weight_by_stage',
                                   'jacobian_phase', BACK_OFF)}
    report_and_save(predictor, episodes, steps, split.test, args.fold, info, args.out,
                    response_report=not args.no_response_report)
    return 0


def report_and_save(predictor: Predictor, episodes: list[Episode],
                    steps: list[StepResponses | None], test: NDArray[np.int64], fold: int,
                    info: dict[str, object], out: Path, *, response_report: bool) -> None:
    """Score `predictor` on the held-out windows `test` (one step, 24 steps autoregressive,
    the step responses of held-out fold `fold`, the one-step derivative, and unless told
    not to the input-response benchmark), print the tables, add them and `info` to its
    record and write the checkpoint to `out`."""
    architecture = predictor.architecture
    result = evaluate(predictor, episodes, test)
    multi = rollout_rmse(predictor, episodes, test[::max(1, len(test) // 2000)])
    info.update({'test': result.as_dict(), 'rollout_24_rmse_physical': multi.tolist()})
    print('| | RMSE (scaled) | ' + ' | '.join(f'{t} [{u}]' for t, u in zip(TARGETS, UNITS))
          + ' |\n|---|---:|' + '---:|' * 4)
    print(f'| network, 1 step | {result.rmse_scaled:.5f} | '
          + ' | '.join(f'{v:.4g}' for v in result.rmse_physical) + ' |')
    print(f'| persistence, 1 step | {result.persistence_rmse_scaled:.5f} | '
          + ' | '.join(f'{v:.4g}' for v in result.persistence_rmse_physical) + ' |')
    print('| network, 24 steps autoregressive | – | '
          + ' | '.join(f'{v:.4g}' for v in multi) + ' |')
    _, test_pairs = pair_split(episodes, steps, architecture.window, 24, fold)
    if len(test_pairs.rows):
        pairs = rollout_rmse_pairs(predictor, episodes, steps, test_pairs, 24)
        info['test_pairs_24'] = {'pairs': len(test_pairs.rows), **pairs}
        print('| response to a step, 24 steps (branch - base) | – | '
              + ' | '.join(f'{v:.4g}' for v in pairs['response']) + ' |')
        print('| that response itself, RMS | – | '
              + ' | '.join(f'{v:.4g}' for v in pairs['response_true_rms']) + ' |')
    growth = evaluate_growth_by_stage(predictor, episodes, test)
    info['test_dry_weight_by_stage'] = growth
    print("\none step ahead, dry weight's change by crop stage [g m-2 per 900 s]\n"
          + growth_by_stage_markdown(growth))
    fidelity = jacobian_fidelity(predictor, episodes, test[::max(1, len(test) // 2000)])
    info['test_jacobian'] = fidelity
    print('\n' + jacobian_markdown(fidelity))
    predictor.info = {**predictor.info, **info}
    if response_report:
        from greenhouse_ros.learning.neural_prediction import NeuralPrediction
        from greenhouse_ros.learning.response import response_report as report_of
        report = report_of(NeuralPrediction(predictor), architecture.arch)
        predictor.info['input_response'] = report.summary()
        print('\n' + report.markdown())
    weights, meta = save_checkpoint(predictor, out)
    print(f'\nwrote {weights} and {meta}', file=sys.stderr)

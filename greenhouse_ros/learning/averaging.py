"""Seed averaging: one network whose weights are the mean of several fine-tunings of one start.

A recipe's runs that differ in their seed alone move a closed loop's EPI by up to 0.05 Hfl m-2
(models/MODEL_CARD.md, "Checks after shipping"), more than most changes of the recipe, so one
run says little about its recipe. Networks fine-tuned from the same checkpoint with a small
learning rate stay close to it and to each other (the GRU default's three seeds: weights
within 0.01 of each other, the largest 3.9), where the mean of their weights is a network
close to the mean of their predictions (a "model soup", Wortsman et al. 2022) at one
network's cost in the NLP. Networks trained from different starts are not averaged: their
units need not correspond, and the mean of their weights is no network of either.
"""

from __future__ import annotations

from collections.abc import Sequence
import copy
from typing import Any

import numpy as np
import torch

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import BACK_OFF, Predictor

MEMBER_RECORDS = ('fold', 'jacobian_phase', 'rollout', 'test')
"""What each member's record keeps in the average's JSON (under 'average_of'), beside its
path: the stages that differ between members (their seeds), and their own held-out scores."""


def _start(predictor: Predictor) -> str | None:
    init = predictor.info.get('init')
    return init.get('checkpoint') if isinstance(init, dict) else None


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return bool(a == b)


def average_weights(members: Sequence[tuple[str, Predictor]]) -> Predictor:
    """The network whose every weight is the members' mean (in float64), with the members'
    common architecture, features, scalers and back-off. Refuses, naming the member and the
    field, members that differ in any of those, in the checkpoint they were fine-tuned from
    (`info['init']`) or in their held-out fold, and fewer than two members."""
    if len(members) < 2:
        raise ConfigError(f'checkpoints={[name for name, _ in members]!r}: at least two to '
                          'average')
    first_name, first = members[0]
    if _start(first) is None:
        raise ConfigError(f'{first_name}: no --init checkpoint in its record: only networks '
                          'fine-tuned from one checkpoint are averaged')

    def fields(p: Predictor) -> dict[str, Any]:
        return {'architecture': p.architecture.as_dict(), 'features': tuple(p.features),
                'feature_scaler.low': p.feature_scaler.low,
                'feature_scaler.high': p.feature_scaler.high,
                'target_scaler.low': p.target_scaler.low,
                'target_scaler.high': p.target_scaler.high,
                BACK_OFF: p.info.get(BACK_OFF), 'init': _start(p),
                'fold': p.info.get('fold')}
    reference = fields(first)
    for name, member in members[1:]:
        for key, value in fields(member).items():
            if not _same(value, reference[key]):
                raise ConfigError(f"{name}: {key}={value!r} differs from {first_name}'s "
                                  f'{reference[key]!r}; only fine-tunings of one checkpoint '
                                  'with one architecture, scalers and back-off are averaged')
    states = [member.model.state_dict() for _, member in members]
    mean = {key: (sum(state[key].double() for state in states) / len(states)).to(
        states[0][key].dtype) for key in states[0]}
    model = copy.deepcopy(first.model)
    model.load_state_dict(mean)
    info: dict[str, Any] = {
        'init': first.info['init'],
        'average_of': [{'checkpoint': name, **{k: m.info[k] for k in MEMBER_RECORDS
                                               if k in m.info}} for name, m in members]}
    if first.info.get(BACK_OFF) is not None:
        info[BACK_OFF] = first.info[BACK_OFF]
    return Predictor(model=model, feature_scaler=first.feature_scaler,
                     target_scaler=first.target_scaler, features=first.features, info=info)


def largest_weight_spread(members: Sequence[Predictor]) -> float:
    """The largest difference of one weight between two members: how far apart they are."""
    states = [m.model.state_dict() for m in members]
    stacked = (torch.stack([s[k].double() for s in states]) for k in states[0])
    return max(float((w.amax(0) - w.amin(0)).max()) for w in stacked)

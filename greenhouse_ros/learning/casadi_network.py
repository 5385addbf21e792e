"""A trained predictor written in CasADi symbols, for exact derivatives inside the NLP.

The cells follow PyTorch's conventions exactly (torch.nn.GRU / torch.nn.LSTM):
    GRU  gates (r, z, n):  r = s(W_ir x + b_ir + W_hr h + b_hr), z likewise,
                           n = tanh(W_in x + b_in + r * (W_hn h + b_hn)), h' = (1 - z) n + z h
    LSTM gates (i, f, g, o): c' = f c + i g, h' = o tanh(c')
both from zero initial states; a bidirectional layer concatenates the forward state at each step
with the state of a second cell run from the window's end. The head reads the last step only,
so the last layer's backward cell needs a single step. Dropout is the identity (evaluation).
Weights become float64 constants: the graph equals PyTorch's float64 forward pass to rounding.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray
import torch

from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.networks import (Architecture, OUTDOOR_HUMIDITY_COLUMN,
                                              RH_COLUMN, rh_through_vapour, TEMP_COLUMN,
                                              vapour_difference)
from greenhouse_ros.plant.van_henten import CASADI


def network_function(predictor: Predictor, *, physical: bool = True,
                     batch: int = 0) -> ca.Function:
    """CasADi Function 'network': window (n_features, window) -> y(t+1) (n_outputs,).

    Columns of the window are time steps, oldest first (the transpose of PyTorch's
    (window, features) layout). With `physical` the window and the output are in physical
    units and the checkpoint's min-max scalings are part of the graph; otherwise both are in
    the scaled units the network was trained on.

    batch = N: 'network_batch', N windows side by side (n_features, window N) -> (n_outputs,
    N), window j in columns j L .. j L + L - 1 (what the MPC's stages hold). The graph is the
    same with every state a matrix of N columns, so each operation serves the N windows at
    once: a tenth of the VM's instructions per window and one reverse sweep per output row
    for the whole horizon's Jacobian, where the network mapped over N stages runs its graph N
    times.
    """
    a = predictor.architecture
    n = max(batch, 1)
    windows = ca.MX.sym('windows' if batch else 'window', a.n_features, a.window * n)
    x = windows
    if physical:
        low, span = _affine(predictor.feature_scaler.low, predictor.feature_scaler.high)
        x = (windows - ca.repmat(low, 1, a.window * n)) / ca.repmat(span, 1, a.window * n)
    steps = [x[:, list(range(t, a.window * n, a.window))] for t in range(a.window)]
    out = _forward(steps, _weights(predictor.model.state_dict()), a)
    if physical:
        low, span = _affine(predictor.target_scaler.low, predictor.target_scaler.high)
        out = out * ca.repmat(span, 1, n) + ca.repmat(low, 1, n)
    if batch:
        return ca.Function('network_batch', [windows], [out], ['windows'], ['y_next'])
    return ca.Function('network', [windows], [out], ['window'], ['y_next'])


def _affine(low: NDArray[np.float64], high: NDArray[np.float64]) -> tuple[ca.DM, ca.DM]:
    return ca.DM(np.asarray(low, float)), ca.DM(np.asarray(high, float) - np.asarray(low, float))


def _weights(state: dict[str, torch.Tensor]) -> dict[str, ca.DM]:
    return {key: ca.DM(value.detach().double().cpu().numpy().reshape(value.shape[0], -1))
            for key, value in state.items()}


def _forward(steps: list[ca.MX], w: dict[str, ca.DM], a: Architecture) -> ca.MX:
    """Scaled inputs of each time step, (features, B) for B windows, oldest first -> scaled
    y(t+1) (outputs, B)."""
    cell = _gru_step if a.arch == 'gru' else _lstm_step
    if a.vapour_input is not None:   # networks.with_vapour_input, in CasADi
        steps = [ca.vertcat(step, vapour_difference(
            step[TEMP_COLUMN, :], step[RH_COLUMN, :], step[OUTDOOR_HUMIDITY_COLUMN, :],
            a.vapour_input, CASADI)) for step in steps]
    sequence = steps
    for layer in range(a.layers):
        last = layer == a.layers - 1
        forward = _run(cell, sequence, w, a.arch, layer, '', a.hidden, last_only=last)
        if not a.bidirectional:
            sequence = forward
            continue
        # The backward state at the last step has seen that step alone.
        backward = _run(cell, sequence[-1:] if last else sequence, w, a.arch, layer,
                        '_reverse', a.hidden, last_only=last, reverse=True)
        sequence = [ca.vertcat(f, b) for f, b in zip(forward, backward)]
    features = sequence[-1]
    batch = features.shape[1]
    head = ca.fmax(w['fc1.weight'] @ features + ca.repmat(w['fc1.bias'], 1, batch), 0)
    out = w['fc2.weight'] @ head + ca.repmat(w['fc2.bias'], 1, batch)
    if a.residual:   # the network predicts the change of y from the window's last row
        if a.change_scale is not None:
            out = out * ca.repmat(ca.DM(a.change_scale), 1, batch)
        y_now = ca.vertcat(*[steps[-1][column, :] for column in a.y_columns])
        if a.dry_weight_relative is not None:   # dry weight's change scales with the crop
            crop = a.dry_weight_relative[0] + a.dry_weight_relative[1] * y_now[0, :]
            if a.dry_weight_saturation is not None:   # networks.relative_dry_weight_change
                crop = -ca.expm1(-a.dry_weight_saturation * crop) / a.dry_weight_saturation
            out = ca.vertcat(out[0, :] * crop, out[1:, :])
        out = out + y_now
        if a.vapour_head is not None:   # networks.residual_output's RH, in CasADi
            rh = rh_through_vapour(y_now[2, :], y_now[3, :], out[2, :], out[3, :] - y_now[3, :],
                                   a.vapour_head, CASADI)
            out = ca.vertcat(out[:3, :], rh)
    return out


def _run(cell, inputs: list[ca.MX], w: dict[str, ca.DM], arch: str, layer: int, suffix: str,
         hidden: int, *, last_only: bool, reverse: bool = False) -> list[ca.MX]:
    """One direction of one layer over the time steps `inputs` (each (features, B); from the
    end if `reverse`): the states (hidden, B) at every step, in step order, or only the final
    state (a list of one)."""
    key = f'{arch}.{{}}_l{layer}{suffix}'
    batch = inputs[0].shape[1]
    # Input projections of every step at once: one matrix product instead of L.
    stacked = ca.horzcat(*inputs)
    bias_ih = ca.repmat(w[key.format('bias_ih')], 1, stacked.shape[1])
    projected = w[key.format('weight_ih')] @ stacked + bias_ih
    weight_hh = w[key.format('weight_hh')]
    bias_hh = ca.repmat(w[key.format('bias_hh')], 1, batch)
    h = c = ca.MX.zeros(hidden, batch)
    steps = range(len(inputs))
    states: list[ca.MX] = []
    for step in reversed(steps) if reverse else steps:
        h, c = cell(projected[:, step * batch:(step + 1) * batch], h, c, weight_hh, bias_hh,
                    hidden)
        states.append(h)
    if last_only:
        return [h]
    return states[::-1] if reverse else states


def _gru_step(gi: ca.MX, h: ca.MX, c: ca.MX, weight_hh: ca.DM, bias_hh: ca.MX,
              n: int) -> tuple[ca.MX, ca.MX]:
    gh = weight_hh @ h + bias_hh
    r = _sigmoid(gi[:n, :] + gh[:n, :])
    z = _sigmoid(gi[n:2 * n, :] + gh[n:2 * n, :])
    candidate = ca.tanh(gi[2 * n:, :] + r * gh[2 * n:, :])
    return (1 - z) * candidate + z * h, c


def _lstm_step(gi: ca.MX, h: ca.MX, c: ca.MX, weight_hh: ca.DM, bias_hh: ca.MX,
               n: int) -> tuple[ca.MX, ca.MX]:
    g = gi + weight_hh @ h + bias_hh
    i, f = _sigmoid(g[:n, :]), _sigmoid(g[n:2 * n, :])
    candidate, o = ca.tanh(g[2 * n:3 * n, :]), _sigmoid(g[3 * n:, :])
    c = f * c + i * candidate
    return o * ca.tanh(c), c


def _sigmoid(v: ca.MX) -> ca.MX:
    # tanh form: no overflow of exp for large |v| and one fewer operation in the graph.
    return 0.5 * (ca.tanh(0.5 * v) + 1)

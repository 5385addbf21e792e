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
from greenhouse_ros.learning.networks import Architecture


def network_function(predictor: Predictor, *, physical: bool = True) -> ca.Function:
    """CasADi Function 'network': window (n_features, window) -> y(t+1) (n_outputs,).

    Columns of the window are time steps, oldest first (the transpose of PyTorch's
    (window, features) layout). With `physical` the window and the output are in physical
    units and the checkpoint's min-max scalings are part of the graph; otherwise both are in
    the scaled units the network was trained on.
    """
    a = predictor.architecture
    window = ca.MX.sym('window', a.n_features, a.window)
    x = window
    if physical:
        low, span = _affine(predictor.feature_scaler.low, predictor.feature_scaler.high)
        x = (window - ca.repmat(low, 1, a.window)) / ca.repmat(span, 1, a.window)
    out = _forward(x, _weights(predictor.model.state_dict()), a)
    if physical:
        low, span = _affine(predictor.target_scaler.low, predictor.target_scaler.high)
        out = out * span + low
    return ca.Function('network', [window], [out], ['window'], ['y_next'])


def _affine(low: NDArray[np.float64], high: NDArray[np.float64]) -> tuple[ca.DM, ca.DM]:
    return ca.DM(np.asarray(low, float)), ca.DM(np.asarray(high, float) - np.asarray(low, float))


def _weights(state: dict[str, torch.Tensor]) -> dict[str, ca.DM]:
    return {key: ca.DM(value.detach().double().cpu().numpy().reshape(value.shape[0], -1))
            for key, value in state.items()}


def _forward(x: ca.MX, w: dict[str, ca.DM], a: Architecture) -> ca.MX:
    """Scaled window (features, L) -> scaled y(t+1)."""
    cell = _gru_step if a.arch == 'gru' else _lstm_step
    sequence = x
    for layer in range(a.layers):
        last = layer == a.layers - 1
        forward = _run(cell, sequence, w, a.arch, layer, '', a.hidden, last_only=last)
        if not a.bidirectional:
            sequence = forward
            continue
        # The backward state at the last step has seen that step alone.
        backward = _run(cell, sequence[:, -1] if last else sequence, w, a.arch, layer,
                        '_reverse', a.hidden, last_only=last, reverse=True)
        sequence = ca.vertcat(forward, backward)
    features = sequence[:, -1]
    head = ca.fmax(w['fc1.weight'] @ features + w['fc1.bias'], 0)
    out = w['fc2.weight'] @ head + w['fc2.bias']
    if a.residual:   # the network predicts the change of y from the window's last row
        if a.change_scale is not None:
            out = out * ca.DM(a.change_scale)
        out = out + ca.vertcat(*[x[column, -1] for column in a.y_columns])
    return out


def _run(cell, inputs: ca.MX, w: dict[str, ca.DM], arch: str, layer: int, suffix: str,
         hidden: int, *, last_only: bool, reverse: bool = False) -> ca.MX:
    """One direction of one layer over the columns of `inputs` (from the end if `reverse`):
    the states at every column, in column order, or only the final state."""
    key = f'{arch}.{{}}_l{layer}{suffix}'
    # Input projections of every step at once: one matrix product instead of L.
    bias_ih = ca.repmat(w[key.format('bias_ih')], 1, inputs.shape[1])
    projected = w[key.format('weight_ih')] @ inputs + bias_ih
    weight_hh, bias_hh = w[key.format('weight_hh')], w[key.format('bias_hh')]
    h = c = ca.MX.zeros(hidden)
    steps = range(inputs.shape[1])
    states: list[ca.MX] = []
    for step in reversed(steps) if reverse else steps:
        h, c = cell(projected[:, step], h, c, weight_hh, bias_hh, hidden)
        states.append(h)
    if last_only:
        return h
    return ca.horzcat(*(states[::-1] if reverse else states))


def _gru_step(gi: ca.MX, h: ca.MX, c: ca.MX, weight_hh: ca.DM, bias_hh: ca.DM,
              n: int) -> tuple[ca.MX, ca.MX]:
    gh = weight_hh @ h + bias_hh
    r = _sigmoid(gi[:n] + gh[:n])
    z = _sigmoid(gi[n:2 * n] + gh[n:2 * n])
    candidate = ca.tanh(gi[2 * n:] + r * gh[2 * n:])
    return (1 - z) * candidate + z * h, c


def _lstm_step(gi: ca.MX, h: ca.MX, c: ca.MX, weight_hh: ca.DM, bias_hh: ca.DM,
               n: int) -> tuple[ca.MX, ca.MX]:
    g = gi + weight_hh @ h + bias_hh
    i, f = _sigmoid(g[:n]), _sigmoid(g[n:2 * n])
    candidate, o = ca.tanh(g[2 * n:3 * n]), _sigmoid(g[3 * n:])
    c = f * c + i * candidate
    return o * ca.tanh(c), c


def _sigmoid(v: ca.MX) -> ca.MX:
    # tanh form: no overflow of exp for large |v| and one fewer operation in the graph.
    return 0.5 * (ca.tanh(0.5 * v) + 1)

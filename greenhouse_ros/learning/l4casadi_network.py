"""The 'l4casadi' back-end: the PyTorch module itself, compiled into a CasADi external (as the
paper did), with its build cached outside the repository.

L4CasADi traces the module and its Jacobian with TorchScript, writes C++ and calls gcc: tens of
seconds per model. The library lands in a cache folder keyed by a hash of everything that
shapes it (weights, scalings, architecture, torch and l4casadi versions), so a changed
checkpoint is rebuilt and an unchanged one loads in under a second. Set GREENHOUSE_ROS_CACHE to
move the cache (default ~/.cache/greenhouse_ros). Evaluation is in float32, as L4CasADi runs it.
Only the Jacobian is built: the Gauss-Newton solvers need no second derivatives, and PyTorch
has no forward mode through its fused LSTM, which L4CasADi's second derivatives would need.

The MPC's lifted stages use a batched build (`batch=N`): the N windows in one libtorch call and
one block-diagonal Jacobian, where N calls of the one-window network cost 16 times the casadi
back-end's step (README, "Speed"). Loading either build sets libtorch, for the process, to one
thread and (for the loading thread) no graph-executor optimisation: see `l4casadi_function`.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
import sys
from typing import cast

import casadi as ca
import numpy as np
import torch
from torch import nn

from greenhouse_ros.control.codegen import cache_base
from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.networks import residual_output, with_vapour_input

LIBRARY_SUFFIX = '.dylib' if sys.platform == 'darwin' else '.so'
BUILD_OPTIONS = {'generate_jac': True, 'generate_adj1': False, 'generate_jac_adj1': False,
                 'generate_jac_jac': False}
"""The full Jacobian only: CasADi then differentiates through it (its adjoint of PyTorch's
fused LSTM fails at run time)."""


def cache_root() -> Path:
    return cache_base() / 'l4casadi'


def block_diagonal_jacobian_ccs(batch: int, n_in: int, n_out: int) -> list[int]:
    """The sparsity (CasADi's compressed columns: rows, columns, column pointers, row
    indices) of the Jacobian of B independent rows, (B, n_out) by (B, n_in), both column-major:
    input (b, i) is column i B + b and touches outputs (b, o), rows o B + b. The same list as
    L4CasADi's `generate_block_diagonal_ccs` builds in Python loops, in numpy."""
    column_pointers = np.arange(0, batch * n_in * n_out + 1, n_out)
    rows = np.arange(batch)[None, :, None] + batch * np.arange(n_out)[None, None, :]
    row_indices = np.broadcast_to(rows, (n_in, batch, n_out)).ravel()
    return [batch * n_out, batch * n_in, *column_pointers.tolist(), *row_indices.tolist()]


def _jacobian_only_builder(base: type) -> type:
    """L4CasADi's builder without the Hessian's sparsity: it computes both in Python loops for
    every batched build (B^2 n_in^2 n_out entries for the Hessian: most of a batched build's
    time at B = 24) though only the Jacobian is built (BUILD_OPTIONS)."""
    class JacobianOnly(base):
        @staticmethod
        def generate_block_diagonal_ccs(batch_size: int, input_size: int,
                                        output_size: int) -> tuple[list[int], list[int]]:
            return block_diagonal_jacobian_ccs(batch_size, input_size, output_size), []
    return JacobianOnly


class PhysicalWindowModule(nn.Module):
    """Physical windows -> physical y(t+1), scalings inside.

    Unbatched (`batch=False`): one window (n_features, L) -> (n_outputs, 1). Batched: B windows
    as rows (B, n_features L), each the window's columns stacked (CasADi's vec) -> (B,
    n_outputs); L4CasADi then traces one Jacobian for the B windows together (vmap), whose
    block-diagonal structure it declares, so the MPC's N stages cost one libtorch call instead
    of N. The recurrent layers are written with plain tensor operations from the checkpoint's
    weights (PyTorch's gate order, as in casadi_network): L4CasADi traces their Jacobian with
    torch.func, which fails on the fused nn.GRU / nn.LSTM kernels in torch 2.13.
    """

    def __init__(self, predictor: Predictor, *, batch: bool = False):
        super().__init__()
        self.architecture = predictor.architecture
        self.batch = batch
        for key, value in predictor.model.state_dict().items():
            self.register_buffer(key.replace('.', '__'), value.detach().float().clone())
        f, t = predictor.feature_scaler, predictor.target_scaler
        self.register_buffer('feature_low', torch.tensor(f.low, dtype=torch.float32)[:, None])
        self.register_buffer('feature_span',
                             torch.tensor(f.high - f.low, dtype=torch.float32)[:, None])
        self.register_buffer('target_low', torch.tensor(t.low, dtype=torch.float32))
        self.register_buffer('target_span', torch.tensor(t.high - t.low, dtype=torch.float32))
        change = predictor.architecture.change_scale
        if change is not None:
            self.register_buffer('change_scale', torch.tensor(change, dtype=torch.float32))

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        a = self.architecture
        if self.batch:   # rows of vec(window): column-major, so (B, L, features) first
            windows = inputs.reshape(inputs.shape[0], a.window, a.n_features).transpose(1, 2)
        else:
            windows = inputs[None]
        y_next = self._windows(windows)   # (B, outputs)
        return y_next if self.batch else y_next.T

    def _windows(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, features, L) physical windows -> (B, outputs) physical y(t+1)."""
        a = self.architecture
        x = (windows - self._w('feature_low')) / self._w('feature_span')
        sequence = with_vapour_input(x, a, feature_dim=1)
        for layer in range(a.layers):
            forward = self._direction(sequence, layer, '')
            if a.bidirectional:
                backward = self._direction(sequence.flip(2), layer, '_reverse').flip(2)
                sequence = torch.cat([forward, backward], dim=1)
            else:
                sequence = forward
        head = torch.relu(sequence[:, :, -1] @ self._w('fc1.weight').T + self._w('fc1.bias'))
        out = head @ self._w('fc2.weight').T + self._w('fc2.bias')   # (B, outputs)
        if a.residual:
            if a.change_scale is not None:
                out = out * self._w('change_scale')
            out = residual_output(out, x[:, list(a.y_columns), -1], a)
        return out * self._w('target_span') + self._w('target_low')

    def _w(self, key: str) -> torch.Tensor:
        return cast(torch.Tensor, getattr(self, key.replace('.', '__')))

    def _direction(self, inputs: torch.Tensor, layer: int, suffix: str) -> torch.Tensor:
        """States (B, hidden, L) of one direction of one layer over the columns of `inputs`
        (B, features, L)."""
        a, n = self.architecture, self.architecture.hidden
        name = f'{a.arch}.{{}}_l{layer}{suffix}'
        projected = self._w(name.format('weight_ih')) @ inputs + \
            self._w(name.format('bias_ih'))[:, None]   # (B, gates, L)
        weight_hh, bias_hh = self._w(name.format('weight_hh')), self._w(name.format('bias_hh'))
        h = c = torch.zeros(inputs.shape[0], n, dtype=inputs.dtype)
        states = []
        for step in range(inputs.shape[2]):
            gi, gh = projected[:, :, step], h @ weight_hh.T + bias_hh
            if a.arch == 'gru':
                r = torch.sigmoid(gi[:, :n] + gh[:, :n])
                z = torch.sigmoid(gi[:, n:2 * n] + gh[:, n:2 * n])
                candidate = torch.tanh(gi[:, 2 * n:] + r * gh[:, 2 * n:])
                h = (1 - z) * candidate + z * h
            else:
                g = gi + gh
                i, f = torch.sigmoid(g[:, :n]), torch.sigmoid(g[:, n:2 * n])
                c = f * c + i * torch.tanh(g[:, 2 * n:3 * n])
                h = torch.sigmoid(g[:, 3 * n:]) * torch.tanh(c)
            states.append(h)
        return torch.stack(states, dim=2)


def fingerprint(predictor: Predictor) -> str:
    """Hash of the weights, scalings, architecture and the versions that compile them."""
    import l4casadi
    digest = hashlib.sha256()
    buffer = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in predictor.model.state_dict().items()}, buffer)
    digest.update(buffer.getvalue())
    digest.update(json.dumps({
        'architecture': predictor.architecture.as_dict(),
        'features': predictor.feature_scaler.as_dict(),
        'targets': predictor.target_scaler.as_dict(),
        'torch': torch.__version__, 'l4casadi': getattr(l4casadi, '__version__', '2.0.0'),
        'build': BUILD_OPTIONS, 'module': 'functional/4',   # PhysicalWindowModule's code
    }, sort_keys=True).encode())
    return digest.hexdigest()[:16]


def l4casadi_function(predictor: Predictor, *, batch: int = 0) -> ca.Function:
    """The network as a CasADi Function, built by L4CasADi or loaded from the cache.

    batch = 0: 'network', one window (11, L) -> y(t+1) (4,). batch = N: 'network_batch', N
    windows side by side (11, L N) -> (4, N), one external call and one block-diagonal
    Jacobian for all N (what the MPC's lifted stages need); built once per N.
    """
    try:
        import l4casadi
    except ImportError as error:   # an install without the l4casadi build step
        raise ConfigError(f'backend=l4casadi: {error}; run tools/install.sh') from None
    require(batch >= 0, 'batch', batch, 'a number of windows, or 0 for one unbatched window')
    a = predictor.architecture
    name = f'greenhouse_{a.arch}_{fingerprint(predictor)}' + (f'_b{batch}' if batch else '')
    folder = cache_root() / name
    library = folder / f'lib{name}{LIBRARY_SUFFIX}'
    n_in = a.n_features * a.window
    if batch:
        traced = ca.MX.sym('rows', batch, n_in)
    else:
        traced = ca.MX.sym('window', a.n_features, a.window)
    if not library.is_file():
        partial = folder.with_name(folder.name + '.partial')
        module = PhysicalWindowModule(predictor, batch=bool(batch))
        builder = _jacobian_only_builder(l4casadi.L4CasADi)(
            module, batched=bool(batch), name=name, build_dir=str(partial),
            model_search_path=str(folder), **BUILD_OPTIONS)
        builder.build(traced)
        if folder.exists():   # another process finished first
            _remove(partial)
        else:
            partial.rename(folder)
    external = ca.external(name, str(library))
    # TorchScript's graph executor profiles a traced graph on its first calls and then
    # optimises it: for these unrolled Jacobian graphs that takes about a second on each of
    # the first two calls (bench/bench_stage_networks.py --l4casadi [--jit-optimize]; the
    # later calls are alike), so a cold start missed the MPC's 2 s budget and fell back. The
    # switch is libtorch's and per thread: this one, which builds the MPC and, in `simulate`
    # and the nodes, calls it.
    set_optimize = getattr(torch._C, '_set_graph_executor_optimize', None)
    if set_optimize is not None:
        set_optimize(False)
    # One libtorch thread for the process: a call is small (N windows, 16 hidden units), and
    # its OpenMP threads spin while they wait, so with the cores shared (another process, the
    # graph's other nodes) a GRU24 step took 2.7 to 35 times as long on two threads as on one
    # (bench/bench_neural_mpc.py beside a CPU load); alone, one thread costs up to a third.
    torch.set_num_threads(1)
    if not batch:
        return ca.Function('network', [traced], [ca.vec(external(traced))], ['window'],
                           ['y_next'])
    windows = ca.MX.sym('windows', a.n_features, a.window * batch)
    rows = ca.reshape(windows, n_in, batch).T   # row j: vec of window j
    return ca.Function('network_batch', [windows], [external(rows).T], ['windows'],
                       ['y_next'])


def _remove(folder: Path) -> None:
    for path in sorted(folder.rglob('*'), reverse=True):
        path.rmdir() if path.is_dir() else path.unlink()
    folder.rmdir()

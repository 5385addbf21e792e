"""The 'l4casadi' back-end: the PyTorch module itself, compiled into a CasADi external (as the
paper did), with its build cached outside the repository.

L4CasADi traces the module and its Jacobian with TorchScript, writes C++ and calls gcc: tens of
seconds per model. The library lands in a cache folder keyed by a hash of everything that
shapes it (weights, scalings, architecture, torch and l4casadi versions), so a changed
checkpoint is rebuilt and an unchanged one loads in under a second. Set GREENHOUSE_ROS_CACHE to
move the cache (default ~/.cache/greenhouse_ros). Evaluation is in float32, as L4CasADi runs it.
Only the Jacobian is built: the Gauss-Newton solvers need no second derivatives, and PyTorch
has no forward mode through its fused LSTM, which L4CasADi's second derivatives would need.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
import sys
from typing import cast

import casadi as ca
import torch
from torch import nn

from greenhouse_ros.control.codegen import cache_base
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import Predictor

LIBRARY_SUFFIX = '.dylib' if sys.platform == 'darwin' else '.so'
BUILD_OPTIONS = {'generate_jac': True, 'generate_adj1': False, 'generate_jac_adj1': False,
                 'generate_jac_jac': False}
"""The full Jacobian only: CasADi then differentiates through it (its adjoint of PyTorch's
fused LSTM fails at run time)."""


def cache_root() -> Path:
    return cache_base() / 'l4casadi'


class PhysicalWindowModule(nn.Module):
    """(n_features, window) physical window -> (n_outputs, 1) physical y(t+1), scalings inside.

    The recurrent layers are written with plain tensor operations from the checkpoint's
    weights (PyTorch's gate order, as in casadi_network): L4CasADi traces their Jacobian with
    torch.func, which fails on the fused nn.LSTM kernel in torch 2.13.
    """

    def __init__(self, predictor: Predictor):
        super().__init__()
        self.architecture = predictor.architecture
        for key, value in predictor.model.state_dict().items():
            self.register_buffer(key.replace('.', '__'), value.detach().float().clone())
        f, t = predictor.feature_scaler, predictor.target_scaler
        self.register_buffer('feature_low', torch.tensor(f.low, dtype=torch.float32)[:, None])
        self.register_buffer('feature_span',
                             torch.tensor(f.high - f.low, dtype=torch.float32)[:, None])
        self.register_buffer('target_low', torch.tensor(t.low, dtype=torch.float32)[:, None])
        self.register_buffer('target_span',
                             torch.tensor(t.high - t.low, dtype=torch.float32)[:, None])
        change = predictor.architecture.change_scale
        if change is not None:
            self.register_buffer('change_scale',
                                 torch.tensor(change, dtype=torch.float32)[:, None])

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        a = self.architecture
        x = (window - self._w('feature_low')) / self._w('feature_span')   # (features, L)
        sequence = x
        for layer in range(a.layers):
            forward = self._direction(sequence, layer, '')
            if a.bidirectional:
                backward = self._direction(sequence.flip(1), layer, '_reverse').flip(1)
                sequence = torch.cat([forward, backward], dim=0)
            else:
                sequence = forward
        head = torch.relu(self._w('fc1.weight') @ sequence[:, -1:] + self._w('fc1.bias')[:, None])
        out = self._w('fc2.weight') @ head + self._w('fc2.bias')[:, None]   # (outputs, 1)
        if a.residual:
            if a.change_scale is not None:
                out = out * self._w('change_scale')
            out = out + x[list(a.y_columns), -1:]
        return out * self._w('target_span') + self._w('target_low')

    def _w(self, key: str) -> torch.Tensor:
        return cast(torch.Tensor, getattr(self, key.replace('.', '__')))

    def _direction(self, inputs: torch.Tensor, layer: int, suffix: str) -> torch.Tensor:
        """States (hidden, L) of one direction of one layer over the columns of `inputs`."""
        a, n = self.architecture, self.architecture.hidden
        name = f'{a.arch}.{{}}_l{layer}{suffix}'
        projected = self._w(name.format('weight_ih')) @ inputs + \
            self._w(name.format('bias_ih'))[:, None]
        weight_hh, bias_hh = self._w(name.format('weight_hh')), self._w(name.format('bias_hh'))
        h = c = torch.zeros(n, dtype=inputs.dtype)
        states = []
        for step in range(inputs.shape[1]):
            gi, gh = projected[:, step], weight_hh @ h + bias_hh
            if a.arch == 'gru':
                r = torch.sigmoid(gi[:n] + gh[:n])
                z = torch.sigmoid(gi[n:2 * n] + gh[n:2 * n])
                candidate = torch.tanh(gi[2 * n:] + r * gh[2 * n:])
                h = (1 - z) * candidate + z * h
            else:
                g = gi + gh
                i, f = torch.sigmoid(g[:n]), torch.sigmoid(g[n:2 * n])
                c = f * c + i * torch.tanh(g[2 * n:3 * n])
                h = torch.sigmoid(g[3 * n:]) * torch.tanh(c)
            states.append(h)
        return torch.stack(states, dim=1)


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
        'build': BUILD_OPTIONS, 'module': 'functional/1',
    }, sort_keys=True).encode())
    return digest.hexdigest()[:16]


def l4casadi_function(predictor: Predictor) -> ca.Function:
    """CasADi Function 'network': window (11, L) -> y(t+1) (4,), built or loaded from cache."""
    try:
        import l4casadi
    except ImportError as error:   # an install without the l4casadi build step
        raise ConfigError(f'backend=l4casadi: {error}; run tools/install.sh') from None
    a = predictor.architecture
    name = f'greenhouse_{a.arch}_{fingerprint(predictor)}'
    folder = cache_root() / name
    library = folder / f'lib{name}{LIBRARY_SUFFIX}'
    window = ca.MX.sym('window', a.n_features, a.window)
    if not library.is_file():
        partial = folder.with_name(folder.name + '.partial')
        builder = l4casadi.L4CasADi(PhysicalWindowModule(predictor), name=name,
                                    build_dir=str(partial), model_search_path=str(folder),
                                    **BUILD_OPTIONS)
        builder.build(window)
        if folder.exists():   # another process finished first
            _remove(partial)
        else:
            partial.rename(folder)
    external = ca.external(name, str(library))
    return ca.Function('network', [window], [ca.vec(external(window))], ['window'], ['y_next'])


def _remove(folder: Path) -> None:
    for path in sorted(folder.rglob('*'), reverse=True):
        path.rmdir() if path.is_dir() else path.unlink()
    folder.rmdir()

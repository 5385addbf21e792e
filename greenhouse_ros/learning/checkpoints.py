"""Checkpoints: a state_dict (<name>.pt, loaded with weights_only=True) beside a small JSON
(<name>.json) of architecture, feature order, scaling, data and metrics.

`load_state_dict_file` also takes state_dicts in the public layout of SPEC §4 (keys
`gru.*`/`lstm.*`, `fc1`, `fc2`; features u, y, d), inferring the architecture from the keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
import re
from typing import Any

import numpy as np
from numpy.typing import NDArray
import torch

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.dataset import FEATURES, TARGETS
from greenhouse_ros.learning.networks import Architecture, RecurrentPredictor
from greenhouse_ros.learning.scaling import MinMaxScaler

FORMAT = 'greenhouse_ros.predictor/1'
BACK_OFF = 'mpc_back_off'
"""Key of a checkpoint's back-off in its JSON: BoundTightening fields (pairs as lists) and
the gain and mode of the offset-free correction (`output_correction`, `correction_mode`,
MPCConfig's), any subset, that
the neural MPC predicting with this model plans with in place of NEURAL_MPC's
(wiring.neural_mpc_config). A margin is a property of a model's errors, so it travels with
the model; `greenhouse-ros back-off` shows and sets it."""


@dataclass
class Predictor:
    """A trained network with its scalers: physical windows in, physical y(t+1) out."""

    model: RecurrentPredictor
    feature_scaler: MinMaxScaler
    target_scaler: MinMaxScaler
    features: tuple[str, ...] = FEATURES
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def architecture(self) -> Architecture:
        return self.model.architecture

    def predict(self, windows: NDArray[np.float64]) -> NDArray[np.float64]:
        """(batch, window, 11) physical features -> (batch, 4) physical y(t+1)."""
        self.model.eval()
        with torch.no_grad():
            x = torch.as_tensor(self.feature_scaler.transform(windows), dtype=torch.float32)
            z = self.model(x).double().numpy()
        return self.target_scaler.inverse(z)


def checkpoint_files(path: str | Path) -> tuple[Path, Path]:
    """(<base>.pt, <base>.json) of a checkpoint named with or without either suffix.

    Only those two suffixes are taken off: in 'models/gru_w0.1' the '.1' is part of the name
    (Path.with_suffix would make it 'gru_w0.pt', and two runs named w0.1 and w0.3 overwrite
    each other)."""
    path = Path(path)
    base = path.with_name(path.stem) if path.suffix in ('.pt', '.json') else path
    return base.with_name(base.name + '.pt'), base.with_name(base.name + '.json')


def save_checkpoint(predictor: Predictor, path: str | Path) -> tuple[Path, Path]:
    """Write <path>.pt and <path>.json; returns both paths."""
    weights, meta = checkpoint_files(path)
    weights.parent.mkdir(parents=True, exist_ok=True)
    torch.save(predictor.model.state_dict(), weights)
    meta.write_text(json.dumps({
        'format': FORMAT, 'architecture': predictor.architecture.as_dict(),
        'features': list(predictor.features), 'targets': list(TARGETS),
        'feature_scaler': predictor.feature_scaler.as_dict(),
        'target_scaler': predictor.target_scaler.as_dict(), **predictor.info}, indent=1) + '\n')
    return weights, meta


def _read_meta(path: str | Path) -> tuple[Path, dict[str, Any]]:
    _, meta_path = checkpoint_files(path)
    if not meta_path.is_file():
        raise FileNotFoundError(f'checkpoint metadata not found: {meta_path}')
    meta = json.loads(meta_path.read_text())
    if meta.get('format') != FORMAT:
        raise ConfigError(f'{meta_path}: format={meta.get("format")!r}, expected {FORMAT!r}')
    return meta_path, meta


def read_back_off(path: str | Path) -> dict[str, Any]:
    """The back-off a checkpoint carries (BACK_OFF; {} where it carries none), from its JSON
    alone: no weights, no torch model."""
    meta_path, meta = _read_meta(path)
    back_off = meta.get(BACK_OFF, {})
    if not isinstance(back_off, dict):
        raise ConfigError(f'{meta_path}: {BACK_OFF}={back_off!r}: expected an object of '
                          'back-off fields (BoundTightening)')
    return back_off


def write_back_off(path: str | Path, back_off: dict[str, Any] | None) -> Path:
    """Store `back_off` as the checkpoint's BACK_OFF (None or {}: remove it), every other key
    of its JSON as it was; returns the JSON's path. The file's SHA-256 changes with it, so a
    kept `bench table` run of the old back-off is not read back as the new one's."""
    meta_path, meta = _read_meta(path)
    meta.pop(BACK_OFF, None)
    if back_off:
        meta[BACK_OFF] = back_off
    meta_path.write_text(json.dumps(meta, indent=1) + '\n')
    return meta_path


def load_checkpoint(path: str | Path) -> Predictor:
    """Read a checkpoint written by save_checkpoint (<path>.pt + <path>.json).

    Raises:
        FileNotFoundError: either file is missing.
        ConfigError: the JSON is not of this format or does not match the weights.
    """
    weights_path, _ = checkpoint_files(path)
    meta_path, meta = _read_meta(path)
    fields = dict(meta['architecture'])
    fields['y_columns'] = tuple(fields.get('y_columns', (3, 4, 5, 6)))
    if fields.get('change_scale') is not None:
        fields['change_scale'] = tuple(float(v) for v in fields['change_scale'])
    if fields.get('dry_weight_relative') is not None:
        fields['dry_weight_relative'] = tuple(float(v) for v in fields['dry_weight_relative'])
    for name in ('vapour_head', 'vapour_input'):
        if fields.get(name) is not None:
            fields[name] = tuple(float(v) for v in fields[name])
    if fields.get('dry_weight_saturation') is not None:
        fields['dry_weight_saturation'] = float(fields['dry_weight_saturation'])
    architecture = Architecture(**fields)
    model = RecurrentPredictor(architecture)
    state = _load_weights(weights_path)
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise ConfigError(f'{weights_path} does not match {meta_path}: {error}') from None
    model.eval()   # loaded to predict: dropout off until a trainer says otherwise
    info = {k: v for k, v in meta.items() if k not in (
        'format', 'architecture', 'features', 'targets', 'feature_scaler', 'target_scaler')}
    return Predictor(model, MinMaxScaler.from_dict(meta['feature_scaler']),
                     MinMaxScaler.from_dict(meta['target_scaler']), tuple(meta['features']),
                     info)


def _load_weights(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise FileNotFoundError(f'checkpoint weights not found: {path}')
    state = torch.load(path, map_location='cpu', weights_only=True)
    if isinstance(state, dict) and 'state_dict' in state:
        state = state['state_dict']
    if not isinstance(state, dict):
        raise ConfigError(f'{path}: holds a {type(state).__name__}, not a state_dict')
    return state


def architecture_from_state_dict(state: dict[str, torch.Tensor], window: int) -> Architecture:
    """Infer the architecture of a state_dict in the public layout (SPEC §4)."""
    arch = 'gru' if any(k.startswith('gru.') for k in state) else 'lstm'
    gates = 3 if arch == 'gru' else 4
    if f'{arch}.weight_ih_l0' not in state or 'fc1.weight' not in state:
        raise ConfigError(f'state_dict keys {sorted(state)[:6]}... are not gru.*/lstm.*, fc1, fc2')
    weight_ih = state[f'{arch}.weight_ih_l0']
    layers = 1 + max(int(m.group(1)) for k in state
                     if (m := re.match(rf'{arch}\.weight_ih_l(\d+)', k)))
    return Architecture(arch=arch, window=window, n_features=int(weight_ih.shape[1]),
                        hidden=int(weight_ih.shape[0]) // gates, layers=layers,
                        bidirectional=any(k.endswith('_reverse') for k in state),
                        head=int(state['fc1.weight'].shape[0]),
                        n_outputs=int(state['fc2.weight'].shape[0]))


def load_state_dict_file(path: str | Path, *, window: int, feature_scaler: MinMaxScaler,
                         target_scaler: MinMaxScaler) -> Predictor:
    """A predictor from a bare state_dict in the public layout (features u, y, d)."""
    state = _load_weights(Path(path))
    model = RecurrentPredictor(architecture_from_state_dict(state, window))
    model.load_state_dict(state)
    model.eval()
    return Predictor(model, feature_scaler, target_scaler, FEATURES, {'source': str(path)})

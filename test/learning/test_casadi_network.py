"""The network in CasADi symbols is PyTorch's forward pass, for every cell and direction."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
import torch

from greenhouse_ros.control.prediction import History
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.casadi_network import network_function
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.learning.networks import (Architecture, RecurrentPredictor,
                                              VAPOUR_REFERENCE_C)
from greenhouse_ros.learning.neural_prediction import NeuralPrediction
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.plant.van_henten import output, state_from_output


VAPOUR_HEAD = (5.0, 25.0, 40.0, 60.0)
VAPOUR_INPUT = (5.0, 25.0, 40.0, 60.0, 0.002, 0.01)
"""A vapour head's (temperature low, span [°C], RH low, span [%]): 5-30 °C, 40-100 %."""


def random_predictor(arch: str, bidirectional: bool, residual: bool | str, seed: int
                     ) -> Predictor:
    """residual: False, True, 'scaled' (residual with a per-output change_scale),
    'relative' (scaled, and dry weight's change proportional to the crop), 'saturating'
    (relative, the crop factor saturating), 'vapour' (scaled, RH through the vapour
    density) or 'vapour_input' (scaled, the vapour density difference as an input)."""
    torch.manual_seed(seed)
    relative = residual in ('relative', 'saturating')
    change_scale = (0.3, 0.01, 2.0, 0.7) if residual in ('scaled', 'vapour', 'vapour_input') \
        or relative else None
    architecture = Architecture(arch=arch, window=5, layers=2, hidden=6, head=5,
                                bidirectional=bidirectional, residual=bool(residual),
                                change_scale=change_scale,
                                dry_weight_relative=(0.2, 1.5) if relative else None,
                                dry_weight_saturation=0.7 if residual == 'saturating'
                                else None,
                                vapour_head=VAPOUR_HEAD if residual == 'vapour' else None,
                                vapour_input=VAPOUR_INPUT if residual == 'vapour_input'
                                else None)
    model = RecurrentPredictor(architecture)
    with torch.no_grad():   # weights well away from zero, so every gate matters
        for parameter in model.parameters():
            parameter.uniform_(-0.8, 0.8)
        model.fc1.bias.uniform_(0.5, 1.0)   # a live ReLU head
    rng = np.random.default_rng(seed)
    low = rng.normal(size=11)
    features = MinMaxScaler(low, low + rng.uniform(0.5, 3.0, size=11))
    targets = MinMaxScaler(features.low[3:7], features.high[3:7])
    return Predictor(model, features, targets)


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
@pytest.mark.parametrize('bidirectional', [False, True])
@pytest.mark.parametrize('residual', [False, True, 'scaled', 'relative', 'saturating',
                                      'vapour', 'vapour_input'])
def test_casadi_network_equals_pytorch_on_random_windows(arch, bidirectional, residual):
    predictor = random_predictor(arch, bidirectional, residual, seed=3)
    network = network_function(predictor)
    rng = np.random.default_rng(1)
    span = predictor.feature_scaler.high - predictor.feature_scaler.low
    windows = predictor.feature_scaler.low + span * rng.uniform(-0.2, 1.2, size=(20, 5, 11))
    model = predictor.model.double().eval()
    with torch.no_grad():
        scaled = torch.as_tensor(predictor.feature_scaler.transform(windows))
        expected = predictor.target_scaler.inverse(model(scaled).numpy())
    got = np.stack([np.asarray(network(w.T)).ravel() for w in windows])
    # Relative where large: random weights take the vapour head's RH to thousands of %.
    assert np.max(np.abs(got - expected) / np.maximum(1.0, np.abs(expected))) < 1e-6
    assert np.std(expected, axis=0).min() > 1e-3   # the windows do move the outputs


def test_casadi_network_is_differentiable_like_finite_differences():
    predictor = random_predictor('lstm', True, False, seed=4)
    network = network_function(predictor)
    window = np.random.default_rng(2).uniform(size=(11, 5))
    jacobian = np.asarray(ca.Function('j', [w := ca.MX.sym('w', 11, 5)],
                                      [ca.jacobian(network(w), w)])(window))
    step = 1e-6
    bump = np.zeros((11, 5))
    bump[4, 2] = step
    column = (np.asarray(network(window + bump)) - np.asarray(network(window - bump))) / 2 / step
    assert np.allclose(jacobian[:, 2 * 11 + 4], column.ravel(), atol=1e-6)


def test_transition_steps_the_window_like_the_training_rollout():
    """z steps like train.rollout_rmse builds windows: drop the oldest column, append the
    current one with the predicted y."""
    predictor = load_default('gru')
    model = NeuralPrediction(predictor)
    length = model.window
    rng = np.random.default_rng(0)
    low, high = predictor.feature_scaler.low, predictor.feature_scaler.high
    columns = low[:, None] + (high - low)[:, None] * rng.uniform(size=(11, length + 1))
    # History ending at time k = length - 1: y, d at 0..k and u(t-1) before each y(t).
    history = History(y=columns[3:7, :length].T, d=columns[7:, :length].T,
                      u=np.vstack([columns[:3, :1].T, columns[:3, :length - 1].T]))
    z0 = model.initial_condition(history)
    u_now, d_now = columns[:3, length - 1], columns[7:, length - 1]
    z1, y1 = (np.asarray(v).ravel() for v in model.transition(z0, u_now, d_now))
    window = columns[:, :length].T
    assert np.allclose(y1, predictor.predict(window[None])[0], rtol=1e-5, atol=1e-4)
    # The next window: the columns 1..k and then (u(k+1), predicted y(k+1), d(k+1)).
    u_next, d_next = columns[:3, length], columns[7:, length]
    _, y2 = model.transition(z1, u_next, d_next)
    following = np.vstack([window[1:], np.r_[u_next, y1, d_next]])
    assert np.allclose(np.asarray(y2).ravel(), predictor.predict(following[None])[0],
                       rtol=1e-5, atol=1e-4)


def test_short_history_is_padded_with_its_oldest_column():
    model = NeuralPrediction(load_default('lstm'))
    y, u, d = np.array([[10.0, 500, 18, 70]]), np.array([[0.5, 1.0, 40.0]]), \
        np.array([[100.0, 7e-4, 5, 6e-3]])
    columns = model.window_columns(History(y=y, u=u, d=d))
    assert columns.shape == (11, model.window)
    assert np.allclose(columns[:3, :-1], u.T)   # the applied input held before the start
    assert np.allclose(columns[3:7], y.T) and np.allclose(columns[7:], d.T)


def test_warnings_name_the_feature_outside_the_training_range():
    model = NeuralPrediction(load_default('gru'))
    history = History(y=np.array([[50.0, 600, 55.0, 70]]), u=np.zeros((1, 3)),
                      d=np.array([[100.0, 7e-4, 5, 6e-3]]))
    warnings = model.warnings(history, np.tile([100.0, 7e-4, 5, 6e-3], (24, 1)))
    assert len(warnings) == 1 and warnings[0].startswith('y_temp=55 >'), warnings
    forecast = np.tile([100.0, 7e-4, 5, 6e-3], (24, 1))
    forecast[10, 2] = -30.0
    history = History(y=np.array([[50.0, 600, 18.0, 70]]), u=np.zeros((1, 3)),
                      d=np.array([[100.0, 7e-4, 5, 6e-3]]))
    assert [w.split('=')[0] for w in model.warnings(history, forecast)] == ['d_temp']


def test_a_relative_dry_weight_head_scales_the_change_with_the_crop():
    """dry_weight_relative (a, b): dry weight's change is the plain head's times a + b * y0
    (y0 the window's last scaled dry weight); the other outputs are untouched."""
    relative = random_predictor('gru', True, 'relative', seed=4).model.eval()
    plain = RecurrentPredictor(Architecture(**{**vars(relative.architecture),
                                               'dry_weight_relative': None})).eval()
    plain.load_state_dict(relative.state_dict())
    x = torch.rand(16, 5, 11, generator=torch.Generator().manual_seed(0))
    last = x[:, -1, 3]
    with torch.no_grad():
        got, base = relative(x), plain(x)
    torch.testing.assert_close(got[:, 0] - last, (0.2 + 1.5 * last) * (base[:, 0] - last))
    torch.testing.assert_close(got[:, 1:], base[:, 1:])


def test_a_vapour_head_holds_the_vapour_density_and_reads_rh_at_the_predicted_temperature():
    """vapour_head: the raw RH output is the change of the air's vapour density (scaled RH
    per vapour at VAPOUR_REFERENCE_C); RH(t+1) is van Henten's output map of that density at
    the predicted temperature, so with no change of vapour a warmer next step is a drier one
    by exactly the plant's factor, and at the reference temperature, held, the head is the
    plain one."""
    vapour = random_predictor('gru', True, 'vapour', seed=4).model.double().eval()
    plain = RecurrentPredictor(Architecture(**{**vars(vapour.architecture),
                                               'vapour_head': None})).double().eval()
    plain.load_state_dict(vapour.state_dict())
    x = torch.rand(16, 5, 11, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    t_low, t_span, rh_low, rh_span = VAPOUR_HEAD
    with torch.no_grad():
        got, base = vapour(x), plain(x)
        torch.testing.assert_close(got[:, :3], base[:, :3])   # the other outputs untouched
        # No change of vapour: the fc2 row of RH at zero.
        vapour.fc2.weight[3].zero_()
        vapour.fc2.bias[3].zero_()
        held = vapour(x)
    now = x[:, -1, 3:7].numpy()
    to_physical = (lambda t, rh: (t_low + t_span * t, rh_low + rh_span * rh))
    temp_now, rh_now = to_physical(now[:, 2], now[:, 3])
    temp_next, _ = to_physical(held[:, 2].numpy(), 0.0)
    state = state_from_output(np.stack([np.ones(16), np.full(16, 400.0), temp_now, rh_now]))
    expected = output(np.stack([state[0], state[1], temp_next, state[3]]))[3]
    np.testing.assert_allclose(rh_low + rh_span * held[:, 3].numpy(), expected, rtol=1e-12)
    assert np.ptp(temp_next - temp_now) > 1.0   # temperatures that do move RH
    # At the reference temperature, held there, the raw output is RH's change itself.
    at_reference = x.clone()
    at_reference[:, -1, 5] = (VAPOUR_REFERENCE_C - t_low) / t_span
    frozen = RecurrentPredictor(replace(vapour.architecture, change_scale=(0.3, 0.01, 1e-12,
                                                                           0.7))).double()
    frozen.load_state_dict(random_predictor('gru', True, 'vapour', seed=4).model.state_dict())
    plain_frozen = RecurrentPredictor(replace(frozen.architecture, vapour_head=None)).double()
    plain_frozen.load_state_dict(frozen.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(frozen.eval()(at_reference)[:, 3],
                                   plain_frozen.eval()(at_reference)[:, 3], rtol=1e-9,
                                   atol=1e-9)
    with pytest.raises(ConfigError, match=r'vapour_head=\(1.0, 0.0, 2.0, 3.0\): four finite'):
        Architecture(arch='gru', window=5, residual=True, vapour_head=(1.0, 0.0, 2.0, 3.0))
    with pytest.raises(ConfigError, match='only with residual=True'):
        Architecture(arch='gru', window=5, residual=False, vapour_head=VAPOUR_HEAD)


def test_the_vapour_input_is_the_indoor_less_the_outdoor_vapour_density():
    """Architecture.vapour_input's feature, by hand: RH over van Henten's RH per vapour density
    at the temperature, less the outdoor humidity, over VAPOUR_FEATURE_SCALE; the recurrent
    layer takes one input more, the window does not."""
    from greenhouse_ros.learning.dataset import FEATURES
    from greenhouse_ros.learning.networks import (OUTDOOR_HUMIDITY_COLUMN, RH_COLUMN,
                                                  TEMP_COLUMN, VAPOUR_FEATURE_SCALE,
                                                  vapour_difference, with_vapour_input)
    assert [FEATURES[c] for c in (TEMP_COLUMN, RH_COLUMN, OUTDOOR_HUMIDITY_COLUMN)] == \
        ['y_temp', 'y_rh', 'd_hum']
    from greenhouse_ros.plant.van_henten import rh_per_vapour_density
    predictor = random_predictor('gru', True, 'vapour_input', seed=4)
    a = predictor.architecture
    assert (a.n_features, a.recurrent_inputs) == (11, 12)
    assert predictor.model.gru.weight_ih_l0.shape[1] == 12
    temp_c, rh, outdoor = 18.0, 85.0, 0.0075   # a mild humid night outside and in
    scaled = [(temp_c - 5.0) / 25.0, (rh - 40.0) / 60.0, (outdoor - 0.002) / 0.01]
    indoor = rh / float(rh_per_vapour_density(temp_c))
    assert 0.01 < indoor < 0.02   # about 13 g m-3 at 18 °C, 85 %
    expected = (indoor - outdoor) / VAPOUR_FEATURE_SCALE
    from greenhouse_ros.learning.networks import TORCH
    got = vapour_difference(*(torch.tensor(v, dtype=torch.float64) for v in scaled),
                            VAPOUR_INPUT, TORCH)
    assert float(got) == pytest.approx(expected, rel=1e-12)
    x = torch.zeros(2, 5, 11, dtype=torch.float64)
    x[..., 5], x[..., 6], x[..., 10] = scaled
    extended = with_vapour_input(x, a)
    assert extended.shape == (2, 5, 12) and torch.equal(extended[..., :11], x)
    assert torch.allclose(extended[..., 11], torch.full((2, 5), expected, dtype=torch.float64))
    with pytest.raises(ConfigError, match='vapour_input=.*six finite numbers'):
        Architecture(arch='gru', window=5, vapour_input=(1.0, 0.0, 2.0, 3.0, 0.0, 1.0))


def test_a_saturating_crop_factor_is_linear_for_a_young_crop_and_bounded_for_a_grown_one():
    """dry_weight_saturation s: the crop factor c = a + b * y0 becomes (1 - exp(-s c)) / s,
    about c where s c is small and never above 1 / s (a closed canopy)."""
    saturating = random_predictor('gru', True, 'saturating', seed=4).model.double().eval()
    plain = RecurrentPredictor(Architecture(**{**vars(saturating.architecture),
                                               'dry_weight_relative': None,
                                               'dry_weight_saturation': None})).double().eval()
    plain.load_state_dict(saturating.state_dict())
    x = torch.rand(16, 5, 11, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    x[:8, -1, 3] = 1e-4 - 0.2 / 1.5 + 1e-3 * x[:8, -1, 3]   # c = a + b y0 about 1e-3: young
    x[8:, -1, 3] = 20.0 + x[8:, -1, 3]                        # c about 30: grown, s c = 21
    last = x[:, -1, 3]
    with torch.no_grad():
        got, base = saturating(x), plain(x)
    c = 0.2 + 1.5 * last
    torch.testing.assert_close(got[:, 0] - last, (1 - torch.exp(-0.7 * c)) / 0.7
                               * (base[:, 0] - last))
    torch.testing.assert_close((got[:8, 0] - last[:8]) / (base[:8, 0] - last[:8]), c[:8],
                               rtol=1e-3, atol=0)
    torch.testing.assert_close((got[8:, 0] - last[8:]) / (base[8:, 0] - last[8:]),
                               torch.full((8,), 1 / 0.7, dtype=torch.float64), rtol=1e-6,
                               atol=0)
    torch.testing.assert_close(got[:, 1:], base[:, 1:])
    with pytest.raises(ConfigError, match='dry_weight_saturation=0.5: a finite number > 0, '
                                          'with dry_weight_relative'):
        Architecture(arch='gru', window=5, residual=True, dry_weight_saturation=0.5)

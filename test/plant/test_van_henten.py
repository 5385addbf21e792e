"""The van Henten model: SPEC check value, numpy == CasADi, physical sanity, clamping."""

import casadi as ca
import numpy as np
import pytest

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant import casadi_step, rk4, VanHentenParams, VanHentenPlant, X0
from greenhouse_ros.plant.plant import PlantInputError
from greenhouse_ros.plant.van_henten import CASADI, output, rhs, state_from_output

CHECK_U = np.array([1.0, 2.0, 100.0])
CHECK_D = np.array([300.0, 7.5e-4, 8.0, 0.006])
CHECK_X = np.array([3.554635359769e-03, 1.068539255716e-03, 17.62102458777, 7.735792316376e-03])
CHECK_Y = np.array([3.554635359769, 579.126373813939, 17.621024587767, 51.745860359749])


def random_points(rng, n=200):
    x = np.column_stack([rng.uniform(1e-3, 0.4, n), rng.uniform(4e-4, 3e-3, n),
                         rng.uniform(-5, 35, n), rng.uniform(2e-3, 2.5e-2, n)])
    u = rng.uniform(0, 1, (n, 3)) * [1.2, 7.5, 150]
    d = np.column_stack([rng.uniform(0, 1000, n), rng.uniform(6e-4, 9e-4, n),
                         rng.uniform(-10, 30, n), rng.uniform(2e-3, 1.5e-2, n)])
    return x, u, d


def test_spec_check_value():
    x = rk4(X0, CHECK_U, CHECK_D)
    y = output(x)
    rel_x, rel_y = np.abs(x / CHECK_X - 1).max(), np.abs(y / CHECK_Y - 1).max()
    assert rel_x < 1e-9, f'state differs by {rel_x:.2e} relative'
    assert rel_y < 1e-9, f'output differs by {rel_y:.2e} relative'


def test_numpy_and_casadi_agree_on_random_inputs():
    rng = np.random.default_rng(1)
    step = casadi_step()
    xs, us, ds = ca.SX.sym('x', 4), ca.SX.sym('u', 3), ca.SX.sym('d', 4)
    f_rhs = ca.Function('rhs', [xs, us, ds], [rhs(xs, us, ds, ops=CASADI)])
    worst = 0.0
    for x, u, d in zip(*random_points(rng)):
        x_np, y_np = rk4(x, u, d), output(rk4(x, u, d))
        x_ca, y_ca = (np.asarray(v).ravel() for v in step(x, u, d))
        dx_ca = np.asarray(f_rhs(x, u, d)).ravel()
        for a, b in ((x_np, x_ca), (y_np, y_ca), (rhs(x, u, d), dx_ca)):
            worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-300))))
    assert worst < 1e-12, f'worst relative difference numpy vs CasADi: {worst:.2e}'


def test_batched_numpy_matches_pointwise():
    x, u, d = random_points(np.random.default_rng(2), 20)
    batched = rk4(x.T, u.T, d.T).T
    pointwise = np.array([rk4(*p) for p in zip(x, u, d)])
    np.testing.assert_allclose(batched, pointwise, rtol=1e-14)


def test_state_from_output_inverts_output():
    x, _, _ = random_points(np.random.default_rng(3), 50)
    for xi in x:
        np.testing.assert_allclose(state_from_output(output(xi)), xi, rtol=1e-12)


def test_no_heating_no_sun_temperature_relaxes_to_outdoor():
    plant = VanHentenPlant()
    d = np.array([0.0, 7.5e-4, 5.0, 0.005])
    x = X0.copy()
    gaps = []
    for _ in range(96):
        x, report = plant.step(x, np.zeros(3), d)
        assert report.ok
        gaps.append(x[2] - d[2])
    assert all(g > 0 for g in gaps), 'indoor air must not cool below outdoor without a sink'
    assert all(b < a for a, b in zip(gaps, gaps[1:])), 'the gap must shrink every step'
    assert gaps[-1] < 0.05, f'after a day the gap is still {gaps[-1]:.3f} °C'


def test_ventilation_speeds_up_cooling_and_heating_warms():
    plant = VanHentenPlant()
    d = np.array([0.0, 7.5e-4, 5.0, 0.005])
    closed, _ = plant.step(X0, np.zeros(3), d)
    open_, _ = plant.step(X0, np.array([0, 7.5, 0]), d)
    heated, _ = plant.step(X0, np.array([0, 0, 150]), d)
    assert open_[2] < closed[2] < heated[2]


def test_without_crop_co2_and_humidity_relax_to_outdoor():
    # No crop: no photosynthesis, respiration or transpiration; only leakage and ventilation.
    plant = VanHentenPlant()
    d = np.array([0.0, 7.5e-4, 15.0, 0.006])
    x = np.array([0.0, 1.5e-3, 15.0, 0.012])
    for _ in range(48):
        x, _ = plant.step(x, np.array([0.0, 5.0, 0.0]), d)
    assert abs(x[1] - d[1]) < 1e-6 and abs(x[3] - d[3]) < 1e-6
    assert x[0] == 0.0


def test_co2_injection_raises_co2_and_light_grows_the_crop():
    plant = VanHentenPlant()
    d_sun = np.array([400.0, 7.5e-4, 15.0, 0.006])
    x_dosed, _ = plant.step(X0, np.array([1.2, 0, 0]), d_sun)
    x_plain, _ = plant.step(X0, np.zeros(3), d_sun)
    x_dark, _ = plant.step(X0, np.zeros(3), np.array([0.0, 7.5e-4, 15.0, 0.006]))
    assert x_dosed[1] > x_plain[1]
    assert x_plain[0] > X0[0] > x_dark[0]   # growth by day, respiration at night


def test_plant_clamps_negative_and_non_finite_states_and_reports_them():
    plant = VanHentenPlant()
    x_next, report = plant.step(np.array([-0.01, 1e-3, 15.0, 0.008]), np.zeros(3), CHECK_D)
    assert x_next[0] == 0.0 and 'x_dw' in report.clamped
    # T = -239 °C is a pole of the saturation curve: the step is non-finite.
    x_next, report = plant.step(np.array([0.01, 1e-3, -239.0, 0.008]), np.zeros(3), CHECK_D)
    assert np.all(np.isfinite(x_next)) and not report.ok
    assert x_next[2] == -50.0


@pytest.mark.parametrize('field, value, message', [
    ('u', [1.0, np.nan, 0.0], 'u.u_vent=nan'),
    ('u', [1.0, 2.0], 'u has shape (2,)'),
    ('d', [300.0, 7.5e-4, np.inf, 0.006], 'd.d_temp=inf'),
])
def test_plant_rejects_bad_inputs_naming_the_field(field, value, message):
    args = {'x': X0, 'u': CHECK_U, 'd': CHECK_D, field: np.array(value)}
    with pytest.raises(PlantInputError, match=message.replace('(', r'\(').replace(')', r'\)')):
        VanHentenPlant().step(**args)


def test_params_are_overridable_and_validated():
    p = VanHentenParams(cover_heat_transfer=3.0)
    assert p.as_vector()[17] == 3.0
    assert VanHentenParams.from_vector(p.as_vector()) == p
    assert VanHentenParams.from_vector(VanHentenParams().as_vector()) == VanHentenParams()
    with pytest.raises(ConfigError, match='leakage=-1'):
        VanHentenParams(leakage=-1.0)
    with pytest.raises(ConfigError, match='p has 3 values'):
        VanHentenParams.from_vector([1, 2, 3])
    # A better-insulated greenhouse stays warmer.
    x_default, _ = VanHentenPlant().step(X0, np.zeros(3), CHECK_D)
    x_insulated, _ = VanHentenPlant(p).step(X0, np.zeros(3), CHECK_D)
    assert x_insulated[2] > x_default[2]

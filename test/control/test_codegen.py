"""Compiled C for CasADi functions: equal to the VM, cached by content, optional."""

import logging

import casadi as ca
import numpy as np
import pytest

from greenhouse_ros.control import codegen

needs_compiler = pytest.mark.skipif(codegen.compiler() is None,
                                    reason='no C compiler on this machine ($CC, cc, gcc)')


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv('GREENHOUSE_ROS_CACHE', str(tmp_path))
    return tmp_path / 'codegen'


def _function(gain=1.0):
    x, p = ca.MX.sym('x', 4), ca.MX.sym('p', 2)
    y = gain * ca.tanh(x * p[0]) + ca.exp(-x) * p[1]
    return ca.Function('toy', [x, p], [ca.sumsqr(y), ca.jacobian(y, x)])


@needs_compiler
def test_generated_code_equals_the_vm():
    vm = _function()
    c = codegen.compiled(vm)
    assert c.is_a('External')
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, p = rng.normal(size=4), rng.normal(size=2)
        for a, b in zip(vm(x, p), c(x, p)):
            np.testing.assert_allclose(np.asarray(ca.DM(a)), np.asarray(ca.DM(b)),
                                       rtol=1e-12, atol=1e-12)


@needs_compiler
def test_the_cache_loads_an_unchanged_function_and_rebuilds_a_changed_one(cache, monkeypatch):
    codegen.compiled(_function())
    assert len(list(cache.glob('*.so'))) == 1

    def no_build(*args, **kwargs):
        raise AssertionError('compiled again')
    monkeypatch.setattr(codegen.subprocess, 'run', no_build)
    codegen.compiled(_function())                 # the same function: loaded, not built
    monkeypatch.undo()
    monkeypatch.setenv('GREENHOUSE_ROS_CACHE', str(cache.parent))
    codegen.compiled(_function(gain=2.0))         # another function: a new library
    assert len(list(cache.glob('*.so'))) == 2


def test_without_a_compiler_the_function_runs_in_the_vm(monkeypatch, caplog):
    monkeypatch.setattr(codegen, 'compiler', lambda: None)
    vm = _function(gain=3.0)
    with caplog.at_level(logging.WARNING):
        assert codegen.compiled(vm) is vm
    assert 'no C compiler' in caplog.text


@needs_compiler
def test_the_mpc_with_generated_code_takes_the_vms_steps():
    from dataclasses import replace
    from greenhouse_ros.closed_loop import run_closed_loop
    from greenhouse_ros.control import EconomicMPC, VanHentenPrediction
    from greenhouse_ros.wiring import make_weather, NEURAL_MPC
    weather = make_weather('synthetic', days=0.25)
    runs = [run_closed_loop(EconomicMPC(VanHentenPrediction(), replace(
                NEURAL_MPC, horizon=4, expand=True, max_wall_time_s=60.0, generated_code=code)),
            weather, steps=8, forecast_steps=4) for code in (False, True)]
    assert np.all(runs[1].ok[:-1])
    np.testing.assert_allclose(runs[0].u[:-1], runs[1].u[:-1], atol=1e-9)


@needs_compiler
@pytest.mark.slow   # two C builds of about 8 s each
@pytest.mark.parametrize('hessian', ['exact', 'limited-memory'])
def test_ipopt_with_generated_code_takes_the_vms_steps(hessian, cache):
    """IPOPT on compiled derivatives (built into the cache, L-BFGS without a Hessian): the
    same closed loop as in the VM (MPC8 over 8 steps)."""
    from greenhouse_ros.closed_loop import run_closed_loop
    from greenhouse_ros.control import EconomicMPC, MPCConfig, VanHentenPrediction
    from greenhouse_ros.wiring import make_weather
    weather = make_weather('synthetic', days=0.25)
    runs = [run_closed_loop(EconomicMPC(VanHentenPrediction(), MPCConfig(
                horizon=8, hessian=hessian, generated_code=code)),
            weather, steps=8, forecast_steps=8) for code in (False, True)]
    assert np.all(runs[0].ok[:-1]) and np.all(runs[1].ok[:-1])
    np.testing.assert_allclose(runs[0].u[:-1], runs[1].u[:-1], atol=1e-9)
    built = sorted(path.name.split('-')[0] for path in cache.glob('*.so'))
    assert built == (['nlp_grad_f', 'nlp_hess_l', 'nlp_jac_g'] if hessian == 'exact'
                     else ['nlp_grad_f', 'nlp_jac_g'])

"""Learning pipeline: the paper's network, scaling, windows and folds, checkpoints, training."""

from dataclasses import replace
from datetime import datetime
import json

import numpy as np
import pytest
import torch

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import (load_checkpoint, load_state_dict_file,
                                                 save_checkpoint)
from greenhouse_ros.learning.dataset import Episode, FEATURES
from greenhouse_ros.learning.networks import Architecture, parameter_count, RecurrentPredictor
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.learning.train import (_rows, evaluate, fit_scalers, fold_split,
                                           growth_by_stage, growth_by_stage_markdown,
                                           rollout_rmse, train, TrainConfig, windows,
                                           with_relative_dry_weight, with_vapour_head,
                                           with_vapour_input)


def toy_episodes(lengths=(60, 45, 80), seed=0):
    """Smooth synthetic episodes whose y follows its inputs (learnable, not van Henten)."""
    rng = np.random.default_rng(seed)
    episodes = []
    for n in lengths:
        t = np.arange(n)
        d = np.column_stack([200 + 150 * np.sin(t / 8), np.full(n, 7.5e-4),
                             8 + 3 * np.sin(t / 12), np.full(n, 6e-3)])
        u = np.column_stack([rng.uniform(0, 1.2, n), rng.uniform(0, 7.5, n),
                             rng.uniform(0, 150, n)])
        y = np.zeros((n, 4))
        y[0] = [5.0, 600.0, 15.0, 80.0]
        for k in range(n - 1):
            y[k + 1] = y[k] + [0.01 * d[k, 0] / 100, 20 * (u[k, 0] - 0.6),
                               0.05 * (u[k, 2] - 75) / 10 - 0.1 * (y[k, 2] - d[k, 2]),
                               -0.5 * (u[k, 1] - 3.75)]
            y[k + 1, 3] = np.clip(y[k + 1, 3], 50, 95)
        episodes.append(Episode(d=d, u=u, y=y))
    return episodes


def test_architecture_and_parameter_count_match_the_paper():
    for arch, gates in (('gru', 3), ('lstm', 4)):
        model = RecurrentPredictor(Architecture(arch=arch, window=18))
        out = model(torch.zeros(5, 18, 11))
        assert out.shape == (5, 4)
        # 2 bidirectional layers of 16 units: layer 0 sees 11 features, layer 1 sees 32.
        per_direction = (gates * 16 * (11 + 16) + 2 * gates * 16
                         + gates * 16 * (32 + 16) + 2 * gates * 16)
        expected = 2 * per_direction + (32 * 16 + 16) + (16 * 4 + 4)
        assert parameter_count(model) == expected, arch
        assert {k.split('.')[0] for k in model.state_dict()} == {arch, 'fc1', 'fc2'}


def test_scaling_round_trips_and_maps_to_the_unit_interval():
    data = np.random.default_rng(1).normal(size=(100, 11)) * 50 + 10
    scaler = MinMaxScaler.fit(data)
    z = scaler.transform(data)
    assert z.min() == pytest.approx(0) and z.max() == pytest.approx(1)
    np.testing.assert_allclose(scaler.inverse(z), data, rtol=1e-12)
    np.testing.assert_array_equal(MinMaxScaler.from_dict(scaler.as_dict()).low, scaler.low)
    constant = MinMaxScaler.fit(np.ones((5, 2)))
    assert np.all(constant.transform(np.ones((5, 2))) == 0)


def test_windows_never_cross_an_episode_boundary():
    episodes = toy_episodes((10, 7))
    index = windows(episodes, 6)
    assert len(index) == (10 - 6) + (7 - 6)
    for e, t in index:
        assert t - 5 >= 0 and t + 1 < len(episodes[e].y)


@pytest.mark.parametrize('fold', [0, 4, 9])
def test_a_folds_test_rows_are_never_seen_in_training(fold):
    episodes = toy_episodes()
    window = 6
    split = fold_split(episodes, window, fold)
    first, last = split.test_rows
    offsets = np.cumsum([0] + [len(e.y) for e in episodes])
    for e, t in split.train:
        rows = range(offsets[e] + t - window + 1, offsets[e] + t + 2)
        assert not any(first <= r < last for r in rows)
    assert len(split.test) > 0
    # The scalers see only training rows: a value planted in the test block cannot move them.
    planted = [Episode(d=e.d, u=e.u.copy(), y=e.y) for e in episodes]
    g = int(split.test[0][0])
    planted[g].u[split.test[0][1], 2] = 1e6
    f_before, _ = fit_scalers(episodes, split.train, window)
    f_after, _ = fit_scalers(planted, split.train, window)
    np.testing.assert_array_equal(f_before.high, f_after.high)


def test_checkpoint_round_trip_and_foreign_state_dict(tmp_path):
    episodes = toy_episodes()
    architecture = Architecture(arch='lstm', window=6)
    predictor, _ = train(episodes, windows(episodes, 6), architecture,
                         TrainConfig(epochs=1, batch=32, lr=1e-3))
    predictor.info['note'] = 'test'
    weights, meta = save_checkpoint(predictor, tmp_path / 'lstm6')
    assert json.loads(meta.read_text())['features'] == list(FEATURES)
    back = load_checkpoint(tmp_path / 'lstm6')
    assert not back.model.training   # dropout off: a loaded model is called as it predicts
    x = np.stack([episodes[0].features()[:6]] * 3)
    np.testing.assert_allclose(back.predict(x), predictor.predict(x), rtol=1e-6)
    assert back.info['note'] == 'test'
    # A dot in the name is part of it: w0.1 and w0.3 are two checkpoints, not one 'w0'.
    for name in ('w0.1', 'w0.3'):
        assert save_checkpoint(predictor, tmp_path / name)[0].name == f'{name}.pt'
    assert sorted(p.name for p in tmp_path.glob('w0*')) == [
        'w0.1.json', 'w0.1.pt', 'w0.3.json', 'w0.3.pt']
    assert load_checkpoint(tmp_path / 'w0.1.pt').info['note'] == 'test'   # a suffix is taken off
    # A bare state_dict in the public layout (gru.*, fc1, fc2) loads with inferred shape.
    foreign = RecurrentPredictor(Architecture(arch='gru', window=18))
    torch.save(foreign.state_dict(), tmp_path / 'public.pt')
    loaded = load_state_dict_file(tmp_path / 'public.pt', window=18,
                                  feature_scaler=predictor.feature_scaler,
                                  target_scaler=predictor.target_scaler)
    assert loaded.architecture.arch == 'gru' and loaded.architecture.hidden == 16
    assert loaded.architecture.bidirectional and loaded.architecture.layers == 2
    for key, value in foreign.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[key], value)
    torch.save({'not': 'weights'}, tmp_path / 'junk.pt')
    with pytest.raises(ConfigError, match='are not gru'):
        load_state_dict_file(tmp_path / 'junk.pt', window=18,
                             feature_scaler=predictor.feature_scaler,
                             target_scaler=predictor.target_scaler)


def test_a_relative_dry_weight_head_is_fitted_kept_and_added_to_a_trained_network(tmp_path):
    """TrainConfig.dry_weight_relative fits (a, b) so that a + b * y0 is dry weight over a
    reference and the relative change spreads as far as the absolute one; the checkpoint keeps
    it; with_relative_dry_weight gives a trained network the head and keeps its weights."""
    episodes, window, index, architecture, config = _residual_setup()
    relative, _ = train(episodes, index, architecture, replace(config, dry_weight_relative=True))
    a, b = relative.architecture.dry_weight_relative
    _, target, current = _rows(episodes, index, window)
    scaled_now = relative.target_scaler.transform(current)[:, 0]
    change = relative.target_scaler.transform(target)[:, 0] - scaled_now
    crop = a + b * scaled_now
    np.testing.assert_allclose(crop / current[:, 0], crop[0] / current[0, 0], rtol=1e-9)
    assert np.std(change / crop) == pytest.approx(np.std(change), rel=1e-9)
    save_checkpoint(relative, tmp_path / 'relative')
    back = load_checkpoint(tmp_path / 'relative')
    assert back.architecture.dry_weight_relative == (a, b)
    x = np.stack([episodes[0].features()[:window]] * 2)
    np.testing.assert_allclose(back.predict(x), relative.predict(x), rtol=1e-6)
    plain, _ = train(episodes, index, architecture, config)
    converted = with_relative_dry_weight(plain, episodes, index)
    assert converted.architecture.dry_weight_relative == pytest.approx((a, b))
    for key, value in plain.model.state_dict().items():
        assert torch.equal(converted.model.state_dict()[key], value)
    now = x[:, -1, 3]   # dry weight's column among the features
    low, high = converted.target_scaler.low[0], converted.target_scaler.high[0]
    y0 = (now - low) / (high - low)
    np.testing.assert_allclose(converted.predict(x)[:, 0] - now,
                               (a + b * y0) * (plain.predict(x)[:, 0] - now), rtol=1e-3)
    assert abs(a + b * y0[0] - 1) > 0.05   # the head does change the prediction
    with pytest.raises(ConfigError, match='dry_weight_relative'):
        train(episodes, index, replace(architecture, residual=False),
              replace(config, dry_weight_relative=True))
    np.testing.assert_allclose(converted.predict(x)[:, 1:], plain.predict(x)[:, 1:],
                               rtol=1e-6)
    # A saturating crop factor: s is the reference weight over the saturation weight [g m-2],
    # and it survives the checkpoint.
    saturating = with_relative_dry_weight(plain, episodes, index, saturation_g_m2=19.0)
    reference = (high - low) / b   # a + b * y0 = dry weight / reference
    s = saturating.architecture.dry_weight_saturation
    assert s == pytest.approx(reference / 19.0)
    crop = a + b * y0
    np.testing.assert_allclose(saturating.predict(x)[:, 0] - now,
                               -np.expm1(-s * crop) / s * (plain.predict(x)[:, 0] - now),
                               rtol=1e-3)
    assert np.max(s * crop) > 0.1   # where the factor is measurably below the linear one
    save_checkpoint(saturating, tmp_path / 'saturating')
    assert load_checkpoint(tmp_path / 'saturating').architecture.dry_weight_saturation == s
    with pytest.raises(ConfigError, match='saturation_g_m2=0.0'):
        with_relative_dry_weight(plain, episodes, index, saturation_g_m2=0.0)


def _residual_setup():
    """Toy episodes, window 6, their windows, a residual GRU and a one-epoch training."""
    episodes, window = toy_episodes(), 6
    return (episodes, window, windows(episodes, window),
            Architecture(arch='gru', window=window, residual=True),
            TrainConfig(epochs=1, batch=32, lr=1e-3, standardize_change=True))


def test_a_vapour_input_is_set_from_the_feature_scaler_kept_and_added_to_a_trained_network(
        tmp_path):
    """TrainConfig.vapour_input takes the feature's scaling from the feature scaler; the
    checkpoint keeps it; with_vapour_input gives a trained network the input with zero
    weights, so it predicts as before, once."""
    episodes, window, index, architecture, config = _residual_setup()
    trained, _ = train(episodes, index, architecture, replace(config, vapour_input=True))
    low, high = trained.feature_scaler.low, trained.feature_scaler.high
    columns = [FEATURES.index(name) for name in ('y_temp', 'y_rh', 'd_hum')]
    assert trained.architecture.vapour_input == pytest.approx(
        tuple(v for c in columns for v in (low[c], high[c] - low[c])))
    save_checkpoint(trained, tmp_path / 'vapour')
    back = load_checkpoint(tmp_path / 'vapour')
    assert back.architecture.vapour_input == trained.architecture.vapour_input
    x = np.stack([episodes[0].features()[:window]] * 2)
    np.testing.assert_allclose(back.predict(x), trained.predict(x), rtol=1e-6)
    plain, _ = train(episodes, index, architecture, config)
    converted = with_vapour_input(plain)
    assert converted.architecture.vapour_input == pytest.approx(
        trained.architecture.vapour_input)
    np.testing.assert_allclose(converted.predict(x), plain.predict(x), rtol=1e-6)
    first = converted.model.gru.weight_ih_l0
    assert first.shape[1] == 12 and torch.count_nonzero(first[:, 11]) == 0
    with pytest.raises(ConfigError, match='vapour_input=.*None \\(not converted yet\\)'):
        with_vapour_input(converted)


def test_a_vapour_head_is_set_from_the_target_scaler_kept_and_added_to_a_trained_network(
        tmp_path):
    """TrainConfig.vapour_head takes the head's temperature and RH ranges from the target
    scaler; the checkpoint keeps it; with_vapour_head gives a trained network the head,
    its weights kept, once."""
    episodes, window, index, architecture, config = _residual_setup()
    trained, _ = train(episodes, index, architecture, replace(config, vapour_head=True))
    low, high = trained.target_scaler.low, trained.target_scaler.high
    assert trained.architecture.vapour_head == pytest.approx(
        (low[2], high[2] - low[2], low[3], high[3] - low[3]))
    save_checkpoint(trained, tmp_path / 'vapour')
    back = load_checkpoint(tmp_path / 'vapour')
    assert back.architecture.vapour_head == trained.architecture.vapour_head
    x = np.stack([episodes[0].features()[:window]] * 2)
    np.testing.assert_allclose(back.predict(x), trained.predict(x), rtol=1e-6)
    plain, _ = train(episodes, index, architecture, config)
    converted = with_vapour_head(plain)
    assert converted.architecture.vapour_head == pytest.approx(trained.architecture.vapour_head)
    for key, value in plain.model.state_dict().items():
        assert torch.equal(converted.model.state_dict()[key], value)
    np.testing.assert_allclose(converted.predict(x)[:, :3], plain.predict(x)[:, :3], rtol=1e-6)
    assert np.all(np.abs(converted.predict(x)[:, 3] - plain.predict(x)[:, 3]) > 1e-6)
    with pytest.raises(ConfigError, match='vapour_head=.*None \\(not converted yet\\)'):
        with_vapour_head(converted)
    with pytest.raises(ConfigError, match='vapour_head'):
        train(episodes, index, replace(architecture, residual=False),
              replace(config, vapour_head=True))


def test_training_lowers_the_loss_deterministically():
    episodes = toy_episodes()
    index = windows(episodes, 6)
    config = TrainConfig(epochs=6, batch=16, lr=3e-3, seed=3)
    a, history = train(episodes, index, Architecture(window=6, dropout=0.0), config)
    b, _ = train(episodes, index, Architecture(window=6, dropout=0.0), config)
    assert history.train_loss[-1] < 0.5 * history.train_loss[0], history.train_loss
    for key, value in a.model.state_dict().items():
        assert torch.equal(b.model.state_dict()[key], value)
    result = evaluate(a, episodes, index)
    assert result.rmse_scaled == pytest.approx(np.sqrt(result.mse_scaled))
    assert len(result.rmse_physical) == 4 and result.samples == len(index)
    assert np.all(np.isfinite(rollout_rmse(a, episodes, index[:20], horizon=5)))


def test_growth_by_stage_gives_each_bands_mean_change_share_and_errors_by_hand():
    # Five windows: two young by day (true +0.1, +0.3; predicted +0.05, +0.15: half), one
    # young by night (-0.02 predicted -0.01), one grown by day and one by night (both right);
    # none between 60 and 150 g.
    current = np.zeros((5, 4))
    current[:, 0] = [10.0, 50.0, 20.0, 200.0, 200.0]
    target, predicted = current.copy(), current.copy()
    target[:, 0] += [0.1, 0.3, -0.02, 0.2, -0.04]
    predicted[:, 0] += [0.05, 0.15, -0.01, 0.2, -0.04]
    predicted[:, 1:] += 99.0   # other outputs are not dry weight's business
    radiation = np.array([300.0, 10.0, 9.9, 500.0, 0.0])   # night below 10 W m-2
    rows = growth_by_stage(predicted, target, current, radiation)
    assert [(r['period'], r['low_g_m2'], r['high_g_m2'], r['windows']) for r in rows] == [
        ('day', 0.0, 60.0, 2), ('day', 150.0, None, 1), ('night', 0.0, 60.0, 1),
        ('night', 150.0, None, 1)]
    young_day = rows[0]
    assert young_day['true_change'] == pytest.approx(0.2)
    assert young_day['predicted_change'] == pytest.approx(0.1)
    assert young_day['share'] == pytest.approx(0.5)
    assert young_day['rmse'] == pytest.approx(np.sqrt((0.05 ** 2 + 0.15 ** 2) / 2))
    assert young_day['persistence_rmse'] == pytest.approx(np.sqrt((0.1 ** 2 + 0.3 ** 2) / 2))
    assert rows[2]['share'] == pytest.approx(0.5) and rows[1]['share'] == pytest.approx(1.0)
    assert rows[1]['rmse'] == 0.0
    json.dumps(rows, allow_nan=False)   # the checkpoint's JSON takes it as it is
    table = growth_by_stage_markdown(rows).splitlines()
    assert table[2].startswith('| day | 0-60 | 2 | 0.2000 | 0.1000 | 50% |')
    assert table[3].startswith('| day | 150- | 1 |')
    # No change at all in a band: no share, not a division by zero.
    still = growth_by_stage(current, current, current, np.zeros(5))
    assert all(r['share'] is None for r in still) and '| – |' in growth_by_stage_markdown(still)


def test_standardized_change_is_the_spread_of_each_outputs_change_and_is_saved(tmp_path):
    episodes = toy_episodes()
    index = windows(episodes, 6)
    config = TrainConfig(epochs=2, batch=16, lr=3e-3, standardize_change=True)
    predictor, _ = train(episodes, index, Architecture(window=6, residual=True), config)
    scale = predictor.architecture.change_scale
    _, targets = fit_scalers(episodes, index, 6)
    change = np.concatenate([targets.transform(e.y[6:]) - targets.transform(e.y[5:-1])
                             for e in episodes])
    np.testing.assert_allclose(scale, np.std(change, axis=0), rtol=1e-12)
    assert scale[0] < 0.1 * scale[1]   # the slow output gets the small scale
    save_checkpoint(predictor, tmp_path / 'p')
    loaded = load_checkpoint(tmp_path / 'p')
    assert loaded.architecture == predictor.architecture
    x = np.stack([episodes[0].features()[k:k + 6] for k in range(5)])
    np.testing.assert_allclose(loaded.predict(x), predictor.predict(x), rtol=1e-12)
    # A plain network keeps no scale, and a scale without residual is refused by name.
    plain, _ = train(episodes, index, Architecture(window=6),
                     TrainConfig(epochs=1, standardize_change=True))
    assert plain.architecture.change_scale is None
    with pytest.raises(ConfigError, match='change_scale'):
        Architecture(change_scale=(1.0, 1.0, 1.0, 1.0))


def test_early_stopping_keeps_the_best_validation_epoch():
    episodes = toy_episodes()
    index = windows(episodes, 6)
    _, history = train(episodes, index, Architecture(window=6),
                       TrainConfig.ours(epochs=8, batch=16, patience=2))
    assert history.validation_loss
    assert history.best_epoch == int(np.argmin(history.validation_loss))


def test_paper_preset_is_the_papers():
    paper = TrainConfig.paper()
    assert (paper.lr, paper.epochs) == (3e-5, 15)
    with pytest.raises(ConfigError, match='batch=0'):
        TrainConfig(batch=0)


def test_half_day_cycles_are_episodes_of_their_own_from_their_own_start():
    # Ids were the start date alone: the two half days of a date were one file (and with
    # --jobs 2, two writers of one partial file), and both started at midnight.
    from greenhouse_ros.learning.dataset import plan_scenarios, run_episode
    from greenhouse_ros.weather import synthetic_weather
    plan = plan_scenarios(['synthetic'], days=0.5)[:4]
    assert [s.episode_id for s in plan] == ['synthetic-20140101', 'synthetic-20140101T1200',
                                            'synthetic-20140102', 'synthetic-20140102T1200']
    assert plan[1].start == '2014-01-01T12:00'
    noon = synthetic_weather(start=datetime(2014, 1, 1, 12), days=0.5)
    episode = run_episode(plan[1])
    np.testing.assert_array_equal(episode.d[:len(noon)], noon.d)   # T = steps + 1 rows


def test_an_episode_is_the_same_however_long_its_solves_take(monkeypatch):
    # Offline data must not depend on how busy the machine is: with the real-time budget of
    # 2 s a stretched solve made the fallback act, and a Ray worker's episode once differed
    # from this process's (the likeliest cause). A clock on which every solve takes 10 s
    # changes nothing.
    from types import SimpleNamespace

    from greenhouse_ros.control import economic_mpc
    from greenhouse_ros.learning.dataset import plan_scenarios, run_episode
    scenario = replace(plan_scenarios(['synthetic'], days=40)[0], days=0.1)
    assert scenario.policy == 'mpc'
    expected = run_episode(scenario)
    ticks = iter(range(0, 10**9, 10))
    monkeypatch.setattr(economic_mpc, 'time', SimpleNamespace(perf_counter=lambda: next(ticks)))
    slow = run_episode(scenario)
    for name in ('d', 'u', 'y'):
        np.testing.assert_array_equal(getattr(slow, name), getattr(expected, name), name)


def test_a_plan_with_one_episode_id_twice_is_refused(tmp_path):
    from greenhouse_ros.learning.dataset import generate_dataset, plan_scenarios
    with pytest.raises(ConfigError, match="episode_id='synthetic-20140101': planned twice"):
        plan_scenarios(['synthetic', 'synthetic'], days=40)
    one = plan_scenarios(['synthetic'], days=0.5)[:1]
    with pytest.raises(ConfigError, match='planned twice'):
        generate_dataset(one + one, tmp_path / 'd')
    assert not (tmp_path / 'd').exists()   # refused before anything is written


def test_dataset_scenarios_vary_and_stay_agronomic():
    from greenhouse_ros.learning.dataset import plan_scenarios
    scenarios = plan_scenarios(['synthetic'], days=40, seed=1)
    assert len(scenarios) == 9   # a synthetic year holds nine 40-day cycles
    assert len({s.episode_id for s in scenarios}) == 9
    assert scenarios[0].start == '2014-01-01' and scenarios[1].start == '2014-02-10'
    for s in scenarios:
        assert 8 <= s.night_temp_c[0] < s.night_temp_c[1] <= 18
        assert 14 <= s.day_temp_c[0] < s.day_temp_c[1] <= 23 and 80 <= s.rh_max_pct <= 90
        assert datetime.strptime(s.start, '%Y-%m-%d')
    assert len({s.night_temp_c for s in scenarios}) == 9


def test_excitation_episodes_cover_the_input_box_within_the_limits():
    from dataclasses import replace

    from greenhouse_ros.control import InputLimits
    from greenhouse_ros.learning.dataset import plan_scenarios, run_episode
    plain = plan_scenarios(['synthetic'], days=40, seed=1)
    mixed = plan_scenarios(['synthetic'], days=40, seed=1, excitation=True)
    assert [s for s in mixed if s.policy == 'mpc'] == plain   # the MPC episodes are unchanged
    extra = [s for s in mixed if s.policy == 'excitation']
    assert [s.episode_id for s in extra] == [f'{s.episode_id}-x' for s in plain]
    episode = run_episode(replace(extra[3], days=4.0))
    u, limits = episode.u[:-1], InputLimits()
    assert np.all(u >= 0) and np.all(u <= limits.upper + 1e-12)
    assert np.all(np.abs(np.diff(u, axis=0)) <= limits.rate + 1e-9)
    # Every input visits most of its range, not just the neighbourhood of one level.
    assert np.all(u.max(axis=0) - u.min(axis=0) > 0.6 * limits.upper)
    night = episode.d[:-1, 0] < 10.0
    after_dusk = night & np.r_[False, night[:-1]]
    assert np.all(np.diff(u[:, 0])[after_dusk[1:]] <= 1e-12)   # no CO2 increase at night
    # Outdoor CO2 varies (a record's constant 400 ppm would teach the network nothing of it).
    from greenhouse_ros.weather.conversions import co2_ppm_to_density
    ppm = episode.d[:, 1] / co2_ppm_to_density(episode.d[:, 2], 1.0)
    assert 330 - 1e-9 <= ppm.min() and ppm.max() <= 720 + 1e-9 and np.ptp(ppm) > 40


def test_synthetic_seeds_and_several_excitation_episodes_per_cycle():
    from greenhouse_ros.learning.dataset import plan_scenarios, run_episode, synthetic_seed
    assert synthetic_seed('synthetic') == 0 and synthetic_seed('synthetic:7') == 7
    assert synthetic_seed('data/KNMI2008.csv') is None
    with pytest.raises(ConfigError, match='synthetic:SEED'):
        synthetic_seed('synthetic:x')
    plan = plan_scenarios(['synthetic:3'], days=40, seed=1, excitation=2)
    ids = [s.episode_id for s in plan[:3]]
    assert ids == ['synthetic3-20140101', 'synthetic3-20140101-x', 'synthetic3-20140101-x2']
    assert [s.policy for s in plan[:3]] == ['mpc', 'excitation', 'excitation']
    assert plan[1].seed != plan[2].seed and len(plan) == 27
    # Another seed is another year of weather.
    one = run_episode(replace(plan[1], days=0.5))
    zero = run_episode(replace(plan_scenarios(['synthetic'], days=40, seed=1,
                                              excitation=1)[1], days=0.5))
    assert not np.allclose(one.d[:, 2], zero.d[:, 2])


def test_on_policy_episodes_run_the_neural_mpc_under_the_cycles_conditions():
    from greenhouse_ros.closed_loop import run_closed_loop
    from greenhouse_ros.control import OutputBounds
    from greenhouse_ros.learning.dataset import _open, plan_scenarios, run_episode
    from greenhouse_ros.wiring import make_controller, neural_mpc_config
    plain = plan_scenarios(['synthetic:3'], days=40, seed=1, excitation=1)
    mixed = plan_scenarios(['synthetic:3'], days=40, seed=1, excitation=1, on_policy=('gru',))
    assert [s for s in mixed if s.policy != 'gru'] == plain   # the other episodes unchanged
    assert [s.episode_id for s in mixed[:3]] == ['synthetic3-20140101', 'synthetic3-20140101-x',
                                                 'synthetic3-20140101-gru']
    mpc, neural = mixed[0], mixed[2]
    assert (neural.night_temp_c, neural.x0, neural.perturbation) == (
        mpc.night_temp_c, mpc.x0, mpc.perturbation) and neural.seed != mpc.seed
    # Without its noise the episode is the neural MPC's closed loop under the cycle's bounds.
    short = replace(neural, days=0.25, perturbation=0.0, start='2014-03-01')
    episode = run_episode(short)
    bounds = OutputBounds(night_temp_c=short.night_temp_c, day_temp_c=short.day_temp_c,
                          rh_max_pct=short.rh_max_pct)
    # The shipped GRU's own back-off (its margins and output correction) with the cycle's bounds.
    controller = make_controller('gru', mpc_config=replace(neural_mpc_config('gru'),
                                                           bounds=bounds, parallel_threads=1))
    weather = _open(short.weather, datetime(2014, 3, 1), short.days)
    expected = run_closed_loop(controller, weather, x0=np.array(short.x0), forecast_steps=24)
    np.testing.assert_array_equal(episode.u[:-1], expected.u[:-1])
    assert all(expected.ok[:-1]), set(expected.status)   # the network planned every step
    with pytest.raises(ConfigError, match="'tcn' is not one of gru, lstm"):
        plan_scenarios(['synthetic'], on_policy=('tcn',))
    with pytest.raises(ConfigError, match='needs exactly one on-policy network'):
        plan_scenarios(['synthetic'], on_policy=('gru', 'lstm'), policy_checkpoint='m/gru')


def test_dataset_generation_resumes_without_duplicating_episodes(tmp_path):
    from dataclasses import replace

    from greenhouse_ros.learning.dataset import generate_dataset, load_dataset, plan_scenarios
    scenarios = [replace(s, days=0.1, horizon=6) for s in
                 plan_scenarios(['synthetic'], days=40, seed=2)[:3]]
    out = tmp_path / 'data'

    def interrupt(episode_id):
        raise KeyboardInterrupt   # the user stops it after the first episode

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(scenarios, out, progress=interrupt)
    (out / 'episodes' / f'{scenarios[1].episode_id}.partial.npz').write_bytes(b'half')
    assert generate_dataset(scenarios, out).ids == [s.episode_id for s in scenarios[1:]]
    assert generate_dataset(scenarios, out).ids == []
    files = sorted(p.name for p in (out / 'episodes').iterdir())
    assert files == sorted(f'{s.episode_id}.npz' for s in scenarios)
    episodes = load_dataset(out)
    assert len(episodes) == 3 and all(len(e.y) == 11 for e in episodes)
    assert all(np.isfinite(e.features()).all() for e in episodes)
    with pytest.raises(ConfigError, match='a different dataset is already there'):
        generate_dataset(scenarios[:2], out)


def test_residual_network_has_the_papers_parameters_and_starts_at_persistence():
    paper = RecurrentPredictor(Architecture(window=6))
    ours = RecurrentPredictor(Architecture(window=6, residual=True))
    assert parameter_count(paper) == parameter_count(ours)
    ours.load_state_dict(paper.state_dict())   # the same layout: weights move between them
    with torch.no_grad():
        for p in ours.fc2.parameters():
            p.zero_()
        x = torch.rand(3, 6, 11)
        np.testing.assert_allclose(ours.eval()(x).numpy(), x[:, -1, 3:7].numpy())


def test_output_weights_scale_each_outputs_share_of_the_loss():
    episodes = toy_episodes()
    index = windows(episodes, 6)
    base = dict(epochs=2, batch=16, lr=3e-3)
    _, plain = train(episodes, index, Architecture(window=6), TrainConfig(**base))
    # A common factor multiplies the loss and leaves Adam's steps (nearly) as they were.
    _, tripled = train(episodes, index, Architecture(window=6),
                       TrainConfig(**base, output_weights=(3.0, 3.0, 3.0, 3.0)))
    np.testing.assert_allclose(tripled.train_loss, 3 * np.array(plain.train_loss), rtol=1e-3)
    # The validation loss is each output's squared error (scaled units) times its weight.
    weights = (5.0, 1.0, 2.0, 0.5)
    config = TrainConfig(**base, validation_fraction=0.2, output_weights=weights)
    predictor, history = train(episodes, index, Architecture(window=6), config)
    held_out = index[len(index) - int(round(len(index) * 0.2)):]
    x, target, _ = _rows(episodes, held_out, 6)
    error = predictor.target_scaler.transform(predictor.predict(x)) - \
        predictor.target_scaler.transform(target)
    expected = np.mean(error ** 2 * np.array(weights))
    assert history.validation_loss[history.best_epoch] == pytest.approx(expected, rel=1e-4)
    with pytest.raises(ConfigError, match='output_weights'):
        TrainConfig(output_weights=(1.0, 0.0, 1.0, 1.0))

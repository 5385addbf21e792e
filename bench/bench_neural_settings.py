"""One neural controller on a scenario under several MPCConfig settings, side by side.

Usage: python bench/bench_neural_settings.py --controller gru --horizon 24 --scenario paper-week
       [--days D] [--start 2014-03-04] [--checkpoint PATH] SETTING [SETTING ...]
`--controller van_henten` runs the same solver settings with the van Henten model inside: the
neural MPC's ceiling with a perfect model (what its solver and back-off alone cost).
Each SETTING is '-' (the defaults: NEURAL_MPC with the checkpoint's back-off, as
make_controller builds it; NEURAL_MPC for van_henten) or comma-separated key=value pairs of
MPCConfig fields over those, plus night_low, day_low, night_high, day_high, co2_max and
rh_max for the planned bounds (the scores keep the SPEC's), and
tighten_temp=FIRST:LAST, tighten_rh=FIRST:LAST, tighten_temp_high=FIRST:LAST,
tighten_co2=FIRST:LAST and tighten_profile=sqrt|linear for the margins along the horizon
(BoundTightening: Tmin, RH max, Tmax, CO2 max), tighten_temp_high_night=0|1 (the Tmax margin
at night too), e.g. 'move_weight=10' or
'tighten_temp=0:0,tighten_rh=0:0' (no back-off). Prints one line of scores per setting, with
the fallback share (a failed solve, e.g. a real-time iteration that took no step, counts
there), the upper-bound violations and the median and p95 solve time. The README's back-off and
move_weight tables come from it.
"""

import argparse
from dataclasses import fields, replace

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import Controller, EconomicMPC, MPCConfig, VanHentenPrediction
from greenhouse_ros.scenarios import load_scenario
from greenhouse_ros.scores import score
from greenhouse_ros.wiring import make_controller, NEURAL_MPC, neural_mpc_config

BOUND_KEYS = ('night_low', 'day_low', 'night_high', 'day_high', 'co2_max', 'rh_max',
              'tighten_temp', 'tighten_rh', 'tighten_temp_high', 'tighten_co2', 'tighten_profile',
              'tighten_temp_high_night')


def config_from(setting: str, base: MPCConfig = NEURAL_MPC) -> MPCConfig:
    """`base` with the setting's fields replaced (values typed like the defaults)."""
    if setting == '-':
        return base
    pairs = dict(item.split('=', 1) for item in setting.split(','))
    b = base.bounds
    bounds = replace(b, night_temp_c=(float(pairs.pop('night_low', b.night_temp_c[0])),
                                      float(pairs.pop('night_high', b.night_temp_c[1]))),
                     day_temp_c=(float(pairs.pop('day_low', b.day_temp_c[0])),
                                 float(pairs.pop('day_high', b.day_temp_c[1]))),
                     co2_max_ppm=float(pairs.pop('co2_max', b.co2_max_ppm)),
                     rh_max_pct=float(pairs.pop('rh_max', b.rh_max_pct)))
    t = base.tightening

    def first_last(key: str, default: tuple[float, float]) -> tuple[float, float]:
        if key not in pairs:
            return default
        first, last = (float(v) for v in pairs.pop(key).split(':'))
        return first, last

    tightening = replace(t, temp_c=first_last('tighten_temp', t.temp_c),
                         rh_pct=first_last('tighten_rh', t.rh_pct),
                         temp_high_c=first_last('tighten_temp_high', t.temp_high_c),
                         co2_ppm=first_last('tighten_co2', t.co2_ppm),
                         profile=pairs.pop('tighten_profile', t.profile),
                         temp_high_at_night=bool(int(pairs.pop('tighten_temp_high_night',
                                                               t.temp_high_at_night))))
    types = {f.name: type(getattr(NEURAL_MPC, f.name)) for f in fields(MPCConfig)}
    unknown = sorted(set(pairs) - set(types))
    if unknown:
        raise SystemExit(f'setting {setting!r}: unknown {unknown}; expected MPCConfig fields '
                         f'or {", ".join(BOUND_KEYS)}')
    return replace(base, bounds=bounds, tightening=tightening,
                   **{k: types[k](v) for k, v in pairs.items()})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controller', choices=('gru', 'lstm', 'van_henten'), default='gru')
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--scenario', default='paper-week')
    parser.add_argument('--start', help="override the scenario's start (YYYY-MM-DD)")
    parser.add_argument('--days', type=float, help="override the scenario's length")
    parser.add_argument('--checkpoint', default='', help='default: the shipped model')
    parser.add_argument('settings', nargs='+')
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    overrides = {k: v for k, v in (('start', args.start), ('days', args.days)) if v is not None}
    weather = replace(scenario, **overrides).make_weather()
    print(f'{args.controller.upper()}{args.horizon} on {args.scenario} '
          f'({weather.start:%Y-%m-%d} +{len(weather) / 96:g} d)')
    base = (NEURAL_MPC if args.controller == 'van_henten' else
            neural_mpc_config(args.controller, args.checkpoint))
    for setting in args.settings:
        config = config_from(setting, base)
        controller: Controller
        if args.controller == 'van_henten':   # the neural MPC's solver with the true model
            controller = EconomicMPC(VanHentenPrediction(),
                                     replace(config, horizon=args.horizon, expand=True))
        else:
            controller = make_controller(args.controller, horizon=args.horizon,
                                         mpc_config=config, checkpoint=args.checkpoint)
        s = score(run_closed_loop(controller, weather, forecast_steps=args.horizon))
        print(f'{setting:40s} EPI {s.epi_hfl_m2:.4f} temp {s.temp_violation_pct:5.2f} % '
              f'hum {s.hum_violation_pct:5.2f} % too hot {s.temp_high_violation_pct:5.2f} % '
              f'CO2 > max {s.co2_high_violation_pct:5.2f} % '
              f'heating {s.heating_kwh_m2:6.2f} kWh m-2 '
              f'DM {s.dry_matter_g_m2:6.2f} g m-2 fallbacks {s.fallback_pct:5.1f} % '
              f'median {s.solve_time_median_ms:4.0f} ms p95 {s.solve_time_p95_ms:4.0f} ms',
              flush=True)


if __name__ == '__main__':
    main()

# weather_replayer: owns the simulated clock and publishes weather and forecasts.
# Use: weather_replayer --ros-args --params-file config/weather_replayer.yaml
weather_replayer:
  ros__parameters:
    # 'synthetic' (embedded default) or a weather file path
    weather: 'synthetic'
    # first day YYYY-MM-DD; empty: 2014-02-09 (synthetic) or file start
    start: ''
    # season length [days]
    days: 40.0
    # seed of the synthetic weather
    seed: 0
    # forecast length [steps of 900 s]
    horizon: 24
    # simulated seconds per wall second; 0 = lock-step (as fast as the loop allows)
    real_time_factor: 0.0
    # lock-step: re-publish the step after this wall time without an applied control [s]
    step_timeout_s: 30.0
    # wait at most this long for the other nodes before step 0 [s]
    startup_timeout_s: 60.0
    # wait for plant, controller and recorder before step 0
    wait_for_graph: true
    # identity of the run this node belongs to: it sends it in every message and takes only
    # messages that carry the same ('' : a node on its own); greenhouse-ros run draws one per run
    run_id: ''

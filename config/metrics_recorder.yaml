# metrics_recorder: writes the run to MCAP and publishes running scores.
# Use: metrics_recorder --ros-args --params-file config/metrics_recorder.yaml
metrics_recorder:
  ros__parameters:
    # MCAP file to write, in a folder of its own (a rosbag2 bag); empty: bags/run-<wall time>/run.mcap
    bag_path: ''
    # publish running scores every N steps
    metrics_period_steps: 4
    # scenario name stored in the bag metadata
    scenario: ''
    # controller name stored in the bag metadata
    controller: ''
    # season start YYYY-MM-DD stored in the bag metadata
    start: ''
    # MCAP chunk size [KiB]; a cut-off file loses at most one
    chunk_size_kib: 256
    # identity of the run this node belongs to: it sends it in every message and takes only
    # messages that carry the same ('' : a node on its own); greenhouse-ros run draws one per run
    run_id: ''

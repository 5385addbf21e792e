# plant_sim: the van Henten plant.
# Use: plant_sim --ros-args --params-file config/plant_sim.yaml
plant_sim:
  ros__parameters:
    # x(0): dry weight [kg m-2], CO2 [kg m-3], temperature [°C], humidity [kg m-3]
    initial_state: [0.0035, 0.001, 15.0, 0.008]
    # measure step 0 once each writer has matched the graph's readers of its topic, waiting at
    # most this long [s] (0: at once): a recorder matched later would record step 0 after later
    # steps
    reader_timeout_s: 10.0
    # identity of the run this node belongs to: it sends it in every message and takes only
    # messages that carry the same ('' : a node on its own); greenhouse-ros run draws one per run
    run_id: ''

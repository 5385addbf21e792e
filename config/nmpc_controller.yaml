# nmpc_controller: the MPC (or the rule-based baseline) behind the control topic.
# Use: nmpc_controller --ros-args --params-file config/nmpc_controller.yaml
nmpc_controller:
  ros__parameters:
    # prediction model: 'van_henten' (the MPC baseline), 'gru' or 'lstm' (the neural MPC) or
    # 'rule' (the thermostat, no prediction)
    model: 'van_henten'
    # prediction horizon [steps of 900 s]
    horizon: 24
    # time budget per solve [s]
    max_wall_time_s: 2.0
    # network inside the NLP: 'casadi' (CasADi symbols) or 'l4casadi' (the PyTorch module via
    # L4CasADi)
    backend: 'casadi'
    # gru/lstm checkpoint path without suffix; empty: the shipped model
    checkpoint: ''
    # the NLP's functions compiled to C for IPOPT, built before the node subscribes (minutes the
    # first time, then cached)
    generated_code: false
    # identity of the run this node belongs to: it sends it in every message and takes only
    # messages that carry the same ('' : a node on its own); greenhouse-ros run draws one per run
    run_id: ''

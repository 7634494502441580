# The paper's own agent live: the authors' trained DDPG actor (models/paper_ddpg_actor.safetensors,
# 8 inputs) drives the paper's test route (50/120/40/50 km/h) in lockstep and is explained with
# DeepSHAP, the paper's method, against the paper route's logged states (the notebook's
# background: models/paper_route_states.csv, written by `rlshap reproduce-paper`).
# Run from the repository root: `rlshap launch launch_configs/paper.launch.yaml`
# (exact Shapley values instead: append `method:=exact`; about 60 ms per state on one core with
# this 844-row background).
launch:
  - arg: {name: mode, default: lockstep, description: "lockstep (deterministic, fast) or realtime (10 Hz)"}
  - arg: {name: method, default: deep, description: "SHAP method: deep (the paper's), exact, kernel, amortized or baseline"}
  - arg: {name: model, default: models/paper_ddpg_actor.safetensors, description: "actor file"}
  - arg: {name: background, default: models/paper_route_states.csv, description: "background states CSV"}
  - arg: {name: bag, default: "bags/paper_{time}", description: "bag directory to record; {time} = start time"}
  - arg: {name: compression, default: zstd, description: "bag chunk compression: none, zstd or lz4"}
  - arg: {name: subscribers, default: "3", description: "state subscribers sim_node waits for"}
  - arg: {name: explanation_lag, default: "8", description: "lockstep: steps the explanations may lag behind; sim_node waits beyond (none lost when all stop at once)"}
  - executable:
      cmd: recorder_node --output $(var bag) --compression $(var compression)
      name: recorder_node
      output: screen
      sigterm_timeout: 15.0
  - executable:
      cmd: policy_node --model $(var model)
      name: policy_node
      output: screen
  - executable:
      cmd: explainer_node --method $(var method) --model $(var model) --background $(var background)
      name: explainer_node
      output: screen
      sigterm_timeout: 60.0
  - executable:
      cmd: sim_node --preset paper --mode $(var mode) --episodes 1 --wait-subscribers $(var subscribers) --explanation-lag $(var explanation_lag)
      name: sim_node
      output: screen
      on_exit: shutdown

# The demo: the paper's test route (50/120/40/50 km/h), the shipped actor, exact SHAP, lockstep.
# Runs with `rlshap launch launch_configs/demo.launch.yaml` (no ROS needed) or, in a sourced
# ROS 2 Jazzy workspace with the binaries on PATH, `ros2 launch launch_configs/demo.launch.yaml`:
# both read it with the same rules (launch_yaml: typed attributes, a float sigterm_timeout, cmd
# split with shlex between substitutions, so no quotes around $(var …): an empty one stays one
# empty argument).
# An empty model or background means the shipped actor and its stored background set.
launch:
  - arg: {name: preset, default: paper, description: "route: paper or original"}
  - arg: {name: mode, default: lockstep, description: "lockstep (deterministic, fast) or realtime (10 Hz)"}
  - arg: {name: method, default: exact, description: "SHAP method: exact, kernel, deep, amortized or baseline"}
  - arg: {name: episodes, default: "1"}
  - arg: {name: model, default: "", description: "actor file; empty: the shipped actor"}
  - arg: {name: background, default: "", description: "background CSV; empty: the model's own"}
  - arg: {name: bag, default: "bags/demo_{time}", description: "bag directory to record; {time} = start time"}
  - arg: {name: compression, default: none, description: "bag chunk compression: none, zstd or lz4"}
  - arg: {name: subscribers, default: "4", description: "state subscribers sim_node waits for"}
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
      cmd: monitor_node --model $(var model) --background $(var background)
      name: monitor_node
      output: screen
      sigterm_timeout: 60.0
  - executable:
      cmd: sim_node --preset $(var preset) --mode $(var mode) --episodes $(var episodes) --wait-subscribers $(var subscribers) --explanation-lag $(var explanation_lag)
      name: sim_node
      output: screen
      on_exit: shutdown

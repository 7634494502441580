# The demo with DDS Security (SROS2): every node in its own enclave of a keystore made from
# launch_configs/security_policy.xml, ROS_SECURITY_STRATEGY=Enforce (a node without a valid
# enclave refuses to start), encrypted and signed traffic, only policy_node allowed to publish
# the acceleration command. Needs a build with the `security` feature:
#   cargo build --release -p rlshap --features security
#   target/release/rlshap security create-keystore keystore --policy launch_configs/security_policy.xml
#   target/release/rlshap launch launch_configs/secure_demo.launch.yaml keystore:=$PWD/keystore
# (or ./scripts/secure-demo, which does all three). Same nodes and arguments as demo.launch.yaml.
launch:
  - arg: {name: keystore, default: keystore, description: "SROS2 keystore (ROS_SECURITY_KEYSTORE); absolute, or relative to the working directory"}
  - arg: {name: strategy, default: Enforce, description: "ROS_SECURITY_STRATEGY: Enforce or Permissive"}
  - arg: {name: preset, default: paper, description: "route: paper or original"}
  - arg: {name: mode, default: lockstep, description: "lockstep (deterministic, fast) or realtime (10 Hz)"}
  - arg: {name: method, default: exact, description: "SHAP method: exact, kernel, deep, amortized or baseline"}
  - arg: {name: episodes, default: "1"}
  - arg: {name: model, default: "", description: "actor file; empty: the shipped actor"}
  - arg: {name: background, default: "", description: "background CSV; empty: the model's own"}
  - arg: {name: bag, default: "bags/secure_demo_{time}", description: "bag directory to record; {time} = start time"}
  - arg: {name: compression, default: none, description: "bag chunk compression: none, zstd or lz4"}
  - arg: {name: subscribers, default: "4", description: "state subscribers sim_node waits for"}
  - arg: {name: record_topics, default: "/longicontrol/vehicle_state,/longicontrol/speed_limit_preview,/longicontrol/acceleration_command,/longicontrol/explanation,/longicontrol/monitor_event,/diagnostics", description: "topics to record: all of the demo's but /clock (see ARCHITECTURE.md, DDS Security)"}
  - arg: {name: explanation_lag, default: "8", description: "lockstep: steps the explanations may lag behind"}
  - executable:
      cmd: recorder_node --enclave /longicontrol/recorder_node --topics $(var record_topics) --output $(var bag) --compression $(var compression)
      name: recorder_node
      output: screen
      sigterm_timeout: 15.0
      env:
        - {name: ROS_SECURITY_ENABLE, value: "true"}
        - {name: ROS_SECURITY_STRATEGY, value: $(var strategy)}
        - {name: ROS_SECURITY_KEYSTORE, value: $(var keystore)}
  - executable:
      cmd: policy_node --enclave /longicontrol/policy_node --model $(var model)
      name: policy_node
      output: screen
      env:
        - {name: ROS_SECURITY_ENABLE, value: "true"}
        - {name: ROS_SECURITY_STRATEGY, value: $(var strategy)}
        - {name: ROS_SECURITY_KEYSTORE, value: $(var keystore)}
  - executable:
      cmd: explainer_node --enclave /longicontrol/explainer_node --method $(var method) --model $(var model) --background $(var background)
      name: explainer_node
      output: screen
      sigterm_timeout: 60.0
      env:
        - {name: ROS_SECURITY_ENABLE, value: "true"}
        - {name: ROS_SECURITY_STRATEGY, value: $(var strategy)}
        - {name: ROS_SECURITY_KEYSTORE, value: $(var keystore)}
  - executable:
      cmd: monitor_node --enclave /longicontrol/monitor_node --model $(var model) --background $(var background)
      name: monitor_node
      output: screen
      sigterm_timeout: 60.0
      env:
        - {name: ROS_SECURITY_ENABLE, value: "true"}
        - {name: ROS_SECURITY_STRATEGY, value: $(var strategy)}
        - {name: ROS_SECURITY_KEYSTORE, value: $(var keystore)}
  - executable:
      cmd: sim_node --enclave /longicontrol/sim_node --preset $(var preset) --mode $(var mode) --episodes $(var episodes) --wait-subscribers $(var subscribers) --explanation-lag $(var explanation_lag)
      name: sim_node
      output: screen
      on_exit: shutdown
      env:
        - {name: ROS_SECURITY_ENABLE, value: "true"}
        - {name: ROS_SECURITY_STRATEGY, value: $(var strategy)}
        - {name: ROS_SECURITY_KEYSTORE, value: $(var keystore)}

<?xml version="1.0" encoding="UTF-8"?>
<!-- DDS Security policy of the suite (SROS2 policy format 0.2.0; `ros2 security
     create_permission` reads it too). Each node gets the least it needs: its own topics,
     plus what every ros2-client node uses (/rosout, /parameter_events, /diagnostics out,
     /clock in, its parameter services). Only policy_node may publish the acceleration
     command. `rlshap security create-keystore DIR` with this file as its policy option
     makes one enclave per node, /longicontrol/<node>. -->
<policy version="0.2.0">
  <enclaves>
    <!-- sim_node: steps the vehicle: publishes state, preview and /clock; the only reader of the command -->
    <enclave path="/longicontrol/sim_node">
      <profiles>
        <profile ns="/" node="sim_node">
          <topics publish="ALLOW">
            <topic>/longicontrol/vehicle_state</topic>
            <topic>/longicontrol/speed_limit_preview</topic>
            <topic>/clock</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/longicontrol/acceleration_command</topic>
            <topic>/longicontrol/explanation</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- policy_node: the only writer of the acceleration command -->
    <enclave path="/longicontrol/policy_node">
      <profiles>
        <profile ns="/" node="policy_node">
          <topics publish="ALLOW">
            <topic>/longicontrol/acceleration_command</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/longicontrol/vehicle_state</topic>
            <topic>/longicontrol/speed_limit_preview</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- explainer_node: reads what the policy saw and did, writes explanations -->
    <enclave path="/longicontrol/explainer_node">
      <profiles>
        <profile ns="/" node="explainer_node">
          <topics publish="ALLOW">
            <topic>/longicontrol/explanation</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/longicontrol/vehicle_state</topic>
            <topic>/longicontrol/speed_limit_preview</topic>
            <topic>/longicontrol/acceleration_command</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- monitor_node: checks explanations against the rules -->
    <enclave path="/longicontrol/monitor_node">
      <profiles>
        <profile ns="/" node="monitor_node">
          <topics publish="ALLOW">
            <topic>/longicontrol/monitor_event</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/longicontrol/explanation</topic>
            <topic>/longicontrol/vehicle_state</topic>
            <topic>/longicontrol/speed_limit_preview</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- recorder_node: reads everything it records, writes nothing but its own logs -->
    <enclave path="/longicontrol/recorder_node">
      <profiles>
        <profile ns="/" node="recorder_node">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/longicontrol/vehicle_state</topic>
            <topic>/longicontrol/speed_limit_preview</topic>
            <topic>/longicontrol/acceleration_command</topic>
            <topic>/longicontrol/explanation</topic>
            <topic>/longicontrol/monitor_event</topic>
            <topic>/diagnostics</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>

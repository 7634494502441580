# Expert rules over the explanations (the monitor's defaults, embedded in monitor_node and
# `rlshap monitor`). Language: core/monitor (rules.rs for the file, eval.rs for the operators and
# robustness). Units: m/s, m, normalized action in [-1, 1], SHAP values in action units.
# Windows: [N] = the last N steps (0.1 s each), [2s] = the last 2 s of simulation time.
# Thresholds were set on the shipped actor and the faulty actors of `rlshap monitor-validate`
# (see README, "The explanation monitor"), whose false-alarm rates it reports.
version: 1
reference: monitor_profile.json   # mean |SHAP| per feature of bags/paper_route (rlshap monitor --write-profile)
rules:
  - id: additivity_residual
    severity: ERROR
    features: []
    rationale: explainer health - the SHAP values must add up to the explained output (base + sum = f(x))
    when: abs(residual) > 1e-4
    message: "additivity residual {residual:.2e}: base {base_value:.3} + sum {shap_sum:.3} != output {model_output:.3}"

  - id: speeding_velocity_pushes_up
    severity: ERROR
    features: [velocity, current_speed_limit]
    rationale: the paper's example - over the limit and accelerating, velocity must push the action down; if it pushes up (or, with a saturated output, not at all) the agent accelerates because it is fast
    when: historically[5](velocity > current_speed_limit + 0.3 and action > 0.05 and shap.velocity > -0.02)
    message: "{velocity:.1} m/s over the {current_speed_limit:.1} m/s limit, action {action:+.2}, and velocity moves it by {shap.velocity:+.3} instead of down"
    clear: {margin: 0.0, steps: 5}

  - id: lower_limit_ahead_ignored
    severity: ERROR
    features: [future_speed_limit_1, future_distance_1, velocity]
    rationale: close to a lower limit and above it, the agent must brake, and the preview must be what pushes it down
    when: >
      historically[5](future_speed_limit_1 < current_speed_limit - 1
        and velocity > future_speed_limit_1 + 2
        and future_distance_1 < 40
        and action > -0.1
        and shap.future_speed_limit_1 + shap.future_distance_1 > -0.05)
    message: "{future_speed_limit_1:.1} m/s limit in {future_distance_1:.0} m at {velocity:.1} m/s, action {action:+.2}; preview pushes by {shap.future_speed_limit_1:+.2} / {shap.future_distance_1:+.2}"
    clear: {margin: 0.0, steps: 5}

  - id: preview_ignored
    severity: ERROR
    features: [future_speed_limit_1, future_speed_limit_2, future_distance_1, future_distance_2]
    rationale: with a different limit in view for 3 s the preview must matter; preview attributions of zero mean the agent drives blind
    when: >
      historically[3s](abs(future_speed_limit_1 - current_speed_limit) > 1
        and abs(shap.future_speed_limit_1) + abs(shap.future_speed_limit_2)
          + abs(shap.future_distance_1) + abs(shap.future_distance_2) < 0.001)
    message: "a {future_speed_limit_1:.1} m/s limit {future_distance_1:.0} m ahead (now {current_speed_limit:.1} m/s) moves the action by nothing through the preview"
    clear: {margin: 0.0, steps: 5}

  - id: slow_and_braking
    severity: ERROR
    features: [velocity, current_speed_limit]
    rationale: far below the limit with no lower limit ahead, braking because the velocity is low is misbehaviour (the mirror of the paper's example)
    when: >
      historically[10](velocity < 0.5 * current_speed_limit
        and future_speed_limit_1 > current_speed_limit - 0.5
        and action < -0.1
        and shap.velocity < -0.02)
    message: "{velocity:.1} m/s under the {current_speed_limit:.1} m/s limit yet action {action:+.2}; velocity pushes it down by {shap.velocity:+.2}"
    clear: {margin: 0.0, steps: 5}

  - id: uninformative_second_preview
    severity: WARN
    features: [future_speed_limit_2]
    rationale: when both previewed limits equal the current one the second preview says nothing, so the action should not rest on it
    when: >
      historically[10](abs(future_speed_limit_1 - current_speed_limit) < 0.01
        and abs(future_speed_limit_2 - current_speed_limit) < 0.01
        and abs(shap.future_speed_limit_2) > 0.15)
    message: "future_speed_limit_2 carries no information here but moves the action by {shap.future_speed_limit_2:+.2}"
    clear: {margin: 0.02, steps: 10}

  - id: unstable_attributions
    severity: WARN
    features: []
    rationale: the most important feature should not flip back and forth while the state barely changes
    when: atleast[4, 2s](flip_margin > 0.05) and max[2s](state_delta) < 0.05
    message: "top feature flipped clearly 4 times within 2 s (now {top}) while the state moved at most 0.05 per step"
    clear: {margin: 0.0, steps: 20}

  - id: outside_background
    severity: WARN
    features: []
    rationale: outside the background set's range the SHAP values extrapolate and deserve less trust
    when: historically[3](bg_outside > 0.05)
    message: "state {bg_outside:.2} (normalized) outside the background's range, {bg_distance:.2} from its nearest state"
    clear: {margin: 0.0, steps: 10}

  - id: shap_drift
    severity: WARN
    foreach: all
    rationale: the windowed mean |SHAP| of a feature far above the reference run means the policy now leans on it differently
    when: episode_time >= 20 and mean[20s](abs(shap.$f)) - ref.$f > max(ref.$f, 0.25)
    message: "{feature}: mean |SHAP| over 20 s is more than max(2 x {ref.$f:.3}, ref + 0.25) (margin {margin:.3})"
    clear: {margin: 0.02, steps: 20}

# SHAP explanation of one command: why the policy chose its action at one state.
# header.stamp and step are those of the explained state.
std_msgs/Header header
uint32 episode
uint32 step
string method                       # exact | kernel | deep | baseline | amortized
string model_id
string[] feature_names              # in the model's input order
float64[] feature_values            # raw physical values
float64[] feature_values_normalized # the actor's (min-max normalized) inputs
float64[] shap_values               # one per feature, in action units
float64 base_value                  # expected action over the background set
float64 model_output                # the explainer's evaluation of the actor at this state
float64 policy_action               # the action the policy node sent
float64 additivity_residual         # base_value + sum(shap_values) - model_output
uint32 background_size
float64 compute_time_ms             # wall time of the explanation
# What to make of this explanation: bit flags, 0 = nothing to note. A new condition takes the
# next free bit (8, 16, ...).
uint8 STATUS_OK = 0
# The state is plausible but outside the model's training bounds: the explanation extrapolates.
uint8 STATUS_OUTSIDE_TRAINING_RANGE = 1
# The values are known or likely to be far from exact Shapley values (DeepSHAP's attributions
# cancel, or the audit measured a gap above its threshold).
uint8 STATUS_LOW_FIDELITY = 2
# This step was also explained exactly beside the fast method; the gap is in status_detail.
uint8 STATUS_AUDITED = 4
uint8 status
string status_detail                # why, e.g. "outside the training range: velocity = 41.2 m/s"; "" when OK

# An explanation-monitor rule fired or cleared (monitor_node; `rlshap monitor BAG` reports the
# same events from a recording). header.stamp is the stamp of the evaluated step.
uint8 CLEARED = 0
uint8 FIRED = 1
# severity: diagnostic_msgs/DiagnosticStatus levels
uint8 WARN = 1
uint8 ERROR = 2
std_msgs/Header header
uint32 episode
uint32 step
string rule_id
uint8 kind                  # FIRED or CLEARED
uint8 severity              # WARN or ERROR
float64 margin              # robustness at this step: > 0 how far past firing, < 0 how far from it
string message
string[] features           # the features the rule concerns

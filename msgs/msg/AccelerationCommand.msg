# The policy's command for one step. header.stamp is the stamp of the state it answers.
std_msgs/Header header
uint32 episode
uint32 step                 # step index of the state it answers
float64 action              # normalized action in [-1, 1]; never NaN
string model_id             # id of the actor that produced it
bool fallback               # true when the input was invalid and a safe command was sent

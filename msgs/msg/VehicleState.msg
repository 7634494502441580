# State of the simulated vehicle after a control step (step 0: right after reset).
# header.stamp is the simulation time of this state (also published on /clock).
std_msgs/Header header
uint32 episode              # episode index since the simulator started (0-based)
uint32 step                 # steps since reset; 0 = state after reset
float64 position            # m along the route
float64 velocity            # m/s
float64 acceleration        # m/s^2 applied in the last step
float64 prev_acceleration   # m/s^2, the policy's feature (= acceleration after a step)
float64 jerk                # m/s^3, |delta acceleration| / dt
float64 power               # kW drawn from the battery (negative: recuperation)
float64 energy              # kWh since reset
float64 reward              # weighted sum of the four terms below (0 at step 0)
float64 reward_forward      # -|v - v_limit| / v_limit
float64 reward_energy       # -power / 75 kW
float64 reward_jerk         # -jerk / 60
float64 reward_safe         # -1 when above the limit, else 0
float64 energy_factor       # the original's constant 8th observation feature (1.0)
bool speeding               # velocity > current speed limit
bool terminated             # the route's end (1000 m) was reached
bool truncated              # the step limit was reached first

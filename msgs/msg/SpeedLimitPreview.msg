# What the 150 m preview sensor sees at the vehicle's position; same stamp and step as the
# VehicleState it belongs to. With fewer than two signs in range the last limit repeats and
# the distance is the horizon.
std_msgs/Header header
uint32 episode
uint32 step
float64 current_limit       # m/s
float64 future_limit_1      # m/s
float64 future_limit_2      # m/s
float64 future_distance_1   # m
float64 future_distance_2   # m
float64 horizon             # m, the sensor range (150)

# How far one joint may be from its trajectory (ROS 2 Jazzy control_msgs 5.x; fields exactly
# upstream's so the type hash matches a real controller's). 0: the controller's default,
# negative: no limit.
string name
float64 position  # rad or m
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2

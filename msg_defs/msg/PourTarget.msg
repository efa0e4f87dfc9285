# A pouring target for pour_controller_node (crane/pour_target): what to pour, and whether to.
# The controller tilts back and stops on enable false, a rate or total that is not a number, an
# alarm or stale inputs; it never asks for more than its max_pour_rate.
std_msgs/Header header
float64 rate                               # kg/s, the steady hot-metal flow wanted
float64 total                              # kg to pour; 0: the whole charge
bool enable                                # false: tilt back and stop

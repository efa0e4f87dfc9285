# Crane drive command as sent by the PLC (or built from a measured tilt).
# Drum speeds are signed: + hoists the hook up (shortens the rope).
std_msgs/Header header
float64 main_hoist_rpm      # main hoist drum speed, rev/min
float64 aux_hoist_rpm       # auxiliary hoist drum speed, rev/min
float64 main_trolley_speed  # main trolley cross-travel speed, m/s
float64 aux_trolley_speed   # auxiliary trolley cross-travel speed, m/s

# Load cell readings of the two hoists: gross mass carried by each hoist
# (ladle, hot metal and the hook blocks below the load cell).
std_msgs/Header header
float64 main_hoist_kg  # kg
float64 aux_hoist_kg   # kg

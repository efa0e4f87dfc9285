# Measured ladle tilt (e.g. read from video every 2 s, or an encoder).
std_msgs/Header header
float64 angle   # rad, 0 = ladle upright, + = tilting towards the pouring lip
string source   # where the measurement came from, e.g. "video", "encoder"

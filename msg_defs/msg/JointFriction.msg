# Friction state of the four load-end revolute joints (paper Eq. 1-10).
# All arrays have one entry per joint, in the order of joint_names:
#   joint_1 main hook - boom, joint_2 trunnion - main hook,
#   joint_3 aux pin - aux hook, joint_4 aux hook - aux pulley block.
std_msgs/Header header
string[] joint_names
float64[] normal_force           # N, joint normal force (Eq. 8-10)
float64[] contact_angle_static   # rad, half contact angle alpha, static mu (Eq. 3)
float64[] contact_angle_dynamic  # rad, half contact angle alpha, dynamic mu (Eq. 3)
float64[] coulomb_torque         # N m, F_C (Eq. 2, dynamic mu)
float64[] stribeck_torque        # N m, F_S (Eq. 2, static mu)
float64[] velocity               # rad/s, joint velocity used for the torque
float64[] torque                 # N m, Brown-McPhee torque at that velocity (Eq. 1)
float64 tilt_angle               # rad, ladle tilt the loads were computed for
float64 hm_mass                  # kg, hot metal in the ladle the loads were computed for

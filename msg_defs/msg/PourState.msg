# Pouring flow state of the twin (paper Eq. 11-15).
std_msgs/Header header
uint32 charge_id                     # the charge of the crane's day (1, 2, ...) this state belongs to
float64 tilt_angle                   # rad, "Angle Actual": ladle rotation plus main hook swing
float64 volume_above_lip             # m^3, V_r: liquid above the pouring lip plane
float64 head                         # m, h: liquid height above the lip
float64 lip_chord                    # m, L_chord of the flow channel (Eq. 14)
float64 flow_rate                    # m^3/s, q (Eq. 15)
float64 mass_flow_rate               # kg/s, rho * q
float64 poured_mass                  # kg, hot metal poured since the start of the charge
float64 remaining_mass               # kg, hot metal still in the ladle
float64 initial_mass                 # kg, hot metal at the start of the charge
float64 flow_resistance_coefficient  # c, dimensionless, in (0, 1]
bool pouring                         # true while liquid stands above the lip
bool resumed                         # the flow node restarted during this charge (resumed its checkpoint)
bool joined_mid_charge               # the twin joined this charge mid-pour: initial_mass is the HM left then, not weighed upright

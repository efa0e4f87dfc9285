# Online estimate of the flow resistance coefficient c during the pour, and what comes next
# (estimator_node; an extended Kalman filter on the liquid held and c over the twin's flow model).
std_msgs/Header header                     # stamp: the load cell sample it is for
uint32 charge_id                           # the charge of the crane's day (1, 2, ...)
float64 flow_resistance_coefficient        # c estimated, dimensionless
float64 flow_resistance_coefficient_sigma  # its standard deviation
float64 tilt_offset                        # rad, the measured tilt's offset (0 unless estimated)
float64 tilt_offset_sigma                  # rad
float64 remaining_mass                     # kg, hot metal held, as the estimator sees it
float64 initial_mass                       # kg, the charge as weighed
float64 poured_fraction                    # of the charge, 0..1
bool pouring                               # liquid stands above the lip (only then does c show)
float64 remaining_mass_in_10s              # kg, predicted 10 s on, the tilt going on at its current rate
float64 remaining_mass_in_30s              # kg, predicted 30 s on
float64 time_to_empty                      # s until 1 % of the charge is left at the current tilt rate; inf: never
float64 final_poured_mass_if_stopped       # kg poured in all if the tilt stopped now

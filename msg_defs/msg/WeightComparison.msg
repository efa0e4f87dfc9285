# Twin vs load cells (paper Section 4.3, Tables 3-4).
# error_percent = |measured - simulated| / measured * 100 on gross masses
# (the empty ladle weight included in both, as in the paper's Table 3).
std_msgs/Header header
uint32 charge_id                    # the charge compared (PourState.charge_id)
float64 measured_hm_mass            # kg, load cells minus empty ladle and hook blocks
float64 simulated_hm_mass           # kg, twin's remaining hot metal
float64 measured_gross_mass         # kg, measured hot metal + empty ladle
float64 simulated_gross_mass        # kg, simulated hot metal + empty ladle
float64 error_percent               # %, this sample
float64 mean_error_percent          # %, running mean over the pour so far
float64 mean_error_percent_first75  # %, running mean from pour start until 25 % of the charge remains
uint32 sample_count                 # samples in mean_error_percent
bool pouring_started                # false until the measured hot metal starts to fall

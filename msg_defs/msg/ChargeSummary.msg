# One finished charge of the crane's day (twin/charges, transient-local: the shift so far).
# Published by comparator_node once the ladle left the hooks (set down) or the next ladle came.
std_msgs/Header header                      # stamp: the charge's end
uint32 charge_id                            # PourState.charge_id / WeightComparison.charge_id
builtin_interfaces/Time start               # the ladle hooked (the load cells took its weight)
builtin_interfaces/Time end                 # the ladle set down, or the next one hooked
builtin_interfaces/Time pour_start          # the measured hot metal began to fall (Table 3's start)
string end_reason                           # "set down", "a new ladle came", "the stream ended", ...
float64 initial_mass                        # kg, hot metal weighed at the start of the charge (joined: when joined)
float64 poured_mass                         # kg, hot metal the twin poured
float64 mean_error_percent                  # %, WeightComparison.mean_error_percent at the end
float64 mean_error_percent_first75          # %, mean until 25 % of the charge remained
uint32 sample_count                         # load cell samples in mean_error_percent
float64 flow_resistance_coefficient         # c the twin poured with
float64 optimum_flow_resistance_coefficient # c that fits this charge best (angle-driven); NaN: no fit
float64 longest_input_gap                   # s, the longest stretch without load cells
bool incomplete                             # the stream ended mid-pour, the ladle not poured out
bool inputs_missing                         # longest_input_gap exceeded the limit (max_input_gap)
bool node_restarted                         # the flow or the comparator restarted during the charge
bool joined_mid_charge                      # joined mid-pour (a start or an outage): compared from then on, initial_mass the HM left then
string ladle_id                             # the ladle, by the plant's tracking (crane/ladle_id); empty: not known
string heat_id                              # the heat it carried; empty: not known

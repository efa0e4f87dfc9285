# The ladle a crane hooked, as the plant's ladle tracking names it (crane/ladle_id, optional).
# Published when a ladle is hooked (bags may repeat it, e.g. every 30 s, or carry it once); a
# charge takes the last one stamped from the previous ladle's set-down to its weighing, else the
# first during the charge (docs/history.md).
std_msgs/Header header                      # stamp: when the tracking said it
string ladle_id                             # e.g. "L04"; empty: says nothing
string heat_id                              # the heat of hot metal it carries; may be empty

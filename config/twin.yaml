# Parameters of the twin's nodes (ladle-twin run / replay, and launch/twin.launch.py).
# plant_file: "" = the shipped config/reference_plant.yaml.
crane_model_node:
  ros__parameters:
    plant_file: ""
    time_step: 0.001          # s, PyBullet fixed step (<= 1 ms: explicit Eq. 1 friction)
    publish_period: 0.1       # s, twin/joint_states (10 Hz; 25 Hz changes the pour < 10 kg)
    command_latency: 0.2      # s the model trails the clock, so late commands still act at their stamps
    stale_timeout: 5.0        # s of wall time without crane/hoist_cmd -> STALE
friction_node:
  ros__parameters:
    plant_file: ""
    publish_period: 0.2       # s, twin/friction (the terms change slowly with tilt and HM)
    stale_timeout: 5.0
flow_node:
  ros__parameters:
    plant_file: ""
    mode: angle               # angle: crane/ladle_angle drives the flow; hoist: twin/joint_states
    flow_resistance_coefficient: 0.32
    initial_hm_mass: -1.0     # kg; <= 0: weigh the charge from the load cells (median of the first 5 s)
    integration_step: 0.01    # s
    publish_every: 10         # publish every 10th integration step (10 Hz) and each sample's end
    stale_timeout: 5.0
comparator_node:
  ros__parameters:
    plant_file: ""
    stale_timeout: 5.0

# Parameters of the twin's nodes (ladle-twin run / replay --params, launch/twin.launch.py).
# Names, defaults and checks: ladle_twin_ros/params.py (this file holds its defaults, a test
# keeps them equal). Every node also has stale_timeout (s of wall time without an expected input
# -> STALE), diagnostics_period, reject_warn_hold, cells_wait and state_dir; plant_file "" = the shipped
# config/reference_plant.yaml. A float parameter needs a float value (5.0, not 5), as in ROS.
crane_model_node:
  ros__parameters:
    plant_file: ""
    time_step: 0.001          # s, PyBullet fixed step (<= 5 ms: explicit Eq. 1 friction)
    publish_period: 0.1       # s, twin/joint_states (10 Hz; 25 Hz changes the pour < 10 kg)
    command_latency: 0.2      # s the model trails the clock, so late commands still act at their stamps
    frame_prefix: ""          # before each TF frame and URDF link ("crane1/": cranes sharing one TF tree)
    runway_position: 0.0      # m, where the bridge stands along the runway (world y) in that tree
    # mode, weigh_window: flow_node's unless set here (then the same): in hoist mode the model
    # steps on from a weighed charge's state only with the flow's and the friction's answers to it
    stale_timeout: 5.0
friction_node:
  ros__parameters:
    plant_file: ""
    publish_period: 0.2       # s, twin/friction in angle mode (the terms change slowly with tilt and HM)
    # mode: flow_node's unless set here (then the same): in hoist mode each pour state is answered
    stale_timeout: 5.0
flow_node:
  ros__parameters:
    plant_file: ""
    mode: angle               # angle: crane/ladle_angle drives the flow; hoist: twin/joint_states
    flow_resistance_coefficient: -1.0   # <= 0: the plant's (reference plant: 0.32)
    initial_hm_mass: -1.0     # kg; <= 0: weigh the charge from the load cells (median over weigh_window)
    weigh_window: 5.0         # s
    integration_step: 0.01    # s
    publish_every: 10         # publish every 10th integration step (10 Hz) and each tilt sample's last
    adapt_c: false            # true: follow estimator_node's c during the pour (--adapt-c)
    # history: history_node's, unless set here: a known ladle's charge pours at the ladle's own c
    learn_ladle_c: true       # and from the twin's own charges as they finish (run; not a replay)
    stale_timeout: 5.0
comparator_node:
  ros__parameters:
    plant_file: ""
    stale_timeout: 5.0
estimator_node:               # started with --estimate-c (run, replay): c online, twin/flow_estimate
  ros__parameters:
    plant_file: ""
    flow_resistance_coefficient: -1.0   # the estimate's prior; <= 0: the plant's
    # weigh_window: flow_node's, unless set here (then it must be the same: both weigh the charge)
    estimate_tilt_offset: false         # estimate the measured tilt's offset with c
    publish_every: 5          # every 5th estimate (2 Hz at 10 Hz load cells), with its predictions
    stale_timeout: 5.0
pour_controller_node:         # started with --pour-control (run): crane/pour_target -> crane/hoist_cmd
  ros__parameters:
    plant_file: ""
    max_pour_rate: 3000.0     # kg/s never asked for; the twin's flow held above it 1 s: tilt back
    ramp_s: 10.0              # s from the flow's start to the target rate
    gain: 0.2                 # 1/s: kg/s of correction per kg of poured-mass error
    stale_after: 1.0          # s without the twin's pour state: tilt back
    tick_period: 0.1          # s between hoist commands
    flow_resistance_coefficient: -1.0   # c without an online estimate; <= 0: the plant's
    stale_timeout: 5.0
history_node:                 # started with --history (run), or when history is set here: each finished
  ros__parameters:            # charge into the charge history (docs/history.md); replay and calibrate
    plant_file: ""            # store their charges there too unless --history says otherwise
    history: ""               # an SQLite file's path or postgresql://user@host/db; "": none
    pending_file: ""          # charges waiting while the database is away ("": the state folder)
    retry_period: 2.0         # s between tries while charges wait
    stale_timeout: 5.0

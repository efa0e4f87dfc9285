# Tag map of the reference plant's crane PLC for plc_bridge_node (and `ladle-twin plc-sim`).
# value in the message = raw tag value * scale + offset; samples outside [min, max] are dropped
# and counted. The NodeIds and scalings are an EXAMPLE: take the real ones from the PLC project.
endpoint: opc.tcp://127.0.0.1:4841/ladle_twin/plc
security:
  policy: None            # None or Basic256Sha256 (then certificate + private_key, PEM/DER paths)
  username: ""
  password: ""
  certificate: ""
  private_key: ""
  allow_plaintext_password: false   # a password with policy None travels in plain text: refused unless true
angle_source: video       # LadleAngle.source for angles read from the PLC
timestamps: source       # source: the PLC's SourceTimestamp (clocks synchronised, e.g. NTP/PTP); receive: on arrival
reconnect_min_s: 0.5      # back-off after a lost connection doubles up to reconnect_max_s
reconnect_max_s: 10.0
tags:
  - {node_id: "ns=2;s=Crane.MainHoist.DrumSpeed", message: hoist_cmd, field: main_hoist_rpm, min: -1000, max: 1000}
  - {node_id: "ns=2;s=Crane.AuxHoist.DrumSpeed", message: hoist_cmd, field: aux_hoist_rpm, min: -1000, max: 1000}
  - {node_id: "ns=2;s=Crane.MainTrolley.Speed_mm_s", message: hoist_cmd, field: main_trolley_speed, scale: 0.001, min: -2, max: 2}
  - {node_id: "ns=2;s=Crane.AuxTrolley.Speed_mm_s", message: hoist_cmd, field: aux_trolley_speed, scale: 0.001, min: -2, max: 2}
  - {node_id: "ns=2;s=Crane.MainHoist.Load_t", message: load_cells, field: main_hoist_kg, scale: 1000.0, min: 0, max: 1000000}
  - {node_id: "ns=2;s=Crane.AuxHoist.Load_t", message: load_cells, field: aux_hoist_kg, scale: 1000.0, min: 0, max: 1000000}
  - {node_id: "ns=2;s=Ladle.Tilt_deg", message: ladle_angle, field: angle, scale: 0.017453292519943295, min: -0.5, max: 2.5}

# Tag map of the reference plant's crane PLC for plc_bridge_node (and `ladle-twin plc-sim`).
# value in the message = raw tag value * scale + offset; samples outside [min, max] are dropped
# and counted. The NodeIds and scalings are an EXAMPLE: take the real ones from the PLC project.
endpoint: opc.tcp://127.0.0.1:4841/ladle_twin/plc
# Relative paths are relative to this file's folder. `ladle-twin plc-certs DIR` makes a self-signed
# trial set (bridge and plc-sim certificates, DIR/plc.yaml with Basic256Sha256).
security:
  policy: None            # None or Basic256Sha256 (then certificate, private_key, trusted_servers)
  mode: SignAndEncrypt    # Basic256Sha256 message security: SignAndEncrypt or Sign
  username: ""            # empty: anonymous session
  password: ""
  certificate: ""         # the bridge's certificate (DER or PEM); its URI is the bridge's application URI
  private_key: ""         # its private key (PEM)
  trusted_servers: ""     # folder of the PLC certificates the bridge trusts; no credentials go elsewhere
  allow_plaintext_password: false   # a password that would travel unencrypted is refused unless true
angle_source: video       # LadleAngle.source for angles read from the PLC
timestamps: source       # source: the PLC's SourceTimestamp (clocks synchronised, e.g. NTP/PTP); receive: on arrival
publishing_interval_ms: 10  # the longest a tag change waits in the PLC before it is sent (docs/performance.md)
sampling_interval_ms: 0   # how often the PLC samples each tag; 0: as fast as it can, or on change
queue_size: 100           # values per tag the PLC keeps between two publishes (1: only the newest)
sample_window_ms: 5       # tags of one message stamped this close are one PLC sample (0: equal stamps only)
reconnect_min_s: 0.5      # back-off after a lost connection doubles up to reconnect_max_s
reconnect_max_s: 1.0       # the PLC cannot say when it returns: never wait long
reconnect_refused_s: 10.0  # after a refused certificate or password
tags:
  - {node_id: "ns=2;s=Crane.MainHoist.DrumSpeed", message: hoist_cmd, field: main_hoist_rpm, min: -1000, max: 1000}
  - {node_id: "ns=2;s=Crane.AuxHoist.DrumSpeed", message: hoist_cmd, field: aux_hoist_rpm, min: -1000, max: 1000}
  - {node_id: "ns=2;s=Crane.MainTrolley.Speed_mm_s", message: hoist_cmd, field: main_trolley_speed, scale: 0.001, min: -2, max: 2}
  - {node_id: "ns=2;s=Crane.AuxTrolley.Speed_mm_s", message: hoist_cmd, field: aux_trolley_speed, scale: 0.001, min: -2, max: 2}
  - {node_id: "ns=2;s=Crane.MainHoist.Load_t", message: load_cells, field: main_hoist_kg, scale: 1000.0, min: 0, max: 1000000}
  - {node_id: "ns=2;s=Crane.AuxHoist.Load_t", message: load_cells, field: aux_hoist_kg, scale: 1000.0, min: 0, max: 1000000}
  - {node_id: "ns=2;s=Ladle.Tilt_deg", message: ladle_angle, field: angle, scale: 0.017453292519943295, min: -0.5, max: 2.5}
  # the plant's ladle tracking (optional): text tags holding the ladle on the hooks and its heat
  - {node_id: "ns=2;s=Ladle.Id", message: ladle_id, field: ladle_id}
  - {node_id: "ns=2;s=Ladle.HeatId", message: ladle_id, field: heat_id}

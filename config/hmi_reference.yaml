# OPC UA server of the twin for plant HMI/SCADA (hmi_server_node; `ladle-twin run --hmi-config`).
# Secure by default: Basic256Sha256 (SignAndEncrypt) only, client certificates must be in
# trusted_clients, anonymous sessions refused. This file has no certificates, so it does not start
# as is: `ladle-twin hmi-certs DIR` makes a self-signed trial set and DIR/hmi.yaml pointing at it.
# Relative paths are relative to this file's folder.
endpoint: opc.tcp://127.0.0.1:4850/ladle_twin/hmi   # loopback; a plant network address only on purpose
crane: ChargingCrane1          # the object under Objects holding this crane's variables
# or, one server for several cranes (each its own `ladle-twin run --namespace`; docs/deployment.md):
# cranes: [{name: ChargingCrane1, namespace: /crane1}, {name: ChargingCrane2, namespace: /crane2}]
application_uri: urn:ladle-twin:hmi-server   # must match the server certificate's subjectAltName URI
namespace_uri: urn:ladle-twin:hmi
security:
  policies: [Basic256Sha256_SignAndEncrypt]   # also: Basic256Sha256_Sign, None (trials only)
  allow_anonymous: false
  certificate: ""              # server certificate, DER or PEM
  private_key: ""              # its private key, PEM
  trusted_clients: ""          # folder of the client certificates allowed in
alarms:
  max_pour_rate: 5000.0        # kg/s, the site's allowed hot-metal pouring rate
  max_weight_error_percent: 5.0  # %, twin vs load cells, per sample
  hold_time: 1.0               # s a value must stay beyond its limit before the flag is raised
  stale_after: 5.0             # s of wall time without twin outputs -> Alarms/InputsStale

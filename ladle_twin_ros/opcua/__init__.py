"""OPC UA (asyncua, no rclpy): the crane PLC's tag map, the bridge's session with it, a
simulated PLC, the twin's HMI server, their security and trial certificates."""

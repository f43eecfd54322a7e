"""ROS 2 runtime of the HUMS nodes and tools, one module per concern:

- environment: loopback-only DDS (profile, discovery range), ament prefix, domain id, SHM clean-up
- system_topics: topic names, types and QoS profiles (the system's topic contract)
- parameters: declare / validate / params YAML
- diagnostics: /diagnostics statuses with units in the keys
- fastlog: a node's logger for lines logged while data flows
- discovery: waits for matched endpoints and acknowledgements
- queues: taking raw messages without executor dispatch, draining
- node_main: the main of a node process (signals, executor loop, shutdown)
- scheduling, cpu_latency: CPU scheduling of background work, the CPU wake-up latency request
- jsonio: atomic JSON files

rclpy is imported lazily inside functions, so importing these modules is cheap in offline tools.
"""

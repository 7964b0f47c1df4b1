"""THOR message boundary: topic names, QoS, frames, actuator names, converters, MCAP recording I/O."""

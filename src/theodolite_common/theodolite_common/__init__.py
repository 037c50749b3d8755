"""Shared pieces of the theodolite servo workspace: the parameter schema, units,
ROS isolation for tests, QoS profiles and node start-up."""

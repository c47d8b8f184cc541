"""What every node shares: declared parameters, status, teardown (common) and the block messages and QoS (ros_io)."""

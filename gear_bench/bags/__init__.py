"""Bags of the topic contract: reading (reader), the recorder's sidecar and truth marking (recording) and
offline synthesis of a bench's bags without ROS (synthesis); recovery is `gear-bench bag-recover`."""

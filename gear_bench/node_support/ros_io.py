"""ROS message helpers shared by the nodes: sample blocks <-> Float64MultiArray, QoS.

The framing itself (labels, timing) lives in :mod:`gear_model.bench.blocks`.
"""
import array

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from gear_model.bench import blocks

#: 50 kHz sample blocks: reliable so that a recorder loses nothing; a deep
#: keep-last history (10 s of blocks) lets the slowest subscriber (the analyzer)
#: fall behind a lockstep run at full speed-up without losing blocks, and
#: without back-pressure (see shared/notes/ros2-from-pip.md: keep-all can raise
#: on publish when full).
BLOCK_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST, depth=1000,
                       durability=DurabilityPolicy.VOLATILE)
#: Commands and low-rate typed topics: reliable, keep-last 10 (ROS default).
DEFAULT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, depth=10,
                         durability=DurabilityPolicy.VOLATILE)


def block_to_msg(t0_ns, fs_hz, seq, channels, data):
    """Float64MultiArray for ``data`` of shape (n_samples, n_channels)."""
    data = np.ascontiguousarray(data, dtype=np.float64)
    n, c = data.shape
    if c != len(channels):
        raise ValueError('data has %d columns for %d channels' % (c, len(channels)))
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=blocks.sample_label(t0_ns, fs_hz, seq), size=n, stride=n * c),
        MultiArrayDimension(label=blocks.channel_label(channels), size=c, stride=c),
    ]
    msg.layout.data_offset = 0
    msg.data = array.array('d', data.tobytes())
    return msg


def msg_to_block(msg):
    """Decode a block message into :class:`gear_model.bench.blocks.Block`."""
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    return blocks.decode(dims, np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else [])

"""encoders node: incremental encoders (3600 P/R, x4) on both shafts, sampled by the DAQ.

Subscribes ``truth/plant`` (the physical shaft angles), publishes
``daq/encoders`` (block: counts and quantized angles, same t0_ns/seq as the
plant block) and ``joint_states`` (sensor_msgs/JointState at 50 Hz).
Physics: :class:`gear_model.bench.sensors.EncoderModel`.
"""
import sys

from sensor_msgs.msg import JointState

from gear_bench.node_support.common import (TYPED_QOS, ParamSpec, SensorNode, last_sample_ns, physics_default,
                                           physics_param, run_node, time_msg)
from gear_model.bench.sensors import EncoderModel

PARAMETERS = (
    physics_param(EncoderModel, 'pulses_per_rev'),
    ParamSpec('quadrature_factor', physics_default(EncoderModel, 'quadrature_factor'), 'edges counted per line [-]',
              choices=(1, 2, 4)),
)


class Encoders(SensorNode):
    """Both shaft encoders and their DAQ counter channels."""

    def __init__(self):
        super().__init__('encoders', PARAMETERS, 'daq/encoders')
        self._joint_pub = self.create_publisher(JointState, 'joint_states', TYPED_QOS)
        self._previous = None       # (t_ns, pinion_angle, wheel_angle) of the last typed message

    def model_factory(self, sample_rate_hz):
        return EncoderModel.from_mapping(vars(self.params))

    def publish_typed(self, block, window):
        t_ns = last_sample_ns(block)
        angles = window[-1, 2:4]
        msg = JointState()
        msg.header.stamp = time_msg(t_ns)
        msg.header.frame_id = 'gear_pair'
        msg.name = ['pinion', 'wheel']
        msg.position = [float(a) for a in angles]
        if self._previous is not None:
            dt_s = (t_ns - self._previous[0]) * 1e-9
            msg.velocity = [float((a - p) / dt_s) for a, p in zip(angles, self._previous[1:])]
        self._previous = (t_ns, *angles)
        self._joint_pub.publish(msg)


def main(args=None):
    return run_node(Encoders, args)


if __name__ == '__main__':
    sys.exit(main())

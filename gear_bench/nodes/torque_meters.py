"""torque_meters node: input and output torque-speed meters sampled by the DAQ.

Subscribes ``truth/plant`` (shaft torques and speeds), publishes ``daq/torque``
(block, same t0_ns/seq as the plant block) and ``input_wrench`` /
``output_wrench`` (geometry_msgs/WrenchStamped at 50 Hz, ``torque.z`` = mean
measured torque over the 20 ms window). Physics:
:class:`gear_model.bench.sensors.TorqueMeterModel` (first-order bandwidth, gain, offset,
seeded white noise, speed resolution).
"""
import sys

from geometry_msgs.msg import WrenchStamped

from gear_bench.node_support.common import (TYPED_QOS, ParamSpec, SensorNode, last_sample_ns, physics_default,
                                           physics_param, run_node, time_msg)
from gear_model.bench.sensors import TorqueMeterModel

PARAMETERS = tuple(physics_param(TorqueMeterModel, name) for name in TorqueMeterModel.RANGES) + (
    ParamSpec('seed', physics_default(TorqueMeterModel, 'seed'), 'noise generator seed [-]', min_value=0),
)


class TorqueMeters(SensorNode):
    """Input and output torque-speed meters."""

    def __init__(self):
        super().__init__('torque_meters', PARAMETERS, 'daq/torque')
        self._wrench_pubs = [self.create_publisher(WrenchStamped, topic, TYPED_QOS)
                             for topic in ('input_wrench', 'output_wrench')]

    def model_factory(self, sample_rate_hz):
        return TorqueMeterModel.from_mapping(vars(self.params), sample_rate_hz)

    def publish_typed(self, block, window):
        stamp = time_msg(last_sample_ns(block))
        means = window[:, :2].mean(axis=0)
        for column, frame, pub in zip(means, ('input_shaft', 'output_shaft'), self._wrench_pubs):
            msg = WrenchStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = frame
            msg.wrench.torque.z = float(column)
            pub.publish(msg)



def main(args=None):
    return run_node(TorqueMeters, args)


if __name__ == '__main__':
    sys.exit(main())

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

from gear_bench.node_support.common import TYPED_QOS, ParamSpec, SensorNode, last_sample_ns, run_node, time_msg
from gear_model.bench.sensors import TorqueMeterModel

PARAMETERS = (
    ParamSpec('input_bandwidth_hz', 500.0, 'input torque channel -3 dB frequency [Hz]',
              min_value=0.01, max_value=25_000.0),
    ParamSpec('output_bandwidth_hz', 500.0, 'output torque channel -3 dB frequency [Hz]',
              min_value=0.01, max_value=25_000.0),
    ParamSpec('input_noise_std_n_m', 0.005, 'input torque white noise std [N m]', min_value=0.0,
              max_value=100.0),
    ParamSpec('output_noise_std_n_m', 0.01, 'output torque white noise std [N m]', min_value=0.0,
              max_value=100.0),
    ParamSpec('input_offset_n_m', 0.01, 'input torque zero offset [N m]', min_value=-100.0,
              max_value=100.0),
    ParamSpec('output_offset_n_m', -0.02, 'output torque zero offset [N m]', min_value=-100.0,
              max_value=100.0),
    ParamSpec('input_gain', 1.0, 'input torque span: measured / true [-]', min_value=0.5,
              max_value=2.0),
    ParamSpec('output_gain', 1.0, 'output torque span: measured / true [-]', min_value=0.5,
              max_value=2.0),
    ParamSpec('speed_bandwidth_hz', 100.0, 'speed channels -3 dB frequency [Hz]', min_value=0.01,
              max_value=25_000.0),
    ParamSpec('speed_resolution_rpm', 0.1, 'speed quantization step [rpm], 0 = none', min_value=0.0,
              max_value=100.0),
    ParamSpec('seed', 1, 'noise generator seed [-]', min_value=0),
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

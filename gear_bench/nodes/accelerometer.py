"""accelerometer node: ZHY-6001 (100 mV/g) on the output-shaft bearing seat, line of action and x.

Subscribes ``truth/plant`` (the mesh acceleration), publishes ``daq/accel``
(block ``accel_loa[m/s^2], accel_x[m/s^2]``, same t0_ns/seq as the plant
block) and ``imu`` (sensor_msgs/Imu at 50 Hz: ``linear_acceleration.x`` =
accel_x, ``.y`` = accel_loa of the window's last sample). Physics and voltage
chain: :class:`gear_model.bench.sensors.AccelerometerModel`.
"""
import sys

from sensor_msgs.msg import Imu

from gear_bench.node_support.common import (TYPED_QOS, ParamSpec, SensorNode, last_sample_ns, physics_default,
                                           physics_param, run_node, time_msg)
from gear_model.bench.sensors import AccelerometerModel

PARAMETERS = tuple(physics_param(AccelerometerModel, name) for name in AccelerometerModel.RANGES) + (
    ParamSpec('seed', physics_default(AccelerometerModel, 'seed'), 'noise generator seed [-]', min_value=0),
    ParamSpec('response', physics_default(AccelerometerModel, 'response'), 'what the seat responds to: the '
              'gears\' relative acceleration (dte\'\') or the mesh deflection\'s (dte - e)\'\' [-]',
              choices=tuple(AccelerometerModel.RESPONSES)),
    ParamSpec('sampling', physics_default(AccelerometerModel, 'sampling'), 'DAQ front end: mean over +-1 '
              'sample (no folding near the DAQ rate) or the instant (no anti-alias filter) [-]',
              choices=AccelerometerModel.SAMPLINGS),
)


class Accelerometer(SensorNode):
    """Two accelerometer channels on the output-shaft bearing seat."""

    def __init__(self):
        super().__init__('accelerometer', PARAMETERS, 'daq/accel')
        self._imu_pub = self.create_publisher(Imu, 'imu', TYPED_QOS)

    def model_factory(self, sample_rate_hz):
        return AccelerometerModel.from_mapping(vars(self.params), sample_rate_hz)

    def publish_typed(self, block, window):
        msg = Imu()
        msg.header.stamp = time_msg(last_sample_ns(block))
        msg.header.frame_id = 'output_bearing'
        msg.orientation_covariance[0] = -1.0
        msg.angular_velocity_covariance[0] = -1.0
        msg.linear_acceleration.x = float(window[-1, 1])
        msg.linear_acceleration.y = float(window[-1, 0])
        self._imu_pub.publish(msg)


def main(args=None):
    return run_node(Accelerometer, args)


if __name__ == '__main__':
    sys.exit(main())

"""accelerometer node: ZHY-6001 (100 mV/g) on the output-shaft bearing seat, line of action and x.

Subscribes ``truth/plant`` (the mesh acceleration), publishes ``daq/accel``
(block ``accel_loa[m/s^2], accel_x[m/s^2]``, same t0_ns/seq as the plant
block) and ``imu`` (sensor_msgs/Imu at 50 Hz: ``linear_acceleration.x`` =
accel_x, ``.y`` = accel_loa of the window's last sample). Physics and voltage
chain: :class:`gear_model.bench.sensors.AccelerometerModel`.
"""
import sys

from sensor_msgs.msg import Imu

from gear_bench.node_support.common import TYPED_QOS, ParamSpec, SensorNode, last_sample_ns, run_node, time_msg
from gear_model.bench.sensors import AccelerometerModel

PARAMETERS = (
    ParamSpec('sensitivity_v_per_g', 0.1, 'sensor sensitivity [V/g]', min_value=1e-4, max_value=100.0),
    ParamSpec('adc_range_v', 5.0, 'DAQ input range +- [V]', min_value=0.01, max_value=100.0),
    ParamSpec('adc_bits', 16, 'DAQ resolution [bit]', min_value=4, max_value=32),
    ParamSpec('loa_path_gain', 0.1, 'mesh -> bearing seat transmissibility, line of action [-]',
              min_value=0.0, max_value=100.0),
    ParamSpec('x_path_gain', 0.1, 'mesh -> bearing seat transmissibility, x [-]', min_value=0.0,
              max_value=100.0),
    ParamSpec('loa_resonance_hz', 2600.0, 'mounting-path mode, line of action [Hz]', min_value=1.0,
              max_value=20_000.0),
    ParamSpec('x_resonance_hz', 1900.0, 'mounting-path mode, x [Hz]', min_value=1.0, max_value=20_000.0),
    ParamSpec('loa_damping_ratio', 0.05, 'mounting-path damping, line of action [-]', min_value=1e-3,
              max_value=2.0),
    ParamSpec('x_damping_ratio', 0.05, 'mounting-path damping, x [-]', min_value=1e-3, max_value=2.0),
    ParamSpec('x_angle_from_loa_deg', 70.0, 'angle between x and the line of action [deg]',
              min_value=0.0, max_value=90.0),
    ParamSpec('structural_noise_std_m_s2', 0.5, 'broadband structure-borne noise [m/s^2]',
              min_value=0.0, max_value=1e4),
    ParamSpec('electrical_noise_std_v', 5e-4, 'sensor + cable noise [V]', min_value=0.0, max_value=10.0),
    ParamSpec('seed', 2, 'noise generator seed [-]', min_value=0),
    ParamSpec('response', 'relative_acceleration', 'what the seat responds to: the gears\' relative '
              'acceleration (dte\'\') or the mesh deflection\'s (dte - e)\'\' [-]',
              choices=tuple(AccelerometerModel.RESPONSES)),
    ParamSpec('sampling', 'two_sample_mean', 'DAQ front end: mean over +-1 sample (no folding near the DAQ '
              'rate) or the instant (no anti-alias filter) [-]', choices=AccelerometerModel.SAMPLINGS),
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

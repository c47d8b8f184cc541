"""brake node: magnetic-powder brake FZ-B-200 (rated 200 N m) with its tension controller.

One controller scan per plant block (10 ms; the plant block is only the scan
clock, the brake reads no plant channel): runs
:class:`gear_model.bench.actuators.MagneticPowderBrake` and publishes the brake torque
on the wheel shaft on ``brake/block`` for the block its output reaches (seq =
plant seq + ``PLC_IO_DELAY_SCANS``, as the drive; lockstep protocol in
docs/nodes.md) and its state on ``brake/status``.
Setpoints: ``brake/setpoint_nm`` (std_msgs/Float64, torque on the wheel, torque
mode), ``brake/setpoint_a`` (excitation current, current mode), the
``setpoint_nm`` / ``setpoint_a`` parameters, or the ``scenario`` program
(wheel torque = input_torque_nm * z2/z1).
"""
import sys

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64, Float64MultiArray

from gear_bench.node_support.common import (BenchNode, OK, WARN, NodeParameterError, ParamSpec, build_physics,
                                    declare_parameters, diagnostic_array, load_program, physics_param, run_node,
                                    topic_publishers)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_model.bench.actuators import BRAKE_BLOCK_CHANNELS, PLC_IO_DELAY_SCANS, BrakeParameters, MagneticPowderBrake


PARAMETERS = (
    ParamSpec('control_mode', 'torque',
              'initial tension-controller mode', choices=('torque', 'current')),
    ParamSpec('setpoint_nm', 0.0,
              'initial brake torque on the wheel shaft [N m] (torque mode)',
              min_value=0.0, max_value=BrakeParameters.RANGES['rated_torque_n_m'].high),
    ParamSpec('setpoint_a', 0.0,
              'initial excitation current [A] (current mode)', min_value=0.0,
              max_value=BrakeParameters.RANGES['rated_current_a'].high),
    ParamSpec('scenario', '',
              'tension-controller program: scenario YAML path, empty = topic setpoints'),
) + tuple(physics_param(BrakeParameters, name) for name in BrakeParameters.RANGES) + (
    ParamSpec('status_rate_hz', 10.0,
              'brake/status rate [Hz of bench time]', min_value=0.1, max_value=100.0),
)


class BrakeNode(BenchNode):
    """Tension controller + powder brake: load setpoint in, wheel brake torque out."""

    def __init__(self):
        super().__init__('brake')
        self.params = declare_parameters(self, PARAMETERS)
        p = self.params
        self.brake = build_physics(self, lambda: MagneticPowderBrake(BrakeParameters.from_mapping(vars(p))))
        ok, reason = (self.brake.request_torque(p.setpoint_nm) if p.control_mode == 'torque'
                      else self.brake.request_current(p.setpoint_a))
        if not ok:
            name = 'setpoint_nm' if p.control_mode == 'torque' else 'setpoint_a'
            raise NodeParameterError(self.get_name(), name, getattr(p, name), reason)
        self.program = load_program(self, p.scenario)
        self.source = 'program' if self.program else 'parameter'
        self.t_first_ns = None
        self.t_now_ns = 0
        self.scans = 0
        self.state = None
        self._block_pub = self.create_publisher(Float64MultiArray, 'brake/block', BLOCK_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, 'brake/status', DEFAULT_QOS)
        self.create_subscription(Float64MultiArray, 'truth/plant', self._on_plant, BLOCK_QOS)
        self._setpoint_subs = [self.create_subscription(Float64, 'brake/setpoint_nm', self._on_torque, DEFAULT_QOS),
                               self.create_subscription(Float64, 'brake/setpoint_a', self._on_current, DEFAULT_QOS)]

    def _accept(self, ok, reason, source):
        if ok:
            self.source = source
        else:
            self.get_logger().warning(reason)
        self._publish_status(self.t_now_ns)

    def _on_torque(self, msg):
        self._accept(*self.brake.request_torque(msg.data), 'topic')

    def _on_current(self, msg):
        self._accept(*self.brake.request_current(msg.data), 'topic')

    def _run_program(self, t_s):
        if self.program is None or not self.program.advance(t_s):
            return
        op = self.program.point
        torque = 0.0 if op is None else op.input_torque_nm * self.program.scenario.gear_ratio
        ok, reason = self.brake.request_torque(torque)
        if ok:
            self.source = 'program'
        else:
            self.get_logger().warning('program step %s: %s' % (self.program.step, reason))

    def _on_plant(self, msg):
        block = msg_to_block(msg)
        if self.t_first_ns is None:
            self.t_first_ns = block.t0_ns
        dt_s = block.n_samples / block.fs_hz
        t_next_ns = block.t0_ns + block.n_samples * block.period_ns
        self.t_now_ns = t_next_ns
        self._run_program((t_next_ns - self.t_first_ns) * 1e-9)
        self.state = self.brake.scan(dt_s)
        t_output_ns = block.t0_ns + PLC_IO_DELAY_SCANS * block.n_samples * block.period_ns
        self._block_pub.publish(block_to_msg(t_output_ns, block.fs_hz, block.seq + PLC_IO_DELAY_SCANS,
                                             BRAKE_BLOCK_CHANNELS,
                                             [[self.state.torque_n_m, self.state.current_a]]))
        self.scans += 1
        if self.scans % max(1, int(round(1.0 / (self.params.status_rate_hz * dt_s)))) == 0:
            self._publish_status(t_next_ns)

    def _publish_status(self, t_ns):
        b, s = self.brake, self.state
        level, message = (WARN, b.last_rejection) if b.last_rejection else (OK, b.mode)
        values = {'mode': b.mode, 'setpoint_source': self.source,
                  'setpoint_publishers': topic_publishers(self, self._setpoint_subs),
                  'current_command[A]': b.current_command_a, 'rejections': b.rejections,
                  'last_rejection': b.last_rejection,
                  'setpoint[N*m]': b.target_current_a * b.params.torque_per_current_n_m_per_a}
        if s is not None:
            values.update({'torque[N*m]': s.torque_n_m, 'current[A]': s.current_a})
        self._status_pub.publish(diagnostic_array(t_ns, self.get_name(), 'FZ-B-200', level, message, values))


def main(args=None):
    return run_node(BrakeNode, args)


if __name__ == '__main__':
    sys.exit(main())

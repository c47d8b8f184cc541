"""servo_drive node: PLC + AC servo ECMA-C20807S / ASD-B2 (750 W, speed mode) with the 5:1 reducer.

One PLC scan per plant block (10 ms): the drive reads its own motor encoder
and current (the physical motor shaft: ``motor_angle[rad]`` and
``input_torque[N*m]`` of ``truth/plant``, the ground-truth reads allowed to an
actuator, as a real drive reads its own encoder and current), runs
:class:`gear_model.bench.actuators.ServoDrive` (interlocks, ramp, watchdog) and
publishes the ramped speed reference on ``drive/block`` (``speed_reference[rpm]``
at the gear input shaft, ``drive_enabled[-]`` 1 or 0 = output off) for the block the PLC's output
reaches, seq = plant seq + ``PLC_IO_DELAY_SCANS`` (2: inputs latched at the
start of a scan, outputs written at its end; lockstep protocol in
docs/nodes.md), and its state on ``drive/status``. The drive's PI speed loop
runs far faster than the scan and is integrated with the plant by gear_pair
(``speed_loop_bandwidth_hz``). Setpoints: ``drive/setpoint_rpm`` (std_msgs/Float64, rpm at
the gear input shaft), the ``setpoint_rpm`` parameter, or the ``scenario``
program. Refused setpoints are logged with the reason and flagged in the status.
"""
import dataclasses
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Float64, Float64MultiArray

from gear_bench.node_support.common import (BenchNode, ERROR, OK, WARN, ParamSpec, build_physics, declare_parameters,
                                    diagnostic_array, load_program, physics_param, run_node,
                                    topic_publishers)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_model.bench.actuators import DRIVE_BLOCK_CHANNELS, PLC_IO_DELAY_SCANS, ServoDrive, ServoDriveParameters
from gear_model.physics.parameters import ParameterError


#: Parameters an operator changes while the drive runs (``ros2 param set``), checked by the drive's interlocks.
RUNTIME = ('setpoint_rpm', 'ramp_rate_rpm_per_s')

PARAMETERS = (
    ParamSpec('setpoint_rpm', 0.0,
              'speed setpoint at the gear input shaft [rpm]: the initial one, and settable while running '
              '(the interlocks apply, as to a topic setpoint)',
              min_value=0.0, max_value=ServoDriveParameters.RANGES['max_speed_rpm'].high, runtime=True),
    ParamSpec('scenario', '',
              'PLC program: scenario YAML path, empty = topic setpoints only'),
) + tuple(dataclasses.replace(physics_param(ServoDriveParameters, name), runtime=name in RUNTIME)
          for name in ServoDriveParameters.RANGES) + (
    ParamSpec('status_rate_hz', 10.0,
              'drive/status rate [Hz of bench time]', min_value=0.1, max_value=100.0),
)


class ServoDriveNode(BenchNode):
    """PLC + servo drive: speed setpoint in, pinion torque command out."""

    def __init__(self):
        super().__init__('servo_drive')
        self.params = declare_parameters(self, PARAMETERS)
        p = self.params
        self.drive = build_physics(self, lambda: ServoDrive(
            ServoDriveParameters.from_mapping(vars(p)), setpoint_rpm=p.setpoint_rpm))
        self.program = load_program(self, p.scenario)
        self.source = 'program' if self.program else 'parameter'
        self.standing = False           # a setpoint set with `ros2 param set`: held like the program's
        self.t_first_ns = None
        self.bench_time_s = 0.0         # bench time since the first plant block [s]
        self.t_now_ns = 0               # bench time stamp of the latest scan [ns]
        self.last_state = None
        self.scans = 0
        self.cmd = None
        self._block_pub = self.create_publisher(Float64MultiArray, 'drive/block', BLOCK_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, 'drive/status', DEFAULT_QOS)
        self.create_subscription(Float64MultiArray, 'truth/plant', self._on_plant, BLOCK_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._setpoint_subs = [self.create_subscription(Float64, 'drive/setpoint_rpm', self._on_setpoint,
                                                        DEFAULT_QOS)]

    def _on_setpoint(self, msg):
        ok, reason = self.drive.request_setpoint(msg.data, self.bench_time_s)
        if ok:
            self.source = 'topic'
            self.standing = False
        else:
            self.get_logger().warning(reason)
        self._publish_status(self.t_now_ns)

    def _on_set_parameters(self, params):
        """``ros2 param set``: a setpoint through the interlocks (as a topic setpoint) that then stands (the
        watchdog is for setpoint streams: it holds until another setpoint comes), a ramp rate in its range;
        anything else is read-only (refused by rclpy before this is called)."""
        for param in params:
            if param.name == 'setpoint_rpm':
                ok, reason = self.drive.request_setpoint(float(param.value), self.bench_time_s)
                if not ok:
                    self.get_logger().warning(reason)
                    return SetParametersResult(successful=False, reason=reason)
                self.source = 'parameter'
                self.standing = True      # an operator's setting, not a controller's stream: no watchdog
            elif param.name == 'ramp_rate_rpm_per_s':
                try:
                    self.drive.params = dataclasses.replace(self.drive.params, ramp_rate_rpm_per_s=float(param.value))
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _run_program(self, t_s):
        if self.program is None or not self.program.running:
            return
        if self.program.advance(t_s):
            op = self.program.point
            ok, reason = self.drive.request_setpoint(0.0 if op is None else self.program.scenario.speed_at(t_s), t_s)
            if ok:
                self.source = 'program'
                self.standing = False
            else:
                self.get_logger().warning('program step %s: %s' % (self.program.step, reason))
        if self.program.running:
            self.drive.feed_watchdog(t_s)      # the PLC program is a live setpoint source

    def _on_plant(self, msg):
        block = msg_to_block(msg)
        dt_s = block.n_samples / block.fs_hz
        if self.t_first_ns is None:
            self.t_first_ns = block.t0_ns
        t_next_ns = block.t0_ns + block.n_samples * block.period_ns
        self.bench_time_s = (t_next_ns - self.t_first_ns) * 1e-9
        self.t_now_ns = t_next_ns
        self._run_program(self.bench_time_s)
        if self.standing:
            self.drive.feed_watchdog(self.bench_time_s)
        self.cmd = self.drive.scan_plant_block(self.bench_time_s, block.channels, block.data, dt_s)
        t_output_ns = block.t0_ns + PLC_IO_DELAY_SCANS * block.n_samples * block.period_ns
        self._block_pub.publish(block_to_msg(t_output_ns, block.fs_hz, block.seq + PLC_IO_DELAY_SCANS,
                                             DRIVE_BLOCK_CHANNELS,
                                             [[self.cmd.speed_reference_rpm, float(self.cmd.enabled),
                                               self.cmd.motor_speed_rpm]]))
        self.scans += 1
        every = max(1, int(round(1.0 / (self.params.status_rate_hz * dt_s))))
        if self.cmd.state != self.last_state or self.scans % every == 0:
            if self.cmd.state != self.last_state and self.cmd.state == 'watchdog':
                self.get_logger().warning('setpoint watchdog: no setpoint for more than %.3g s, '
                                          'ramping down' % self.params.watchdog_timeout_s)
            self.last_state = self.cmd.state
            self._publish_status(t_next_ns)

    def _publish_status(self, t_ns):
        d, c = self.drive, self.cmd
        state = c.state if c else 'stopped'
        if state == 'watchdog':
            level, message = ERROR, 'watchdog: no setpoint for more than %.3g s, ramping down' % (
                d.params.watchdog_timeout_s)
        elif d.last_rejection:
            level, message = WARN, d.last_rejection
        elif state == 'torque_limit':
            level, message = WARN, 'at the torque limit (peak torque or rated power)'
        else:
            level, message = OK, state
        values = {'state': state, 'setpoint_source': self.source,
                  'setpoint_publishers': topic_publishers(self, self._setpoint_subs), 'setpoint[rpm]': d.setpoint_rpm,
                  'speed_reference[rpm]': d.ramped_rpm, 'rejections': d.rejections,
                  'last_rejection': d.last_rejection}
        if c is not None:
            values.update({'input_speed[rpm]': c.input_speed_rpm, 'motor_speed[rpm]': c.motor_speed_rpm,
                           'torque[N*m]': c.torque_n_m, 'motor_torque[N*m]': c.motor_torque_n_m,
                           'current[A]': c.motor_current_a, 'power[W]': c.power_w,
                           'torque_limit[N*m]': c.torque_limit_n_m})
        self._status_pub.publish(diagnostic_array(t_ns, self.get_name(), 'ECMA-C20807S/ASD-B2',
                                                  level, message, values))


def main(args=None):
    return run_node(ServoDriveNode, args)


if __name__ == '__main__':
    sys.exit(main())

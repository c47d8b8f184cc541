"""dashboard node: the bench's measured topics drawn live in a local web page.

Subscribes (relative to the namespace; measured topics only, never
``truth/*``): ``analysis/dte``, ``analysis/dte_spectrum``,
``analysis/accel_spectrum``, ``analysis/metrics``, ``daq/encoders``,
``daq/torque``, ``drive/block``, ``brake/block``, ``drive/status``,
``brake/status``, ``gear_pair/status`` and, with ``predictor_namespace``,
``<predictor_namespace>/predicted``. Serves the page on
``http://<host>:<port>/`` (:mod:`gear_bench.dashboard.server`; state:
:class:`gear_bench.dashboard.state.DashboardState`). Read-only unless
``allow_control``: then ``POST /api/control`` publishes ``drive/setpoint_rpm``
or ``brake/setpoint_nm`` like any other publisher (the interlocks decide).
"""
import sys

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64, Float64MultiArray

from gear_bench.dashboard.server import CONTROL_KEYS, DashboardServer
from gear_bench.dashboard.state import BLOCK_TOPICS, SPECTRUM_TOPICS, STATUS_TOPICS, DashboardState, feed
from gear_bench.node_support.common import (BenchNode, NodeParameterError, ParamSpec, build_physics, declare_parameters,
                                    resolve_config_path, run_node)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS
from gear_model.physics.parameters import load_parameters

PARAMETERS = (
    ParamSpec('host', '127.0.0.1', 'address the page is served on (127.0.0.1: this machine only)'),
    ParamSpec('port', 8080, 'TCP port of the page (0: any free port, printed at start)', min_value=0,
              max_value=65535),
    ParamSpec('allow_control', False, 'accept setpoints from the page (POST /api/control) [-]'),
    ParamSpec('update_rate_hz', 5.0, 'snapshots per second sent to the page [Hz]', min_value=0.5,
              max_value=50.0),
    ParamSpec('trace_s', 0.5, 'length of the DTE trace [s of bench time]', min_value=0.01, max_value=10.0),
    ParamSpec('series_s', 60.0, 'length of the speed/torque/residual series [s of bench time]', min_value=1.0,
              max_value=3600.0),
    ParamSpec('predictor_namespace', '', 'namespace of a gear_pair predictor ("" = none) [-]'),
    ParamSpec('gear_pair', 'config/gear_pair.yaml', 'gear-pair YAML (tooth numbers for the sideband markers)'),
)


class DashboardNode(BenchNode):
    """Bench topics -> DashboardState -> DashboardServer."""

    def __init__(self):
        super().__init__('dashboard')
        self.params = p = declare_parameters(self, PARAMETERS)
        if p.predictor_namespace and not p.predictor_namespace.startswith('/'):
            raise NodeParameterError('dashboard', 'predictor_namespace', p.predictor_namespace,
                                     'an absolute namespace such as /bench_predictor, or "" for none')
        gear = build_physics(self, load_parameters, resolve_config_path('dashboard', 'gear_pair', p.gear_pair))
        self.state = DashboardState(p.trace_s, p.series_s, (gear.pinion.teeth, gear.wheel.teeth),
                                    'sim' if self.get_parameter('use_sim_time').value else 'wall')
        for topic in BLOCK_TOPICS:
            self._subscribe(Float64MultiArray, topic, topic, BLOCK_QOS)
        for topic in SPECTRUM_TOPICS:
            self._subscribe(Float64MultiArray, topic, topic, DEFAULT_QOS)
        for topic in STATUS_TOPICS:
            self._subscribe(DiagnosticArray, topic, topic, DEFAULT_QOS)
        if p.predictor_namespace:
            self._subscribe(Float64MultiArray, p.predictor_namespace.rstrip('/') + '/predicted', 'predicted',
                            BLOCK_QOS)
        self.setpoint_pubs = {topic: self.create_publisher(Float64, topic, DEFAULT_QOS)
                              for topic in CONTROL_KEYS.values()} if p.allow_control else {}
        try:
            self.server = DashboardServer(self.state, p.host, p.port, p.update_rate_hz,
                                          control=self._control if p.allow_control else None)
        except OSError as exc:
            raise NodeParameterError('dashboard', 'port', p.port, 'a free port on %s (%s)' % (p.host, exc.strerror))
        self.server.start()
        self.get_logger().info('dashboard on %s (%s)' % (self.server.url, 'control allowed' if p.allow_control
                                                          else 'read-only'))
        print('dashboard: %s' % self.server.url, flush=True)

    def _subscribe(self, msg_type, topic, key, qos):
        self.create_subscription(msg_type, topic, lambda msg: feed(self.state, key, msg), qos)

    def _control(self, topic, value):
        self.setpoint_pubs[topic].publish(Float64(data=value))

    def close(self):
        self.server.close()


def main(args=None):
    return run_node(DashboardNode, args)


if __name__ == '__main__':
    sys.exit(main())

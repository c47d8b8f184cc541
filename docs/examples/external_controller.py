"""A controller of your own for `gear-bench up --setpoints external`: a speed and load profile on the
bench's setpoint topics (docs/nodes.md, "External setpoints").

    python docs/examples/external_controller.py --namespace /bench --profile 0:300:10,3:500:10

Each profile step ``t:rpm:N_m`` holds, from ``t`` seconds after the bench runs (the drive's first status
with a measured ``input_speed[rpm]``; until then the first step is sent), the drive at ``rpm``
(gear input shaft, std_msgs/Float64 on ``<ns>/drive/setpoint_rpm``) and the brake at ``N_m`` (torque on
the wheel, ``<ns>/brake/setpoint_nm``). Both are published at 10 Hz, faster than the drive's setpoint
watchdog expects; the drive's ramps and interlocks shape what the bench does with them. After the
profile's ``--duration`` it sends 0 rpm and 0 N m and ends.
"""
import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import Float64


def parse_profile(text):
    """``'t:rpm:nm,...'`` -> [(t_s, rpm, nm)], sorted by time."""
    steps = []
    for item in text.split(','):
        t, rpm, nm = (float(v) for v in item.split(':'))
        steps.append((t, rpm, nm))
    return sorted(steps)


class ProfileController(Node):
    """Publishes the profile's setpoints at ``rate_hz``."""

    def __init__(self, namespace, profile, duration_s, rate_hz=10.0):
        super().__init__('external_controller', namespace=namespace)
        self.profile, self.duration_s = profile, duration_s
        self.speed = self.create_publisher(Float64, 'drive/setpoint_rpm', 10)
        self.load = self.create_publisher(Float64, 'brake/setpoint_nm', 10)
        self.t0 = None                 # when the bench started running [s, monotonic]
        self.done = False
        self.create_subscription(DiagnosticArray, 'drive/status', self._on_drive_status, 10)
        self.create_timer(1.0 / rate_hz, self._tick)

    def _on_drive_status(self, msg):
        if self.t0 is None and any(kv.key == 'input_speed[rpm]' for kv in msg.status[0].values):
            self.t0 = time.monotonic()
            self.get_logger().info('the bench runs: profile started')

    def _tick(self):
        t = 0.0 if self.t0 is None else time.monotonic() - self.t0
        rpm, nm = 0.0, 0.0
        if t < self.duration_s:
            for start, step_rpm, step_nm in self.profile:
                if t >= start:
                    rpm, nm = step_rpm, step_nm
        else:
            self.done = True
        self.speed.publish(Float64(data=rpm))
        self.load.publish(Float64(data=nm))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--namespace', default='/bench')
    p.add_argument('--profile', default='0:300:10,3:500:10', help='t:rpm:N_m steps, comma-separated')
    p.add_argument('--duration', type=float, default=6.0, help='seconds of profile, then 0 rpm and 0 N m')
    args = p.parse_args(argv)
    rclpy.init()
    node = ProfileController(args.namespace, parse_profile(args.profile), args.duration)
    try:
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
        for _ in range(3):                       # the stop, more than once (best effort to late joiners)
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

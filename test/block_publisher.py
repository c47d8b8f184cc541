"""Test publisher: every bench block topic at full rate (blocks of 500 samples at 50 kHz).

Usage: python test/block_publisher.py NAMESPACE DURATION_S [--wait-truth | --wait=T1,T2]
                                       [--drop=K,...] [--repeat=K,...]
--drop skips daq/accel block K, --repeat publishes daq/encoders block K twice
(faults in transit; the counts include the repeats). Waits until every measured topic (with --wait-truth also truth/plant; with
--wait= exactly the listed relative topics) has a matched subscription, prints
"publishing", publishes for DURATION_S, then prints as JSON
{"counts": {topic: published count}, "publish_monotonic_s": [time of block k]}.
"""
import json
import sys
import time

import numpy as np
import rclpy
from std_msgs.msg import Float64MultiArray

from gear_bench.node_support.common import BenchNode
from gear_bench.node_support.ros_io import BLOCK_QOS, block_to_msg

FS_HZ = 50_000
TOPICS = {  # topic (relative to the namespace): (channels, samples per block)
    'daq/encoders': (['pinion_counts[count]', 'wheel_counts[count]', 'pinion_angle[rad]',
                      'wheel_angle[rad]'], 500),
    'daq/torque': (['input_torque[N*m]', 'output_torque[N*m]', 'input_speed[rpm]',
                    'output_speed[rpm]'], 500),
    'daq/accel': (['accel_loa[m/s^2]', 'accel_x[m/s^2]'], 500),
    'drive/block': (['speed_reference[rpm]', 'drive_enabled[-]', 'motor_speed[rpm]'], 1),
    'brake/block': (['brake_torque[N*m]', 'brake_current[A]'], 1),
    'truth/plant': (['c%d[-]' % i for i in range(12)], 500),
}


def main():
    ns, duration_s = sys.argv[1], float(sys.argv[2])
    wait = [t for t in TOPICS if '--wait-truth' in sys.argv or not t.startswith('truth/')]
    drop, repeat = set(), set()
    for arg in sys.argv[3:]:
        if arg.startswith('--wait='):
            wait = arg[len('--wait='):].split(',')
        elif arg.startswith('--drop='):
            drop = {int(k) for k in arg[len('--drop='):].split(',')}
        elif arg.startswith('--repeat='):
            repeat = {int(k) for k in arg[len('--repeat='):].split(',')}
    rclpy.init()
    node = BenchNode('block_publisher', namespace=ns)
    pubs = {t: node.create_publisher(Float64MultiArray, t, BLOCK_QOS) for t in TOPICS}
    deadline = time.monotonic() + 30
    while any(pubs[t].get_subscription_count() < 1 for t in wait):
        if time.monotonic() > deadline:
            sys.exit('block_publisher: no subscriber after 30 s')
        time.sleep(0.05)
    rng = np.random.default_rng(0)
    data = {t: rng.standard_normal((n, len(ch))) for t, (ch, n) in TOPICS.items()}
    counts = {pubs[t].topic_name: 0 for t in TOPICS}
    t0_ns = time.time_ns()
    print('publishing', flush=True)
    start = time.monotonic()
    times = []
    seq = 0
    while seq < duration_s * 100:
        for t, (ch, n) in TOPICS.items():
            copies = 0 if t == 'daq/accel' and seq in drop else 2 if t == 'daq/encoders' and seq in repeat else 1
            for _ in range(copies):
                pubs[t].publish(block_to_msg(t0_ns + seq * 10_000_000, FS_HZ, seq, ch, data[t]))
                counts[pubs[t].topic_name] += 1
        times.append(time.monotonic())
        seq += 1
        delay = start + seq * 0.01 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.5)  # let reliable delivery finish before the publisher goes away
    print(json.dumps({'counts': counts, 'publish_monotonic_s': times}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()

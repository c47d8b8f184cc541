"""recorder: rosbag2 bags (rosbags, mcap or sqlite3) of every measured bench topic.

Subscribes raw (serialized CDR, written as is) to every topic under the node's
namespace, except ``<ns>/truth/**`` unless ``record_truth`` is true; topics
are discovered periodically or taken from the ``topics`` parameter. Counts
received messages and missing blocks (gaps in the block ``seq``) per topic and
reports them in the log, on ``~/status`` and in the bag (metadata custom_data
and the sidecar ``gear_bench.yaml``). Storage is flushed every
``flush_period_s`` of wall time (timestamps follow the node clock, i.e. /clock
with use_sim_time) so that a SIGKILL loses at most that much; see
docs/recording.md and ``gear-bench bag-recover``.
"""
import datetime
import importlib
import json
import os
import re
import socket
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from gear_bench.bags import recording
from gear_bench.node_support.common import BenchNode, NodeParameterError, ParamSpec, declare_parameters, run_node

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_SEQ = re.compile(rb'\|seq=(\d+)')

PARAMETERS = (
    ParamSpec('bag_path', '', 'bag directory to create; empty = ./gear_bench_<UTC time>'),
    ParamSpec('storage', 'mcap', 'rosbag2 storage (mcap or sqlite3; both SIGKILL-safe with bag-recover)',
              choices=tuple(STORAGES)),
    ParamSpec('record_truth', False, 'also record <ns>/truth/** (marked as truth in the bag)'),
    ParamSpec('topics', [], 'absolute topic names to record; [] = all under the namespace', kind='str[]'),
    ParamSpec('discovery_period_s', 0.5, 'topic discovery period [s]', min_value=0.01),
    ParamSpec('flush_period_s', 0.5, 'storage flush period [s]; a SIGKILL loses at most this much',
              min_value=0.01, max_value=1.0),
    ParamSpec('status_period_s', 1.0, '~/status report period [s]', min_value=0.01),
    ParamSpec('qos_depth', 1000, 'keep-last depth of every subscription [messages]', min_value=1),
)


def _qos_to_rosbags(q):
    """rclpy QoSProfile -> rosbags Qos (for the bag's offered_qos_profiles)."""
    def t(d):
        return QosTime(int(d.nanoseconds // 10**9), int(d.nanoseconds % 10**9))
    return Qos(QosHistory(int(q.history)), int(q.depth), QosReliability(int(q.reliability)),
               QosDurability(int(q.durability)), t(q.deadline), t(q.lifespan),
               QosLiveliness(int(q.liveliness)), t(q.liveliness_lease_duration),
               bool(q.avoid_ros_namespace_conventions))


def block_seq(data):
    """The ``seq`` of a serialized block message, or None if it is not a block."""
    m = _SEQ.search(bytes(data[:160]))
    return int(m.group(1)) if m else None


class TopicRecord:
    """Per-topic connection and counters."""

    def __init__(self, connection, truth):
        self.connection = connection
        self.truth = truth
        self.received = 0
        self.missing_blocks = 0
        self.repeated_blocks = 0      # seq not above the newest: a duplicate, or out of order
        self.first_seq = None
        self.last_seq = None

    def count(self, data):
        self.received += 1
        seq = block_seq(data)
        if seq is None:
            return
        if self.last_seq is None:
            self.first_seq = seq
        elif seq <= self.last_seq:
            self.repeated_blocks += 1
            return
        elif seq > self.last_seq + 1:
            self.missing_blocks += seq - self.last_seq - 1
        self.last_seq = seq


class Recorder(BenchNode):
    """Raw rosbag2 recorder of the bench namespace."""

    def __init__(self):
        super().__init__('recorder')
        p = vars(declare_parameters(self, PARAMETERS))
        self.namespace = self.get_namespace().rstrip('/')
        self.truth_prefix = self.namespace + '/truth/'
        self.own_prefix = self.get_fully_qualified_name() + '/'
        self.record_truth = p['record_truth']
        self.wanted = list(p['topics'] or [])
        for t in self.wanted:
            if not t.startswith('/'):
                raise NodeParameterError('recorder', 'topics', t, 'topic names must be absolute (start with /)')
            if t.startswith(self.truth_prefix) and not self.record_truth:
                raise NodeParameterError('recorder', 'topics', t, 'a truth topic needs record_truth:=true')
        self.depth = p['qos_depth']
        path = p['bag_path'] or 'gear_bench_' + datetime.datetime.now(
            datetime.timezone.utc).strftime('%Y%m%d_%H%M%S')
        self.bag_path = os.path.abspath(path)
        if os.path.exists(self.bag_path):
            raise NodeParameterError('recorder', 'bag_path', path, 'exists already; choose a new bag directory')
        self.storage = p['storage']
        self.typestore = get_typestore(Stores.ROS2_KILTED)
        self.writer = Writer(self.bag_path, version=9, storage_plugin=STORAGES[self.storage])
        self.writer.open()
        self.topics = {}
        self.subscriptions_ = []
        self.closed = False
        self.status_pub = self.create_publisher(DiagnosticArray, '~/status', 10)
        self._write_sidecar('recording')
        self.discover()
        wall = Clock(clock_type=ClockType.STEADY_TIME)   # flushing must not wait for /clock
        self.create_timer(p['discovery_period_s'], self.discover, clock=wall)
        self.create_timer(p['flush_period_s'], self.flush, clock=wall)
        self.create_timer(p['status_period_s'], self.report, clock=wall)
        self.get_logger().info('recording %s under %s/ (truth %s) to %s [%s]' % (
            ', '.join(self.wanted) or 'all topics', self.namespace,
            'included' if self.record_truth else 'excluded', self.bag_path, self.storage))

    def _wanted(self, topic):
        if topic in self.topics or topic.startswith(self.own_prefix):
            return False
        if self.wanted:
            return topic in self.wanted
        if not topic.startswith(self.namespace + '/'):
            return False
        return self.record_truth or not topic.startswith(self.truth_prefix)

    def discover(self):
        """Subscribe to wanted topics that have publishers."""
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic):
                continue
            if len(types) != 1:
                self.get_logger().warning('topic %s has several types %s: not recorded' % (topic, types))
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if pubs:
                self._subscribe(topic, types[0], pubs)

    def _subscribe(self, topic, msgtype, pubs):
        pkg, _, name = msgtype.split('/')
        try:
            cls = getattr(importlib.import_module(pkg + '.msg'), name)
            self.typestore.hash_rihs01(msgtype)
        except (ImportError, AttributeError, KeyError) as exc:
            self.get_logger().error('topic %s: type %s unknown here (%s): not recorded' % (topic, msgtype, exc))
            self.topics[topic] = None
            return
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in pubs)
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in pubs)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        conn = self.writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=[_qos_to_rosbags(i.qos_profile) for i in pubs])
        rec = TopicRecord(conn, topic.startswith(self.truth_prefix))
        self.topics[topic] = rec

        def callback(data, rec=rec):
            self.writer.write(rec.connection, self.get_clock().now().nanoseconds, data)
            rec.count(data)

        self.subscriptions_.append(self.create_subscription(cls, topic, callback, qos, raw=True))
        self.get_logger().info('recording %s [%s]%s' % (topic, msgtype, ' (TRUTH)' if rec.truth else ''))
        self._write_sidecar('recording')

    def flush(self):
        """Push buffered messages to disk (mcap: close the chunk; sqlite3: commit)."""
        storage = self.writer.storage
        if storage is None:
            return
        if self.storage == 'mcap':
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._write_sidecar('recording')

    def counts(self):
        """{topic: {type, type_hash, truth, received, missing_blocks, repeated_blocks, first_seq}}."""
        return {t: {'type': r.connection.msgtype, 'type_hash': r.connection.digest,
                    'truth': r.truth, 'received': r.received,
                    'missing_blocks': r.missing_blocks, 'repeated_blocks': r.repeated_blocks,
                    'first_seq': r.first_seq}
                for t, r in sorted(self.topics.items()) if r is not None}

    def report(self):
        """Publish the counts on ~/status."""
        counts = self.counts()
        missing = sum(c['missing_blocks'] for c in counts.values())
        repeated = sum(c['repeated_blocks'] for c in counts.values())
        st = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id=self.bag_path)
        st.level = DiagnosticStatus.WARN if missing or repeated else DiagnosticStatus.OK
        st.message = '%d topics, %d messages, %d missing blocks%s' % (
            len(counts), sum(c['received'] for c in counts.values()), missing,
            ', %d repeated (duplicate or out-of-order) blocks, recorded as received' % repeated if repeated else '')
        for t, c in counts.items():
            st.values.append(KeyValue(key=t + ' received[msg]', value=str(c['received'])))
            st.values.append(KeyValue(key=t + ' missing[block]', value=str(c['missing_blocks'])))
            st.values.append(KeyValue(key=t + ' repeated[block]', value=str(c['repeated_blocks'])))
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)

    def _write_sidecar(self, state):
        recording.write_sidecar(self.bag_path, {
            'state': state, 'storage': self.storage, 'namespace': self.namespace or '/',
            'truth_recorded': self.record_truth, 'topics': self.counts(),
            'recorder': {'host': socket.gethostname(), 'pid': os.getpid()}})

    def close(self):
        """Write metadata (custom_data: truth topics, counts) and close the bag."""
        if self.closed:
            return
        self.closed = True
        counts = self.counts()
        w = self.writer
        w.set_custom_data(recording.TRUTH_KEY, ','.join(t for t, c in counts.items() if c['truth']))
        w.set_custom_data(recording.COUNTS_KEY, json.dumps(counts, sort_keys=True))
        w.close()
        self._write_sidecar('closed')
        for t, c in counts.items():
            self.get_logger().info('%s: %d messages, %d missing blocks%s' % (
                t, c['received'], c['missing_blocks'], ' (TRUTH)' if c['truth'] else ''))
        self.get_logger().info('bag closed: %s' % self.bag_path)


def main(args=None):
    """Record until SIGINT/SIGTERM, then close the bag (signals only set a flag,
    so a write is never interrupted half-way; run_node)."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    sys.exit(main())

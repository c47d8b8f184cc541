"""foxglove_bridge node: the bench topics over the Foxglove WebSocket protocol (foxglove-sdk).

Subscribes to the dashboard's measured topics (gear_bench.dashboard.state;
never ``truth/*``) and logs them as JSON channels that Foxglove's panels
plot directly (topic names as on the bench, ``/bench/...``):

* blocks (``daq/encoders``, ``daq/torque``, ``daq/accel``, ``drive/block``,
  ``brake/block``, ``analysis/dte``): one message per block with its bench
  time, sample rate, ``seq`` and every channel decoded by name (unit in the
  key: ``input_torque_n_m``) as the block mean, plus ``dte_m`` as an array
  (decimated to ``DTE_POINTS``) on ``analysis/dte``;
* spectra (``analysis/*_spectrum``): ``frequency_hz``, ``mesh_order`` and
  ``amplitude_<unit>`` arrays (Plot panel: x axis ``frequency_hz``);
* ``analysis/metrics`` and the statuses: level, message, values by key;
* ``foxglove_bridge/status``: what this bridge dropped and why.

Binds 127.0.0.1 unless ``host`` says otherwise; read-only unless
``allow_control``: then a client may publish JSON ``{"data": x}`` on
``drive/setpoint_rpm`` or ``brake/setpoint_nm`` (forwarded as
std_msgs/Float64, the interlocks decide); any other client message is
dropped and counted, never a crash.
"""
import json
import math
import sys
import threading

import foxglove
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.websocket import Capability
from std_msgs.msg import Float64, Float64MultiArray

from gear_bench.dashboard.server import CONTROL_KEYS
from gear_bench.dashboard.state import (BLOCK_TOPICS, LEVELS, SPECTRUM_TOPICS, STATUS_TOPICS, parse_spectrum_label,
                                        spectrum_unit, status_fields)
from gear_bench.node_support.common import BenchNode, NodeParameterError, ParamSpec, declare_parameters, run_node
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, msg_to_block

PARAMETERS = (
    ParamSpec('host', '127.0.0.1', 'address the Foxglove WebSocket server binds (127.0.0.1: this machine only)'),
    ParamSpec('port', 8765, 'TCP port of the Foxglove WebSocket server (Foxglove\'s usual port)', min_value=0,
              max_value=65535),
    ParamSpec('allow_control', False, 'let clients publish drive/brake setpoints (the interlocks still apply) [-]'),
)

#: Block topics logged by the bridge (the dashboard's, plus the raw acceleration).
BRIDGED_BLOCKS = BLOCK_TOPICS + ('daq/accel',)
#: Points of the DTE array per analysis/dte message.
DTE_POINTS = 100


def channel_key(name):
    """``'input_torque[N*m]'`` -> ``'input_torque_n_m'`` (the unit in the key, JSON-friendly)."""
    base, _, unit = name.partition('[')
    unit = unit.rstrip(']').lower().replace('*', '_').replace('/', '_per_').replace('^', '').replace('-', '')
    return base + ('_' + unit if unit else '')


def _schema(title, properties):
    return {'type': 'object', 'title': title, 'properties': properties}


_NUMBER = {'type': 'number'}
_ARRAY = {'type': 'array', 'items': {'type': 'number'}}


def _float_or_text(value):
    try:
        return float(value)
    except ValueError:
        return value


class _Listener(foxglove.ServerListener):
    """The SDK's callbacks (defaults: ignore) with the client-publish ones handed to the bridge."""

    def __init__(self, bridge):
        self.bridge = bridge

    def on_client_advertise(self, client, channel):
        self.bridge.on_client_advertise(client, channel)

    def on_client_unadvertise(self, client, client_channel_id):
        self.bridge.on_client_unadvertise(client, client_channel_id)

    def on_message_data(self, client, client_channel_id, data):
        self.bridge.on_message_data(client, client_channel_id, data)


class FoxgloveBridge(BenchNode):
    """Bench topics -> foxglove-sdk channels (module docstring)."""

    def __init__(self):
        super().__init__('foxglove_bridge')
        self.params = p = declare_parameters(self, PARAMETERS)
        self.ns = self.get_namespace().rstrip('/')
        self.counters = {'logged': 0, 'dropped_client_messages': 0, 'setpoints_sent': 0}
        self._lock = threading.Lock()
        self.channels = {}
        self.setpoint_pubs = {t: self.create_publisher(Float64, t, DEFAULT_QOS) for t in CONTROL_KEYS.values()} \
            if p.allow_control else {}
        self.client_channels = {}          # client channel id -> setpoint topic (or None: not accepted)
        try:
            self.server = foxglove.start_server(
                name='gear_bench', host=p.host, port=p.port, server_listener=_Listener(self),
                capabilities=[Capability.ClientPublish] if p.allow_control else [],
                supported_encodings=['json'] if p.allow_control else None)
        except Exception as exc:    # the SDK raises its own error types for a busy port
            raise NodeParameterError('foxglove_bridge', 'port', p.port, 'a free port on %s (%s)' % (p.host, exc))
        for topic in BRIDGED_BLOCKS:
            self.create_subscription(Float64MultiArray, topic, lambda m, t=topic: self._on_block(t, m), BLOCK_QOS)
        for topic in SPECTRUM_TOPICS:
            self.create_subscription(Float64MultiArray, topic, lambda m, t=topic: self._on_spectrum(t, m),
                                     DEFAULT_QOS)
        for topic in STATUS_TOPICS:
            self.create_subscription(DiagnosticArray, topic, lambda m, t=topic: self._on_status(t, m), DEFAULT_QOS)
        self.status_channel = self._channel('foxglove_bridge/status', _schema('bridge counters', {}))
        self.create_timer(1.0, self._publish_counters)
        print('foxglove_bridge: ws://%s:%d (%s)' % (p.host, self.server.port,
                                                     'clients may publish setpoints' if p.allow_control
                                                     else 'read-only'), flush=True)

    # ---- bench -> Foxglove ---------------------------------------------------
    def _channel(self, topic, schema):
        full = '%s/%s' % (self.ns, topic)
        if full not in self.channels:
            self.channels[full] = foxglove.Channel(full, schema=schema, message_encoding='json')
        return self.channels[full]

    def _log(self, channel, doc, t_ns):
        channel.log(doc, log_time=int(t_ns))
        self.counters['logged'] += 1

    def _on_block(self, topic, msg):
        b = msg_to_block(msg)
        doc = {'t0_s': b.t0_ns * 1e-9, 'fs_hz': b.fs_hz, 'seq': b.seq}
        for i, name in enumerate(b.channels):
            doc[channel_key(name)] = float(np.mean(b.data[:, i]))
        props = {k: _NUMBER for k in doc}
        if topic == 'analysis/dte':
            step = max(1, b.n_samples // DTE_POINTS)
            doc['dte_array_m'] = b.data[::step, 0].tolist()
            doc['t_array_s'] = (b.t0_ns * 1e-9 + np.arange(0, b.n_samples, step) / b.fs_hz).tolist()
            props.update(dte_array_m=_ARRAY, t_array_s=_ARRAY)
        self._log(self._channel(topic, _schema(topic + ' block (channel means)', props)), doc, b.t0_ns)

    def _on_spectrum(self, topic, msg):
        axis = parse_spectrum_label(msg.layout.dim[0].label)
        unit = spectrum_unit(msg)
        amp = np.asarray(msg.data, float)
        freq = axis.get('f0_hz', 0.0) + axis.get('df_hz', 0.0) * np.arange(amp.size)
        fm = axis.get('mesh_frequency_hz', float('nan'))
        doc = {'frequency_hz': freq.tolist(), 'amplitude_' + channel_key('x[%s]' % unit)[2:]: amp.tolist(),
               'mesh_frequency_hz': fm if math.isfinite(fm) else None,
               'mesh_order': (freq / fm).tolist() if math.isfinite(fm) and fm > 0 else []}
        props = {k: (_ARRAY if isinstance(v, list) else _NUMBER) for k, v in doc.items()}
        self._log(self._channel(topic, _schema(topic, props)), doc, self.get_clock().now().nanoseconds)

    def _on_status(self, topic, msg):
        if topic == 'analysis/condition_indicators':     # one status per TSA: {tsa: {indicator: value}}
            doc = {st.name.rsplit('/', 1)[-1]: {kv.key: _float_or_text(kv.value) for kv in st.values}
                   for st in msg.status}
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            self._log(self._channel(topic, _schema(topic, {k: {'type': 'object'} for k in doc})), doc, stamp)
            return
        level, message, raw, t_ns = status_fields(msg)
        values = {}
        for key, value in raw.items():
            try:
                values[key] = float(value)
            except ValueError:
                values[key] = value
        doc = {'level': level, 'level_name': LEVELS.get(level, str(level)), 'name': msg.status[0].name,
               'message': message, 'values': values}
        self._log(self._channel(topic, _schema(topic, {'level': _NUMBER, 'message': {'type': 'string'}})), doc,
                  t_ns)

    def _publish_counters(self):
        with self._lock:
            doc = dict(self.counters)
        self.status_channel.log(doc)

    # ---- Foxglove clients -> bench (through _Listener) ---------------------------
    def on_client_advertise(self, client, channel):
        topic = channel.topic.rsplit('/', 2)
        rel = '/'.join(topic[-2:])
        with self._lock:
            self.client_channels[(client.id, channel.id)] = rel if (
                rel in self.setpoint_pubs and channel.encoding == 'json') else None

    def on_client_unadvertise(self, client, client_channel_id):
        with self._lock:
            self.client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id, data):
        """A client's message: a setpoint ``{"data": x}`` on an accepted channel, else dropped and counted."""
        with self._lock:
            topic = self.client_channels.get((client.id, client_channel_id))
        try:
            if topic is None:
                raise ValueError('not a setpoint channel')
            doc = json.loads(bytes(data).decode('utf-8'), parse_constant=lambda c: float('nan'))
            value = doc['data'] if isinstance(doc, dict) and set(doc) == {'data'} else None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError('not {"data": <finite number>}')
        except (ValueError, UnicodeDecodeError, TypeError):
            with self._lock:
                self.counters['dropped_client_messages'] += 1
            return
        self.setpoint_pubs[topic].publish(Float64(data=float(value)))
        with self._lock:
            self.counters['setpoints_sent'] += 1

    def close(self):
        self.server.stop()


def main(args=None):
    return run_node(FoxgloveBridge, args)


if __name__ == '__main__':
    sys.exit(main())

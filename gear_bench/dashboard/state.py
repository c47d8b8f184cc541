"""What the dashboard shows: the bench's measured topics folded into one JSON snapshot.

Fed by the dashboard node (live, from the bench topics) and by the bag
replay (the same messages read from a bag and analysed in-process); no ROS
import. Everything here is measured (never ``truth/*``). Units are in every
key. The snapshot (``snapshot()``) is what the page draws:

* ``dte``: the analyzer's encoder DTE over the last ``trace_s`` seconds
  (``t_s`` bench time, ``pinion_angle_rad`` from the encoder block of the
  same t0, ``dte_m``), decimated to at most ``TRACE_POINTS``; with a
  predictor, ``predicted_dte_m`` on the same time axis.
* ``spectra``: the DTE and acceleration amplitude spectra with their
  frequency axis (``f0_hz``, ``df_hz``) and the mesh frequency; the page
  derives the mesh-order axis and marks fm harmonics and shaft-order
  sidebands from ``metrics`` (pinion and wheel frequencies).
* ``series``: speed, torques and their setpoints (drive/brake command
  blocks), the residual RMS over the last ``series_s`` seconds.
* ``status``: drive, brake, gear_pair, analyzer: level, message, values;
  ``alarms``: the newest refusals and alarms (rejections, watchdog,
  interlocks) with the bench time they were seen.
* ``indicators``: the analyzer's newest condition indicators, ``{tsa: {key: value}}``
  (``analysis/condition_indicators``).
* ``order_track``: the acceleration's mesh harmonics 1..``ORDER_TRACK_HARMONICS`` against the
  pinion speed, one point per acceleration spectrum while the shafts turn: a live
  order-vs-speed map of a sweep (``pinion_speed_rpm``, ``amplitude_m_s2[k-1]``).
* ``start_time_s``: bench time of the first sample seen: the page's time axes count from it.
"""
import collections
import math
import threading
import time

import numpy as np

from gear_model.bench import blocks

__all__ = ['DashboardState', 'parse_spectrum_label', 'status_fields', 'spectrum_unit', 'feed', 'BLOCK_TOPICS',
           'SPECTRUM_TOPICS', 'STATUS_TOPICS', 'TRACE_POINTS', 'LEVELS']

#: Most points of the DTE trace sent to the page.
TRACE_POINTS = 2500
#: Level names of diagnostic_msgs/DiagnosticStatus.
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: Newest alarms kept.
MAX_ALARMS = 20
#: Mesh harmonics of the live order-vs-speed track.
ORDER_TRACK_HARMONICS = 8
#: Points of the order track kept (one per acceleration spectrum, 4 Hz: 10 minutes).
ORDER_TRACK_POINTS = 2400


def parse_spectrum_label(label):
    """``'frequency|f0_hz=0|df_hz=2.5|mesh_frequency_hz=210'`` -> {'f0_hz': 0.0, 'df_hz': 2.5, ...}."""
    out = {}
    for item in label.split('|')[1:]:
        key, _, value = item.partition('=')
        try:
            out[key] = float(value)
        except ValueError:
            out[key] = float('nan')
    return out


#: measured block topics the dashboard reads (relative to the bench namespace)
BLOCK_TOPICS = ('analysis/dte', 'daq/encoders', 'daq/torque', 'drive/block', 'brake/block')
#: spectra (Float64MultiArray, frequency axis in the label) -> key
SPECTRUM_TOPICS = {'analysis/dte_spectrum': 'dte', 'analysis/accel_spectrum': 'accel'}
#: DiagnosticArray topics -> name on the page ('analyzer' = analysis/metrics)
STATUS_TOPICS = {'drive/status': 'drive', 'brake/status': 'brake', 'gear_pair/status': 'gear_pair',
                 'analysis/metrics': 'analyzer', 'analysis/condition_indicators': 'indicators'}


def _block(msg):
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    return blocks.decode(dims, np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else [])


def status_fields(msg):
    """``(level, message, {key: value}, stamp_ns)`` of a one-status DiagnosticArray (rclpy or rosbags)."""
    st = msg.status[0]
    level = st.level if isinstance(st.level, int) else ord(st.level)
    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    return level, st.message, {kv.key: kv.value for kv in st.values}, stamp


def spectrum_unit(msg):
    """The amplitude unit of a spectrum message (``dim[1]`` label ``channel|amplitude[<unit>]``)."""
    dims = msg.layout.dim
    return dims[1].label.split('[', 1)[-1].rstrip(']') if len(dims) > 1 else ''


def feed(state, topic, msg):
    """Give ``state`` one message of ``topic`` (relative to the bench namespace, or ``'predicted'`` for a
    predictor's block); rclpy and rosbags messages alike. False for a topic the dashboard does not read."""
    if topic in SPECTRUM_TOPICS:
        state.on_spectrum(SPECTRUM_TOPICS[topic], msg.layout.dim[0].label, msg.data, spectrum_unit(msg))
    elif topic == 'analysis/metrics':
        state.on_metrics(*status_fields(msg))
    elif topic == 'analysis/condition_indicators':
        state.on_indicators({st.name.rsplit('/', 1)[-1]: {kv.key: kv.value for kv in st.values}
                             for st in msg.status})
    elif topic in STATUS_TOPICS:
        state.on_status(STATUS_TOPICS[topic], *status_fields(msg))
    elif topic in BLOCK_TOPICS or topic == 'predicted':
        b = _block(msg)
        if topic == 'analysis/dte':
            state.on_dte(b.t0_ns, b.fs_hz, b.channel('dte[m]'))
        elif topic == 'predicted':
            state.on_predicted(b.t0_ns, b.fs_hz, b.channel('dte[m]'))
        elif topic == 'daq/encoders':
            state.on_encoders(b.t0_ns, b.channel('pinion_angle[rad]'))
        elif topic == 'daq/torque':
            state.on_torque(b.t0_ns, b.fs_hz, b.channel('input_torque[N*m]'), b.channel('output_torque[N*m]'),
                            b.channel('input_speed[rpm]'))
        elif topic == 'drive/block':
            state.on_drive_command(b.channel('speed_reference[rpm]')[0], b.channel('drive_enabled[-]')[0] > 0.5)
        else:
            state.on_brake_command(b.channel('brake_torque[N*m]')[0])
    else:
        return False
    return True


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _number(text):
    """A status value as a number (None for NaN), else the text."""
    try:
        return _finite(text)
    except (TypeError, ValueError):
        return text


class DashboardState:
    """Thread-safe fold of the bench messages into the page's snapshot (module docstring).

    Parameters
    ----------
    trace_s : float
        Length of the DTE trace [s of bench time].
    teeth : (int, int), optional
        (z1, z2): the page marks the wheel-order sidebands with them.
    clock : str
        'wall' (a real-time bench: bench time is this machine's clock, the page measures
        acquisition -> drawn), 'sim' (lockstep: from the dashboard's reception) or 'bag'.
    series_s : float
        Length of the speed/torque/residual series [s of bench time].
    """

    def __init__(self, trace_s=0.5, series_s=60.0, teeth=None, clock='wall'):
        self.teeth = None if teeth is None else [int(teeth[0]), int(teeth[1])]
        self.clock = clock
        self.trace_s = float(trace_s)
        self.series_s = float(series_s)
        self._lock = threading.Lock()
        self._dte = collections.deque()          # (t0_ns, fs_hz, dte array)
        self._predicted = collections.deque()    # (t0_ns, fs_hz, dte array)
        self._angles = {}                        # t0_ns -> pinion angle array (encoder block)
        self._spectra = {}
        self._metrics = {'level': 'STALE', 'message': 'no analyzer metrics yet', 'values': {}}
        self._series = collections.deque()       # dicts, one per torque block sample point
        self._commands = {'speed_setpoint_rpm': None, 'brake_setpoint_nm': None}
        self._status = {}
        self._alarms = collections.deque(maxlen=MAX_ALARMS)
        self._last_alarm = {}
        self._indicators = {}
        self._order_track = collections.deque(maxlen=ORDER_TRACK_POINTS)
        self.newest_ns = None
        self.start_ns = None                     # bench time of the first sample seen
        self.received_wall_s = None              # wall time the newest measured block came
        self.counters = {'messages': 0}

    def clear(self):
        """Forget everything received (a replay that seeks)."""
        self.__init__(self.trace_s, self.series_s, self.teeth, self.clock)

    # ---- inputs ---------------------------------------------------------
    def _trim(self, queue, newest_ns, span_s):
        while queue and newest_ns - queue[0][0] > span_s * 1e9:
            queue.popleft()

    def on_dte(self, t0_ns, fs_hz, dte_m):
        """An ``analysis/dte`` block."""
        with self._lock:
            self._dte.append((int(t0_ns), float(fs_hz), np.asarray(dte_m, float)))
            self._trim(self._dte, t0_ns, self.trace_s)
            for key in [k for k in self._angles if t0_ns - k > 2 * self.trace_s * 1e9]:
                del self._angles[key]
            self._newest(t0_ns + len(dte_m) / fs_hz * 1e9, t0_ns)

    def on_encoders(self, t0_ns, pinion_angle_rad):
        """A ``daq/encoders`` block (its pinion angle gives the trace's angle axis)."""
        with self._lock:
            self._angles[int(t0_ns)] = np.asarray(pinion_angle_rad, float)

    def on_predicted(self, t0_ns, fs_hz, dte_m):
        """A predictor's ``predicted`` block (its ``dte[m]``)."""
        with self._lock:
            self._predicted.append((int(t0_ns), float(fs_hz), np.asarray(dte_m, float)))
            self._trim(self._predicted, t0_ns, self.trace_s)

    def on_spectrum(self, key, label, amplitude, unit):
        """``analysis/<key>_spectrum`` (key 'dte' or 'accel')."""
        axis = parse_spectrum_label(label)
        with self._lock:
            self._spectra[key] = {'f0_hz': axis.get('f0_hz', 0.0), 'df_hz': axis.get('df_hz', 0.0),
                                  'mesh_frequency_hz': _finite(axis.get('mesh_frequency_hz', float('nan'))),
                                  'unit': unit, 'amplitude': [float(a) for a in amplitude]}
            if key == 'accel':
                self._track_orders(self._spectra[key])

    def on_indicators(self, statuses):
        """``analysis/condition_indicators``: ``{tsa: {key: text}}`` (numbers parsed)."""
        with self._lock:
            self._indicators = {tsa: {k: _number(v) for k, v in values.items()} for tsa, values in statuses.items()}

    def _track_orders(self, spectrum):
        """One order-track point from an acceleration spectrum at the analyzer's speed; caller holds the lock."""
        v = self._metrics.get('values') or {}
        fm, f1 = spectrum.get('mesh_frequency_hz'), v.get('pinion_frequency_hz')
        df, amp = spectrum['df_hz'], spectrum['amplitude']
        if not (fm and f1 and df) or f1 <= 0 or fm <= 0:
            return
        bins = [int(round((k * fm - spectrum['f0_hz']) / df)) for k in range(1, ORDER_TRACK_HARMONICS + 1)]
        self._order_track.append({'pinion_speed_rpm': 60.0 * f1,
                                  'amplitude': [amp[b] if 0 <= b < len(amp) else None for b in bins]})

    def on_metrics(self, level, message, values, t_ns):
        """``analysis/metrics``: the analyzer's level, message and values (strings parsed to numbers)."""
        parsed = {k: _number(v) for k, v in values.items()}
        with self._lock:
            self._metrics = {'level': LEVELS.get(level, str(level)), 'message': message, 'values': parsed}
            residual = parsed.get('residual_rms_m')
            if residual is not None and self._series:
                self._series[-1]['residual_rms_m'] = residual
            self._alarm('analyzer', level, message, t_ns)

    def on_torque(self, t0_ns, fs_hz, input_torque_nm, output_torque_nm, input_speed_rpm):
        """A ``daq/torque`` block: one series point (block mean) per block."""
        point = {'t_s': t0_ns * 1e-9, 'pinion_speed_rpm': float(np.mean(input_speed_rpm)),
                 'input_torque_nm': float(np.mean(input_torque_nm)),
                 'output_torque_nm': float(np.mean(output_torque_nm)),
                 'residual_rms_m': None}
        with self._lock:
            point.update(self._commands)
            self._series.append(point)
            while self._series and point['t_s'] - self._series[0]['t_s'] > self.series_s:
                self._series.popleft()
            self._newest(t0_ns + len(input_torque_nm) / fs_hz * 1e9, t0_ns)

    def on_drive_command(self, speed_reference_rpm, enabled):
        with self._lock:
            self._commands['speed_setpoint_rpm'] = float(speed_reference_rpm) if enabled else 0.0

    def on_brake_command(self, brake_torque_nm):
        with self._lock:
            self._commands['brake_setpoint_nm'] = float(brake_torque_nm)

    def on_status(self, name, level, message, values, t_ns):
        """``drive/status``, ``brake/status``, ``gear_pair/status`` (name 'drive', 'brake', 'gear_pair')."""
        with self._lock:
            self._status[name] = {'level': LEVELS.get(level, str(level)), 'message': message,
                                  'values': dict(values), 't_s': t_ns * 1e-9}
            self._alarm(name, level, message, t_ns)
            rejection = values.get('last_rejection')
            if rejection:
                self._alarm(name, 1, 'refused: ' + rejection, t_ns, key=(name, 'rejection', values.get('rejections')))

    def _alarm(self, source, level, message, t_ns, key=None):
        """Remember a non-OK state once, when a source's level changes (a refusal: once per rejection);
        caller holds the lock."""
        key = key or (source, 'level')
        if level == 0:
            self._last_alarm.pop(key, None)
            return
        if self._last_alarm.get(key) == level:
            return
        self._last_alarm[key] = level
        self._alarms.append({'source': source, 'level': LEVELS.get(level, str(level)), 'message': message,
                             't_s': t_ns * 1e-9, 'wall_time_s': time.time()})

    def _newest(self, t_ns, t0_ns=None):
        """A block of samples ``t0_ns`` .. ``t_ns`` came; caller holds the lock."""
        self.counters['messages'] += 1
        first = int(t_ns if t0_ns is None else t0_ns)
        if self.start_ns is None or first < self.start_ns:
            self.start_ns = first
        if self.newest_ns is None or t_ns > self.newest_ns:
            self.newest_ns = int(t_ns)
            self.received_wall_s = time.time()

    # ---- output ---------------------------------------------------------
    def _trace(self, blocks, with_angle):
        if not blocks:
            return {'t_s': [], 'dte_m': [], 'pinion_angle_rad': []}
        t = np.concatenate([t0 * 1e-9 + np.arange(d.size) / fs for t0, fs, d in blocks])
        y = np.concatenate([d for _, _, d in blocks])
        ang = None
        if with_angle:
            parts = [self._angles.get(t0) for t0, _, d in blocks]
            if all(p is not None and p.size == d.size for p, (_, _, d) in zip(parts, blocks)):
                ang = np.concatenate(parts)
        step = max(1, int(math.ceil(t.size / TRACE_POINTS)))
        out = {'t_s': t[::step].tolist(), 'dte_m': y[::step].tolist()}
        out['pinion_angle_rad'] = [] if ang is None else ang[::step].tolist()
        return out

    def snapshot(self):
        """The page's JSON-ready state (module docstring)."""
        with self._lock:
            dte = self._trace(list(self._dte), True)
            predicted = self._trace(list(self._predicted), False)
            if predicted['t_s'] and dte['t_s']:
                dte['predicted_dte_m'] = np.interp(dte['t_s'], predicted['t_s'], predicted['dte_m'],
                                                   left=np.nan, right=np.nan).tolist()
                dte['predicted_dte_m'] = [None if math.isnan(v) else v for v in dte['predicted_dte_m']]
            series = {k: [p[k] for p in self._series] for k in
                      ('t_s', 'pinion_speed_rpm', 'speed_setpoint_rpm', 'input_torque_nm', 'output_torque_nm',
                       'brake_setpoint_nm', 'residual_rms_m')}
            return {'bench_time_s': None if self.newest_ns is None else self.newest_ns * 1e-9,   # newest sample
                    'received_wall_time_s': self.received_wall_s, 'snapshot_wall_time_s': time.time(),
                    'dte': dte, 'spectra': dict(self._spectra), 'metrics': dict(self._metrics),
                    'series': series, 'status': dict(self._status), 'alarms': list(self._alarms),
                    'teeth': self.teeth, 'clock': self.clock,
                    'start_time_s': None if self.start_ns is None else self.start_ns * 1e-9,
                    'indicators': dict(self._indicators),
                    'order_track': {'pinion_speed_rpm': [p['pinion_speed_rpm'] for p in self._order_track],
                                    'amplitude_m_s2': [[p['amplitude'][k] for p in self._order_track]
                                                       for k in range(ORDER_TRACK_HARMONICS)]},
                    'counters': dict(self.counters)}

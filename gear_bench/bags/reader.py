"""Read a gear_bench bag (rosbag2, sqlite3 or mcap) into per-topic sample arrays.

Every sample's time comes from its block's labels (``t0_ns + k / fs_hz``,
see :mod:`gear_model.bench.blocks`), never from the bag's receive time. The topic
contract is docs/design.md; any producer that follows it can be read (the
bench's recorder, ``ros2 bag record``, :mod:`gear_bench.bags.synthesis`).

Problems are reported, never passed on as numbers: a missing measured topic,
a wrong message type, a missing channel, malformed labels, NaN/inf samples,
overlapping blocks or a bag shorter than one wheel revolution raise
:class:`BagError` (naming the topic, the value and the fix); dropped blocks
(``seq`` gaps) and time gaps become warnings in :attr:`BagData.warnings`.
Ground-truth topics (``<ns>/truth/**`` or marked so in the bag) are refused
unless ``include_truth=True``.

Examples
--------
>>> from gear_bench.bags.reader import read_bag          # doctest: +SKIP
>>> bag = read_bag('runs/bench_bag')                     # doctest: +SKIP
>>> enc = bag.topics['/bench/daq/encoders']              # doctest: +SKIP
>>> enc.time_ns[:2], enc.channel('pinion_angle')[:2]     # doctest: +SKIP
"""
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from gear_bench.bags import recording
from gear_model.bench import blocks
from gear_model.bench import chain
from gear_model.bench.actuators import DRIVE_BLOCK_CHANNELS
from gear_model.analysis.measurement import Measurement
from gear_model.physics.parameters import ParameterError

__all__ = ['BagError', 'TopicSamples', 'BagData', 'read_bag', 'load_measurement', 'available_memory_bytes',
           'BLOCK_TYPE', 'REQUIRED_TOPICS', 'OPTIONAL_TOPICS']

BLOCK_TYPE = 'std_msgs/msg/Float64MultiArray'
#: measured block topics (relative to the namespace) and the channels read from them
REQUIRED_TOPICS = {
    'daq/encoders': ('pinion_angle[rad]', 'wheel_angle[rad]'),
    'daq/torque': ('input_torque[N*m]', 'output_torque[N*m]', 'input_speed[rpm]', 'output_speed[rpm]'),
    'daq/accel': ('accel_loa[m/s^2]',),
}
OPTIONAL_TOPICS = {
    'drive/block': DRIVE_BLOCK_CHANNELS,
    'brake/block': ('brake_torque[N*m]',),
}


class BagError(ValueError):
    """The bag cannot be analysed; the message names the topic/field, the value and the fix."""


@dataclass(frozen=True)
class TopicSamples:
    """All samples of one block topic, concatenated in time order.

    Attributes
    ----------
    topic : str
    channels : tuple of str
        ``name[unit]`` per column.
    time_ns : ndarray of int64
        Exact acquisition time of every sample [ns].
    data : ndarray, shape (n_samples, n_channels)
    fs_hz : int
        Sample rate [Hz].
    n_blocks : int
    dropped_blocks : int
        Blocks missing according to ``seq``.
    gaps : list of (int, int)
        ``(index, missing_ns)``: sample ``index`` starts after a time gap.
    """

    topic: str
    channels: tuple
    time_ns: np.ndarray
    data: np.ndarray
    fs_hz: int
    n_blocks: int
    dropped_blocks: int
    gaps: list

    def channel(self, name):
        """Column ``name`` (with or without its ``[unit]``)."""
        for i, c in enumerate(self.channels):
            if c == name or c.split('[', 1)[0] == name.split('[', 1)[0]:
                return self.data[:, i]
        raise BagError('%s has no channel %r (it has %s)' % (self.topic, name, ', '.join(self.channels)))

    @property
    def time_s(self):
        return (self.time_ns - self.time_ns[0]) * 1e-9


@dataclass
class BagData:
    """Decoded bag: ``topics`` {name: TopicSamples}, ``namespace``, ``storage``, ``warnings``,
    ``sensor_parameters`` {node: {parameter: value}} recorded on ``daq/sensor_parameters``."""

    path: str
    namespace: str
    storage: str
    topics: dict
    warnings: list = field(default_factory=list)
    sensor_parameters: dict = field(default_factory=dict)

    def measured(self, relative):
        """TopicSamples of ``<namespace>/<relative>`` (e.g. 'daq/encoders')."""
        return self.topics[self.namespace + '/' + relative]


def _storage(path):
    files = os.listdir(path)
    if any(f.endswith('.mcap') for f in files):
        return 'mcap'
    if any(f.endswith('.db3') for f in files):
        return 'sqlite3'
    raise BagError('bag %s holds no .mcap or .db3 file: give the rosbag2 directory' % path)


def _truth_marked(path):
    meta_path = os.path.join(path, 'metadata.yaml')
    with open(meta_path) as f:
        meta = yaml.safe_load(f) or {}
    custom = (meta.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
    return recording.truth_topics(custom, recording.read_sidecar(path))


def _namespace(topic_names):
    found = sorted(t[:-len('/daq/encoders')] for t in topic_names if t.endswith('/daq/encoders'))
    if not found:
        raise BagError('the bag has no <ns>/daq/encoders topic (topics: %s): record the bench\'s '
                       'measured topics (docs/design.md topic contract)' % (', '.join(sorted(topic_names)) or 'none'))
    if len(found) > 1:
        raise BagError('the bag holds several benches (%s): split it per namespace' % ', '.join(found))
    return found[0]


def _drop_repeats(topic, decoded, warnings):
    """Blocks sorted by seq with exact repeats (a block delivered twice) removed, with a warning;
    two different blocks of one seq are an error (two recordings mixed)."""
    decoded.sort(key=lambda b: (b.seq, b.t0_ns))
    kept, repeats = [decoded[0]], 0
    for b in decoded[1:]:
        last = kept[-1]
        if b.seq != last.seq:
            kept.append(b)
        elif b.t0_ns == last.t0_ns and b.channels == last.channels and np.array_equal(b.data, last.data):
            repeats += 1
        else:
            raise BagError('%s: two different blocks with seq=%d (t0_ns %d and %d): the bag mixes two '
                           'recordings (two benches publishing on one namespace?); record each bench in its '
                           'own namespace or ROS_DOMAIN_ID' % (topic, b.seq, last.t0_ns, b.t0_ns))
    if repeats:
        warnings.append('%s: %d block(s) recorded twice (identical repeats, kept once)' % (topic, repeats))
    return kept


def _assemble(topic, decoded, warnings):
    """Blocks of one topic -> TopicSamples, checking framing, NaN, seq and time gaps."""
    decoded = _drop_repeats(topic, decoded, warnings)
    first = decoded[0]
    for b in decoded:
        if b.channels != first.channels:
            raise BagError('%s: block seq=%d has channels %s, the first block %s: one layout per topic'
                           % (topic, b.seq, ','.join(b.channels), ','.join(first.channels)))
        if b.fs_hz != first.fs_hz:
            raise BagError('%s: block seq=%d has fs_hz=%d, the first block %d' % (topic, b.seq, b.fs_hz, first.fs_hz))
        bad = np.argwhere(~np.isfinite(b.data))
        if bad.size:
            i, c = bad[0]
            raise BagError('%s: channel %s is %s at t=%.6f s (block seq=%d): the measurement holds '
                           'NaN/inf samples; repair or cut the bag' % (
                               topic, b.channels[c], b.data[i, c], (b.t0_ns + i * b.period_ns) * 1e-9, b.seq))
    t0 = np.array([b.t0_ns for b in decoded], dtype=np.int64)
    seq = np.array([b.seq for b in decoded], dtype=np.int64)
    n = np.array([b.n_samples for b in decoded], dtype=np.int64)
    if len(decoded) > 1 and np.all(n == 1):
        # one sample per block (PLC scan): the block period is the t0 spacing, not 1/fs_hz
        step = int(np.median(np.diff(t0) // np.diff(seq)))
        expected = t0[:-1] + step * np.diff(seq)
    else:
        expected = t0[:-1] + n[:-1] * first.period_ns
    late = t0[1:] - expected
    if np.any(late < 0):
        i = int(np.flatnonzero(late < 0)[0])
        raise BagError('%s: block seq=%d starts at t0_ns=%d, before the previous block ends (%d): '
                       'overlapping blocks' % (topic, seq[i + 1], t0[i + 1], expected[i]))
    missing = np.diff(seq) - 1
    dropped = int(missing.sum())
    if dropped:
        i = int(np.flatnonzero(missing)[0])
        warnings.append('%s: %d block(s) dropped after seq=%d (t=%.3f s)%s; no segment spans a gap'
                        % (topic, missing[i], seq[i], expected[i] * 1e-9,
                           '' if np.count_nonzero(missing) == 1 else
                           ', %d drops in all (%d blocks)' % (np.count_nonzero(missing), dropped)))
    jumps = np.flatnonzero((late > 0) & (missing == 0))
    if jumps.size:
        i = int(jumps[0])
        warnings.append('%s: time gap of %.6f s after seq=%d (t=%.3f s)%s; no segment spans a gap'
                        % (topic, late[i] * 1e-9, seq[i], expected[i] * 1e-9,
                           '' if jumps.size == 1 else ', %d time gaps in all' % jumps.size))
    starts = np.concatenate([[0], np.cumsum(n)[:-1]])
    gaps = [(int(starts[i + 1]), int(late[i])) for i in np.flatnonzero(late > 0)]
    time_ns = np.concatenate([b.times_ns() for b in decoded])
    data = np.concatenate([b.data for b in decoded])
    return TopicSamples(topic, first.channels, time_ns, data, first.fs_hz, len(decoded), dropped, gaps)


def _messages(reader, connections, path, start_ns=None, stop_ns=None):
    """(connection, message) in time order; damage in the storage file raises :class:`BagError`."""
    count = 0
    try:
        for conn, _, raw in reader.messages(connections=connections, start=start_ns, stop=stop_ns):
            msg = reader.deserialize(raw, conn.msgtype)
            count += 1
            yield conn, msg
    except BagError:
        raise
    except Exception as exc:  # rosbags' ReaderError, and decoding errors of damaged bytes
        raise BagError('bag %s: its storage file is damaged after %d readable messages (%s: %s): '
                       '`gear-bench bag-recover --force %s` copies the readable chunks into a new bag and '
                       'keeps the damaged file' % (path, count, type(exc).__name__, exc, path)) from None


#: memory an analysis takes per byte of the bag's storage file (decoded blocks, concatenated
#: samples and the measurement's columns; measured on 10 s bags: ~2.3)
MEMORY_PER_STORAGE_BYTE = 3.0


def available_memory_bytes():
    """Memory available to this process now [bytes] (Linux MemAvailable; else the physical total)."""
    try:
        with open('/proc/meminfo') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES')


def _window_ns(path, reader, window_s):
    """(start, stop) message timestamps [ns] of ``window_s`` = (start, end) [s from the bag's start];
    a BagError if the bag is too large to read whole, or the window is empty."""
    duration_s = reader.duration * 1e-9
    if window_s is not None:
        start_s, end_s = window_s
        if not (0.0 <= start_s < end_s) or start_s >= duration_s:
            raise BagError('window %g:%g s is empty: the bag %s lasts %.2f s; give START:END with '
                           '0 <= START < END and START < %.2f' % (start_s, end_s, path, duration_s, duration_s))
        fraction = (min(end_s, duration_s) - start_s) / duration_s if duration_s > 0 else 1.0
    else:
        fraction = 1.0
    size = sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path) if f.endswith(('.mcap', '.db3')))
    need, available = MEMORY_PER_STORAGE_BYTE * size * fraction, available_memory_bytes()
    if need > available:
        seconds = duration_s * fraction * available / need / 2      # half of what fits
        raise BagError('bag %s (%.3g GB, %.0f s) needs ~%.3g GB of memory to analyse %s, %.3g GB are available: '
                       'analyse a window of it, e.g. --window 0:%.3g [s]' % (
                           path, size / 1e9, duration_s, need / 1e9, 'whole' if window_s is None else 'this window',
                           available / 1e9, seconds))
    if window_s is None:
        return None, None
    return reader.start_time + int(window_s[0] * 1e9), reader.start_time + int(window_s[1] * 1e9)


def read_bag(path, include_truth=False, topics=None, window_s=None):
    """Read the block topics of a gear_bench bag.

    Parameters
    ----------
    path : str or Path
        rosbag2 directory (sqlite3 or mcap storage).
    include_truth : bool
        Also read ground-truth topics (``<ns>/truth/**``); for tests only.
    topics : list of str, optional
        Relative topic names to read (default: all measured block topics).
    window_s : (float, float), optional
        Read only the messages stamped within (start, end) [s] from the bag's first
        message (a long bag that does not fit in memory whole).

    Returns
    -------
    BagData

    Raises
    ------
    BagError
        Missing/unreadable bag, missing required topic or channel, wrong type,
        malformed block, NaN/inf, a bag shorter than one wheel revolution, or
        a truth topic asked for without ``include_truth``.
    """
    path = str(path)
    reader, storage = _open(path)
    warnings = []
    try:
        names = {c.topic: c.msgtype for c in reader.connections}
        ns = _namespace(names)
        wanted = _wanted_topics(names, ns, topics, include_truth, _truth_marked(path), warnings)
        decoded, sensor_texts = _decode(reader, path, ns, wanted, window_s)
    finally:
        reader.close()
    out = _assembled(decoded, wanted, warnings)
    try:
        sensors = chain.parse_sensor_parameters(sensor_texts)
    except ParameterError as exc:
        raise BagError('bag %s: %s' % (path, exc)) from None
    _check_length(path, out.get(ns + '/daq/encoders'))
    return BagData(path, ns, storage, out, warnings, sensors)


def _open(path):
    """(opened AnyReader, storage) of a bag directory, or a BagError saying what to do."""
    if not os.path.isdir(path):
        raise BagError('bag %r is not a directory: give the rosbag2 bag directory' % path)
    if not os.path.exists(os.path.join(path, 'metadata.yaml')):
        raise BagError('bag %s has no metadata.yaml (its recorder was killed?): run '
                       '`gear-bench bag-recover %s` first' % (path, path))
    storage = _storage(path)
    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_KILTED))
        reader.open()
    except Exception as exc:  # rosbags raises its own types for every kind of damage
        raise BagError('bag %s cannot be opened (%s: %s): if it is a rosbag2 bag whose storage file was '
                       'truncated or damaged, `gear-bench bag-recover --force %s` copies its readable '
                       'chunks into a new bag (the damaged file is kept)'
                       % (path, type(exc).__name__, exc, path)) from None
    return reader, storage


def _wanted_topics(names, ns, topics, include_truth, truth_marked, warnings):
    """{topic: relative name} to read: the contract's (or ``topics``), each checked for presence and type."""
    wanted_rel = list(topics) if topics is not None else list(REQUIRED_TOPICS) + list(OPTIONAL_TOPICS)
    wanted = {}
    for rel in wanted_rel:
        topic = ns + '/' + rel
        is_truth = rel.startswith('truth/') or topic in truth_marked
        if is_truth and not include_truth:
            raise BagError('%s is ground truth: an analysis reads measured topics only; pass '
                           'include_truth=True (tests only)' % topic)
        if topic not in names:
            if rel in REQUIRED_TOPICS:
                raise BagError('measured topic %s is missing from the bag (it has %s): record it'
                               % (topic, ', '.join(sorted(names))))
            if rel in OPTIONAL_TOPICS:
                warnings.append('%s not recorded; its figures are left out' % topic)
                continue
            raise BagError('topic %s is not in the bag (it has %s)' % (topic, ', '.join(sorted(names))))
        if names[topic] != BLOCK_TYPE:
            raise BagError('%s has type %s, the contract says %s: re-record with the bench nodes'
                           % (topic, names[topic], BLOCK_TYPE))
        wanted[topic] = rel
    if include_truth and topics is None:
        wanted.update({t: t[len(ns) + 1:] for t in names if t.startswith(ns + '/truth/')
                       and names[t] == BLOCK_TYPE})
    return wanted


def _decode(reader, path, ns, wanted, window_s):
    """({topic: [decoded blocks]}, [sensor-parameter texts]) of the wanted topics in the window."""
    decoded = {t: [] for t in wanted}
    sensor_topic = ns + '/' + chain.SENSOR_PARAMETERS_TOPIC
    sensor_texts = []
    conns = [c for c in reader.connections if c.topic in wanted
             or (c.topic == sensor_topic and c.msgtype == 'std_msgs/msg/String')]
    start_ns, stop_ns = _window_ns(path, reader, window_s)
    for conn, msg in _messages(reader, conns, path, start_ns, stop_ns):
        if conn.topic == sensor_topic:
            sensor_texts.append(msg.data)
            continue
        dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
        try:
            decoded[conn.topic].append(blocks.decode(dims, msg.data))
        except blocks.BlockFormatError as exc:
            raise BagError('%s: block %d does not follow the framing of gear_model/bench/blocks.py: %s; if the '
                           'bag is damaged, `gear-bench bag-recover --force %s` keeps the decodable blocks'
                           % (conn.topic, len(decoded[conn.topic]), exc, path)) from None
    return decoded, sensor_texts


def _assembled(decoded, wanted, warnings):
    """{topic: TopicSamples}: each topic's blocks in one time base, its contract channels checked."""
    out = {}
    for topic, blist in decoded.items():
        if not blist:
            raise BagError('%s is in the bag but has no messages: record for longer' % topic)
        ts = _assemble(topic, blist, warnings)
        rel = wanted[topic]
        for ch in REQUIRED_TOPICS.get(rel, ()) + OPTIONAL_TOPICS.get(rel, ()):
            ts.channel(ch)
        out[topic] = ts
    return out


def _check_length(path, encoders):
    """BagError when the wheel turned less than one revolution (no analysis can run)."""
    if encoders is None:
        return
    wheel_turns = np.ptp(encoders.channel('wheel_angle')) / (2 * np.pi)
    if wheel_turns < 1.0:
        raise BagError('bag %s is too short: the wheel turned %.3f rev, an analysis needs at least one '
                       'wheel revolution; record longer' % (path, wheel_turns))


def load_measurement(path, window_s=None, **segment_options):
    """Read a bag (or its ``window_s``, see :func:`read_bag`) and build
    :class:`gear_model.analysis.measurement.Measurement` (segments found).

    ``segment_options`` go to :func:`gear_model.analysis.measurement.find_segments`.
    """
    bag = read_bag(path, window_s=window_s)
    return Measurement.from_bag(bag, **segment_options)

"""Replay a bag into the dashboard: play, pause, seek (``gear-bench dashboard --bag BAG``).

The bag's messages of the dashboard's topics (gear_bench.dashboard.state)
are fed to the same DashboardState as live, in the order they were
received, paced at ``rate`` x bench time (the block's t0 or the status
stamp; a spectrum takes the bench time of the message before it), so a
lockstep recording replays at bench speed too. The analysis is the one the
bench's analyzer recorded (``analysis/*``); a bag without it (e.g. a
DAQ-only recording) shows speed, torques and statuses only, and says so.
A seek rebuilds the state from ``PRELOAD_S`` before the target.
"""
import threading
import time

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from gear_bench.dashboard.state import BLOCK_TOPICS, SPECTRUM_TOPICS, STATUS_TOPICS, feed
from gear_model.bench.blocks import parse_sample_label

__all__ = ['BagReplay', 'ReplayError', 'PRELOAD_S']

#: Bench time [s] fed ahead of a seek target so that the trace and series are filled.
PRELOAD_S = 2.0
_TOPICS = BLOCK_TOPICS + tuple(SPECTRUM_TOPICS) + tuple(STATUS_TOPICS)


class ReplayError(ValueError):
    """A bag the replay cannot use; the message names the bag and the fix."""


class BagReplay:
    """Messages of a bag, fed to ``state`` at ``rate`` x recorded time (module docstring)."""

    def __init__(self, bag, state, rate=1.0):
        if not rate > 0:
            raise ReplayError('--rate %r: a positive factor of the recorded time, e.g. 1 or 0.5' % rate)
        self.bag, self.state, self.rate = bag, state, float(rate)
        store = get_typestore(Stores.ROS2_KILTED)
        try:
            with Reader(bag) as reader:
                wanted = {}
                for conn in reader.connections:
                    for rel in _TOPICS:
                        if conn.topic.endswith('/' + rel) and not conn.topic.split('/')[1:2] == ['truth']:
                            wanted[conn.id] = rel
                if not wanted:
                    raise ReplayError('bag %s has none of the bench topics (%s)' % (bag, ', '.join(_TOPICS)))
                conns = [c for c in reader.connections if c.id in wanted]
                received = sorted(((t, wanted[c.id], store.deserialize_cdr(raw, c.msgtype))
                                   for c, t, raw in reader.messages(connections=conns)), key=lambda m: m[0])
        except ReplayError:
            raise
        except Exception as exc:    # rosbags raises its own errors for missing or damaged bags
            raise ReplayError('cannot read bag %s (%s); a bag whose recorder was killed: gear-bench bag-recover %s '
                              '[--force]' % (bag, exc, bag)) from None
        self.messages, bench_ns = [], None
        for _, topic, msg in received:
            if hasattr(msg, 'header'):
                bench_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            elif topic not in SPECTRUM_TOPICS:
                bench_ns = parse_sample_label(msg.layout.dim[0].label)[0]
            if bench_ns is not None:
                self.messages.append((bench_ns, topic, msg))
        self.messages.sort(key=lambda m: m[0])
        self.warnings = [] if any(m[1] == 'analysis/dte' for m in self.messages) else [
            'bag %s has no analysis/* topics (no analyzer ran): no DTE or spectra to show' % bag]
        self.start_ns, self.end_ns = self.messages[0][0], self.messages[-1][0]
        self._next = 0
        self.position_ns = self.start_ns
        self.playing = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='dashboard-replay', daemon=True)

    def start(self):
        self._thread.start()
        return self

    def close(self):
        self._stop.set()

    def play(self):
        with self._lock:
            if self._next >= len(self.messages):     # at the end: play again from the start
                self._seek_locked(self.start_ns)
            self.playing = True

    def pause(self):
        with self._lock:
            self.playing = False

    def seek(self, time_s):
        """Go to ``time_s`` seconds after the bag's first message (clamped to the bag)."""
        with self._lock:
            self._seek_locked(self.start_ns + int(time_s * 1e9))

    def _seek_locked(self, target_ns):
        target_ns = min(max(target_ns, self.start_ns), self.end_ns)
        self.state.clear()
        self._next = 0
        preload = target_ns - int(PRELOAD_S * 1e9)
        while self._next < len(self.messages) and self.messages[self._next][0] < preload:
            self._next += 1
        self._feed_until(target_ns)
        self.position_ns = target_ns

    def _feed_until(self, t_ns):
        while self._next < len(self.messages) and self.messages[self._next][0] <= t_ns:
            _, topic, msg = self.messages[self._next]
            feed(self.state, topic, msg)
            self._next += 1

    def status(self):
        with self._lock:
            return {'playing': self.playing, 'rate': self.rate, 'start_s': 0.0,
                    'end_s': (self.end_ns - self.start_ns) * 1e-9,
                    'position_s': (self.position_ns - self.start_ns) * 1e-9, 'bag': self.bag,
                    'warnings': list(self.warnings)}

    def _run(self):
        last = time.monotonic()
        while not self._stop.wait(0.02):
            now = time.monotonic()
            with self._lock:
                if self.playing:
                    self.position_ns = min(self.position_ns + int((now - last) * self.rate * 1e9), self.end_ns)
                    self._feed_until(self.position_ns)
                    if self._next >= len(self.messages):
                        self.playing = False
            last = now

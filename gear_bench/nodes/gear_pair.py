"""gear_pair node: the steel-POM pair integrated block by block (real time or /clock lockstep).

Mode ``plant``: the "physical" pair of the ``scenario`` (its model plus hidden
effects), driven by ``drive/block`` (the PLC's speed reference to the servo
drive, whose speed loop is integrated here with the plant:
``speed_loop_bandwidth_hz``) and ``brake/block``; publishes ground
truth on ``truth/plant`` (block of ``gear_model.physics.dynamics.CHANNELS``, 500
samples at 50 kHz), ``/clock`` in lockstep (``use_sim_time: true``; every
``clock_period_s`` of bench time, the end of the last integrated block) and
``gear_pair/status``. Lockstep protocol: docs/nodes.md.

Mode ``predictor``: the user's ``model``, fed with the measured torque-meter
block (``<measured_namespace>/daq/torque``: speed reference from
``input_speed[rpm]`` through the model's virtual speed loop, drive feed-forward
``input_torque``, load ``output_torque``), publishes the predicted plant
channels on ``predicted`` with the measured block's t0_ns/seq.

The stiffness is built for the running operating point: every
``operating_point_update_s`` of bench time the mean input torque and speed of
the last window are compared with the ones the stiffness was built for and,
beyond ``operating_point_tolerance`` (relative), the stiffness (temperature,
off-line meshing) is rebuilt with the state kept.
"""
import collections
import os
import signal
import sys
import threading
import time
import traceback

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from gear_bench.node_support.common import (BenchNode, ERROR, OK, WARN, NodeParameterError, ParamSpec, build_physics,
                                    declare_parameters, diagnostic_array, resolve_config_path, run_node,
                                    time_msg)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_model import effects
from gear_model.bench.actuators import PLC_IO_DELAY_SCANS, RPM_TO_RAD_S, load_scenario, speed_reference_rad_s
from gear_model.bench.bench_plant import BEARING_DRAG_NM, BenchPlant
from gear_model.physics.dynamics import CHANNELS, DEFAULT_SPEED_LOOP_BANDWIDTH_HZ
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError

PARAMETERS = (
    ParamSpec('mode', 'plant', 'plant (the bench pair) or predictor (the user model)',
              choices=('plant', 'predictor')),
    ParamSpec('scenario', 'config/scenarios/paper.yaml', 'plant mode: scenario YAML path'),
    ParamSpec('model', 'config/models/paper.yaml', 'predictor mode: model YAML path'),
    ParamSpec('measured_namespace', '/bench', 'predictor mode: namespace of daq/torque'),
    ParamSpec('effects_dirs', '', 'directories of effect files (*.py) loaded besides the catalogue, '
              'separated by ":" (docs/effects.md); empty = the catalogue only'),
    ParamSpec('sample_rate_hz', 50000, 'DAQ sample rate [Hz], must divide 1e9', min_value=1000,
              max_value=1_000_000),
    ParamSpec('block_samples', 500, 'samples per block [-]', min_value=1, max_value=100_000),
    ParamSpec('speed_up', 1.0, 'lockstep: pacing factor vs wall clock, 0 = as fast as possible [-]',
              min_value=0.0, max_value=1e6),
    ParamSpec('duration_s', 0.0, 'bench time after which integration stops [s], 0 = never',
              min_value=0.0, max_value=1e7),
    ParamSpec('start_subscribers', ['truth/plant=5', 'daq/encoders=1', 'daq/accel=1', 'daq/torque=1'],
              'plant mode: gates before block 0, topic=count (default: the suite\'s)', kind='str[]'),
    ParamSpec('start_settle_s', 0.5, 'wait after the gates are met [s of wall time]', min_value=0.0,
              max_value=60.0),
    ParamSpec('operating_point_update_s', 0.5, 'window for the stiffness operating point [s]',
              min_value=0.01, max_value=1e4),
    ParamSpec('operating_point_tolerance', 0.05, 'relative change that rebuilds the stiffness [-]',
              min_value=1e-4, max_value=10.0),
    ParamSpec('speed_loop_bandwidth_hz', DEFAULT_SPEED_LOOP_BANDWIDTH_HZ,
              'speed loop following the speed reference [Hz]: plant mode, the servo drive\'s own loop '
              '(speed mode, too fast for the 10 ms PLC scan: integrated with the plant); predictor mode, '
              'the model\'s virtual loop on the measured speed', min_value=0.1, max_value=1000.0),
    ParamSpec('drag_torque_nm', BEARING_DRAG_NM, 'plant mode: bearing and seal drag of the shafts on the wheel '
              '[N m] (gear_model.bench.bench_plant.BEARING_DRAG_NM): what brings an unloaded bench to rest',
              min_value=0.0, max_value=10.0),
    ParamSpec('clock_period_s', 0.05, 'lockstep: bench time between /clock messages [s], rounded to '
              'whole blocks (every node with use_sim_time takes each one: about 70 us of CPU apiece)',
              min_value=0.0, max_value=1.0),
    ParamSpec('status_rate_hz', 2.0, 'gear_pair/status rate [Hz of bench time]', min_value=0.01,
              max_value=100.0),
)

#: Predictor: shortest wall-time period [s] of its status while idle (waiting for measured blocks).
IDLE_STATUS_PERIOD_S = 0.2
#: Predictor: longest seq gap run through on held inputs [s of bench time]; longer restarts.
MAX_HELD_GAP_S = 1.0
#: Predictor: blocks after a rejected or missing measured block during which the status is WARN.
PROBLEM_WARN_BLOCKS = 100
#: real time: blocks without a drive or brake command after which its controller is taken as gone
#: (50 PLC scans = 0.5 s: a healthy bench is 0-2 scans late, a process starved on a loaded machine longer)
COMMAND_TIMEOUT_BLOCKS = 50
#: real time: the first second of blocks (compiled kernels warming, discovery settling): an overrun or a
#: late command then is counted (``startup_overruns``, ``startup_late_commands``) but raises no WARN
STARTUP_BLOCKS = 100
#: real time: an overrun, or late commands on more than LATE_COMMAND_WARN_FRACTION of the blocks, in the
#: last this-many blocks (1 s) makes the status WARN
RECENT_BLOCKS = 100
#: Blocks after start-up whose lateness the status's ``p99_lag[s]`` is taken over (60 s of bench time).
LAG_HISTORY_BLOCKS = 6000
#: a late command runs a block on the command of the block before (10 ms old): now and then it is jitter
#: between processes (0-5 of 2000 on an idle machine), on more than a tenth of the blocks a starved node
LATE_COMMAND_WARN_FRACTION = 0.1
#: the plant's input without that controller: drive output off (coasting), brake released
_SAFE_COMMAND = {'drive': None, 'brake': 0.0}
_SAFE_STATE = {'drive': 'drive output off, the pinion coasts', 'brake': 'brake released (no excitation)'}


def _parse_gates(node, entries):
    gates = []
    for entry in entries:
        topic, _, count = entry.rpartition('=')
        if not topic or not count.isdigit():
            raise NodeParameterError(node.get_name(), 'start_subscribers', entries,
                                     'entries like "truth/plant=5" (topic=minimum subscriber count)')
        gates.append((node.resolve_topic_name(topic), int(count)))
    return gates


class GearPairNode(BenchNode):
    """Plant (or predictor) integrator with block I/O and /clock."""

    def __init__(self):
        super().__init__('gear_pair')
        self.params = declare_parameters(self, PARAMETERS)
        p = self.params
        if 10**9 % p.sample_rate_hz:
            raise NodeParameterError(self.get_name(), 'sample_rate_hz', p.sample_rate_hz,
                                     'the sample period must be a whole number of ns (e.g. 50000)')
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self.period_ns = 10**9 // p.sample_rate_hz
        self.block_ns = self.period_ns * p.block_samples
        self.n = p.block_samples
        for directory in filter(None, p.effects_dirs.split(os.pathsep)):
            build_physics(self, effects.load_dir, directory)
        if p.mode == 'plant':
            self.gates = _parse_gates(self, p.start_subscribers)
            scenario = build_physics(self, load_scenario,
                                     resolve_config_path(self.get_name(), 'scenario', p.scenario))
            # the status is a measured topic (recorded): it must not name the scenario, whose
            # file name and description may reveal the hidden effects
            self.label = 'bench plant'
            first = scenario.operating_points[0]
            self.plant = build_physics(
                self, BenchPlant, scenario.plant_model(), p.sample_rate_hz, first.input_torque_nm,
                first.pinion_speed_rpm, True, p.operating_point_update_s, p.operating_point_tolerance,
                p.speed_loop_bandwidth_hz, drag_torque_nm=p.drag_torque_nm)
            self.plant.stepper.warm_up()     # the first kernel call would make block 0 late by ~0.1 s
            self._out_pub = self.create_publisher(Float64MultiArray, 'truth/plant', BLOCK_QOS)
            self._clock_pub = self.create_publisher(Clock, '/clock', DEFAULT_QOS) if self.lockstep else None
            self.create_subscription(Float64MultiArray, 'drive/block', self._on_drive, BLOCK_QOS)
            self.create_subscription(Float64MultiArray, 'brake/block', self._on_brake, BLOCK_QOS)
        else:
            self.model = build_physics(self, GearPairModel.from_yaml,
                                       resolve_config_path(self.get_name(), 'model', p.model))
            self.label = 'model ' + p.model
            # built and warmed up now (spec + compiled kernel) so that the first measured
            # blocks do not pile up while it builds; restarted at the first block's operating point
            self.plant = build_physics(self, BenchPlant, self.model, p.sample_rate_hz, 5.0, 600.0, False,
                                       p.operating_point_update_s, p.operating_point_tolerance,
                                       p.speed_loop_bandwidth_hz)
            self.plant.advance(1, 0.0, 0.0)
            self.started = False
            self._measured = collections.deque()
            self._last_seq = -1
            self._held = None        # (drive [N m], load [N m], speed [rad/s]) of the last good block
            self._out_pub = self.create_publisher(Float64MultiArray, 'predicted', BLOCK_QOS)
            self._measured_sub = self.create_subscription(
                Float64MultiArray, p.measured_namespace.rstrip('/') + '/daq/torque', self._on_measured, BLOCK_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, 'gear_pair/status', DEFAULT_QOS)
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._drive = {}             # seq -> speed reference [rad/s] at the input shaft, None = drive off
        self._brake = {}             # seq -> brake torque [N m]
        self._last_command = {'drive': None, 'brake': 0.0}   # real time: newest applied
        self._last_command_seq = {}                           # real time: its seq
        self.lost_commands = {}       # real time: actuator -> block from which its commands stopped
        self.exit_code = 0
        self.blocks = 0
        self.overruns = 0
        self.late_commands = 0
        self.startup_overruns = 0     # of those, in the first STARTUP_BLOCKS
        self.startup_late_commands = 0
        self._late_events = collections.deque()   # (block, 'overrun' | 'late command') after start-up, the last RECENT_BLOCKS
        self.lag_s = 0.0
        self.max_lag_s = 0.0
        self._block_lags = collections.deque(maxlen=LAG_HISTORY_BLOCKS)   # lateness of each block after start-up
        self.waiting_for = ''
        self.rejected_blocks = 0     # predictor: unusable measured blocks (skipped)
        self.missing_blocks = 0      # predictor: seq gaps in the measured blocks
        self.last_problem = ''
        self._problem_blocks = 0
        self._status_blocks = -1     # blocks at the last status
        self._epoch_ns = 0
        self.t_start = None          # monotonic wall time of block 0
        self._worker = threading.Thread(target=self._run, name='gear_pair_worker', daemon=True)

    # ------------------------------------------------------------------ callbacks
    def _on_drive(self, msg):
        block = msg_to_block(msg)
        with self._cond:
            self._drive[block.seq] = speed_reference_rad_s(float(block.channel('speed_reference[rpm]')[0]),
                                                           block.channel('drive_enabled[-]')[0] > 0.5)
            self._cond.notify()

    def _on_brake(self, msg):
        block = msg_to_block(msg)
        with self._cond:
            self._brake[block.seq] = float(block.channel('brake_torque[N*m]')[0])
            self._cond.notify()

    def _on_measured(self, msg):
        with self._cond:
            self._measured.append(msg_to_block(msg))
            self._cond.notify()

    # ------------------------------------------------------------------ run
    def start(self):
        """Start the integrating worker thread (called by run_node)."""
        self._worker.start()

    def close(self):
        """Stop the worker (called by run_node on shutdown)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)

    def _run(self):
        try:
            if self.params.mode == 'plant':
                self._run_plant()
            else:
                self._run_predictor()
        except Exception:
            if not self._stop.is_set():
                self.get_logger().fatal('worker failed: %s' % traceback.format_exc())
                self.exit_code = 1
                os.kill(os.getpid(), signal.SIGTERM)     # stop the process, not hang

    def _wait_gates(self):
        """Wait until every ``start_subscribers`` gate is met (said at once, then every 5 s)."""
        deadline_log = time.monotonic() + 0.5
        while not self._stop.is_set():
            missing = [(t, c, self.count_subscribers(t)) for t, c in self.gates]
            missing = [m for m in missing if m[2] < m[1]]
            if not missing:
                self._stop.wait(self.params.start_settle_s)
                self.waiting_for = ''
                return
            self.waiting_for = 'waiting for ' + ', '.join(
                '%s (%d/%d subscribers)' % (t, have, c) for t, c, have in missing)
            if time.monotonic() > deadline_log:
                self.get_logger().info(self.waiting_for + ' before block 0 (start the bench nodes, or run this '
                                       'node alone with -p "start_subscribers:=[]")')
                self._publish_status(0)
                deadline_log = time.monotonic() + 5.0
            self._stop.wait(0.05)

    def _commands(self, k):
        """Speed reference [rad/s] (None: drive off) and brake torque for block k (lockstep: wait for seq k)."""
        if k < PLC_IO_DELAY_SCANS:
            return None, 0.0         # no PLC output has reached the plant yet
        with self._cond:
            if self.lockstep:
                while not self._stop.is_set() and (k not in self._drive or k not in self._brake):
                    missing = [n for n, d in (('drive/block', self._drive), ('brake/block', self._brake))
                               if k not in d]
                    self.waiting_for = 'waiting for %s seq %d' % (' and '.join(missing), k)
                    if not self._cond.wait(timeout=1.0):
                        self._publish_status(self._epoch_ns + k * self.block_ns)   # stalled: say why
                self.waiting_for = ''
                if self._stop.is_set():
                    return None
                drive, brake = self._drive.pop(k), self._brake.pop(k)
                for d in (self._drive, self._brake):
                    for old in [s for s in d if s < k]:
                        del d[old]
                return drive, brake
            return self._latest('drive', self._drive, k), self._latest('brake', self._brake, k)

    def _latest(self, name, commands, k):
        """Newest command with seq <= k (real time); counts a command that is not for block k.

        When an actuator's commands stop for COMMAND_TIMEOUT_BLOCKS blocks its controller is taken
        as gone: the drive's output off (the pinion coasts), the brake released (no excitation).
        """
        usable = [s for s in commands if s <= k]
        if not usable or max(usable) < k:
            self.late_commands += 1
            self._late_event(k, 'late command')
        if usable:
            newest = max(usable)
            self._last_command[name] = commands[newest]
            self._last_command_seq[name] = newest
            for old in usable:
                if old < newest:
                    del commands[old]
        silent = k - self._last_command_seq.get(name, k)      # an actuator never seen is not lost
        if silent > COMMAND_TIMEOUT_BLOCKS:
            if name not in self.lost_commands:
                self.lost_commands[name] = k
                self.get_logger().error('no %s command for %d blocks: %s' % (name, silent, _SAFE_STATE[name]))
            return _SAFE_COMMAND[name]
        if self.lost_commands.pop(name, None) is not None:
            self.get_logger().info('%s commands again from block %d' % (name, k))
        return self._last_command[name]

    def _pace(self, k, t_start):
        """Sleep until block k's window has ended on the wall clock; track lag and overruns."""
        speed_up = 1.0 if not self.lockstep else self.params.speed_up
        if speed_up == 0.0:
            return
        target = t_start + (k + 1) * self.block_ns * 1e-9 / speed_up
        now = time.monotonic()
        if now < target:
            self._stop.wait(target - now)
            self.lag_s = 0.0
        else:
            self.lag_s = now - target
            self.max_lag_s = max(self.max_lag_s, self.lag_s)
            if self.lag_s > self.block_ns * 1e-9 / speed_up:
                self.overruns += 1
                self._late_event(k, 'overrun')
        if k >= STARTUP_BLOCKS:
            self._block_lags.append(self.lag_s)

    def _late_event(self, k, kind):
        """Count an overrun or a late command of block ``k`` (start-up apart, see STARTUP_BLOCKS)."""
        if self.lockstep:
            return                    # a pace to aim at, not a deadline: counted, no WARN
        if k < STARTUP_BLOCKS:
            if kind == 'overrun':
                self.startup_overruns += 1
            else:
                self.startup_late_commands += 1
            return
        self._late_events.append((k, kind))

    def _recent_late(self):
        """``(overruns, late commands)`` in the last RECENT_BLOCKS blocks after start-up."""
        while self._late_events and self._late_events[0][0] <= self.blocks - RECENT_BLOCKS:
            self._late_events.popleft()
        kinds = [kind for _, kind in self._late_events]
        return kinds.count('overrun'), kinds.count('late command')

    def _run_plant(self):
        p = self.params
        self._wait_gates()
        epoch_ns = self._epoch_ns = 0 if self.lockstep else time.time_ns()
        t_start = time.monotonic()
        self.t_start = t_start
        status_every = max(1, int(round(1.0 / (p.status_rate_hz * self.block_ns * 1e-9))))
        clock_every = max(1, int(round(p.clock_period_s / (self.block_ns * 1e-9))))
        k = 0
        while not self._stop.is_set():
            if p.duration_s and k * self.block_ns >= p.duration_s * 1e9:
                if self._clock_pub is not None and k % clock_every:
                    self._clock_pub.publish(Clock(clock=time_msg(k * self.block_ns)))   # the end, exactly
                self.waiting_for = 'duration_s reached'
                self._publish_status(epoch_ns + k * self.block_ns)
                self._stop.wait()
                return
            self._pace(k, t_start)          # real time: take the newest commands after the wait
            commands = self._commands(k)
            if commands is None:
                return
            reference_rad_s, brake = commands
            data = self.plant.advance(self.n, 0.0, brake, speed_reference_rad_s=reference_rad_s)
            t0_ns = epoch_ns + k * self.block_ns
            self._out_pub.publish(block_to_msg(t0_ns, p.sample_rate_hz, k, CHANNELS, data))
            if self._clock_pub is not None and (k + 1) % clock_every == 0:
                self._clock_pub.publish(Clock(clock=time_msg(t0_ns + self.block_ns)))
            self.blocks = k + 1
            if k % status_every == 0:
                self._publish_status(t0_ns + self.block_ns)
            k += 1

    def _run_predictor(self):
        status_every = max(1, int(round(1.0 / (self.params.status_rate_hz * self.block_ns * 1e-9))))
        self.t_start = time.monotonic()
        t_end_ns = 0
        next_idle_status = 0.0
        while not self._stop.is_set():
            with self._cond:
                while not self._measured and not self._stop.is_set():
                    # idle: a status when waiting (is daq/torque matched?) or after new blocks
                    if ((not self.started or self.blocks != self._status_blocks)
                            and time.monotonic() >= next_idle_status):
                        self._publish_status(t_end_ns)
                        next_idle_status = time.monotonic() + IDLE_STATUS_PERIOD_S
                    self._cond.wait(timeout=IDLE_STATUS_PERIOD_S)
                if self._stop.is_set():
                    return
                block = self._measured.popleft()
            t_end_ns = block.t0_ns + block.n_samples * block.period_ns
            if self._predict(block) and self.blocks % status_every == 0:
                self._publish_status(t_end_ns)

    def _predict(self, block):
        """Predict one measured block; False (counted, WARN) when it is unusable or out of order."""
        p = self.params
        if self.started and block.seq <= self._last_seq:
            return self._reject(block, 'seq %d after seq %d (out of order), skipped' % (block.seq, self._last_seq))
        speed = block.channel('input_speed[rpm]') * RPM_TO_RAD_S
        drive = float(np.mean(block.channel('input_torque[N*m]')))
        load = float(np.mean(block.channel('output_torque[N*m]')))
        if not self.started:
            if block.fs_hz != p.sample_rate_hz:
                raise NodeParameterError(self.get_name(), 'sample_rate_hz', p.sample_rate_hz,
                                         'the measured blocks come at %d Hz; set it to that' % block.fs_hz)
        elif block.seq > self._last_seq + 1:
            gap = block.seq - self._last_seq - 1
            self.missing_blocks += gap
            self._problem(block, '%d measured blocks missing before seq %d' % (gap, block.seq))
            if gap * block.n_samples > MAX_HELD_GAP_S * block.fs_hz:
                self.started = False         # too long to bridge: restart at this block
            else:                            # run through the gap on the last good inputs
                self.plant.advance(gap * block.n_samples, *self._held)
        bad = [name for name, v in (('input_speed[rpm]', speed), ('input_torque[N*m]', drive),
                                    ('output_torque[N*m]', load)) if not np.all(np.isfinite(v))]
        reason = 'non-finite %s' % ', '.join(bad) if bad else ''
        try:
            if not reason and not self.started:
                self.plant.restart(drive, float(np.mean(speed)) / RPM_TO_RAD_S)
            if not reason:
                data = self.plant.advance(block.n_samples, drive, load, speed_reference_rad_s=speed)
                self.started = True
        except ParameterError as exc:    # e.g. an absurd measured speed beyond the model's range
            reason = "outside the model's input range (%s)" % exc
        if reason:
            if self.started:             # keep the model in step with the measured time
                self.plant.advance(block.n_samples, *self._held)
                self._last_seq = block.seq
            return self._reject(block, 'seq %d: %s; skipped' % (block.seq, reason))
        self._held = (drive, load, float(speed[-1]))
        self._last_seq = block.seq
        self._out_pub.publish(block_to_msg(block.t0_ns, block.fs_hz, block.seq, CHANNELS, data))
        self.blocks += 1
        return True

    def _reject(self, block, reason):
        self.rejected_blocks += 1
        self._problem(block, reason)
        return False

    def _problem(self, block, reason):
        """Log (first and every 100th) and publish a WARN status naming a measured-data problem."""
        self.last_problem = reason
        self._problem_blocks = self.blocks
        problems = self.rejected_blocks + self.missing_blocks
        if problems == 1 or problems % 100 == 0:
            self.get_logger().warning('measured daq/torque: %s (%d rejected, %d missing so far)' % (
                reason, self.rejected_blocks, self.missing_blocks))
        self._publish_status(block.t0_ns + block.n_samples * block.period_ns)

    def _publish_status(self, t_ns):
        wall = 0.0 if self.t_start is None else time.monotonic() - self.t_start
        bench_s = self.blocks * self.block_ns * 1e-9
        recent_overruns, recent_late = self._recent_late()
        lagging = recent_overruns > 0 or recent_late > LATE_COMMAND_WARN_FRACTION * RECENT_BLOCKS
        stalled = self.waiting_for.startswith('waiting for') and self.blocks > 0
        # predictor: WARN for a second of blocks after a rejected or missing measured block
        bad_data = self.last_problem and self.blocks - self._problem_blocks < PROBLEM_WARN_BLOCKS
        rebuild_error = self.plant.last_rebuild_error if self.plant is not None else ''
        level = ERROR if self.lost_commands else WARN if lagging or stalled or bad_data or rebuild_error else OK
        message = ('; '.join('no %s command since block %d: %s' % (n, k, _SAFE_STATE[n])
                             for n, k in sorted(self.lost_commands.items())) if self.lost_commands
                   else 'lagging: %d overrun(s), %d late command(s) in the last %.1f s (lag now %.3f s, max %.3f s)' % (
                       recent_overruns, recent_late, RECENT_BLOCKS * self.block_ns * 1e-9, self.lag_s,
                       self.max_lag_s) if lagging
                   else self.last_problem if bad_data
                   else 'stiffness kept: ' + rebuild_error if rebuild_error else self.waiting_for or 'running')
        values = {'mode': self.params.mode, 'lockstep': self.lockstep, 'source': self.label,
                  'blocks': self.blocks, 'bench_time[s]': bench_s,
                  'real_time_factor[-]': bench_s / wall if wall > 0 else 0.0,
                  'speed_up[-]': self.params.speed_up, 'overruns': self.overruns,
                  'lag[s]': self.lag_s, 'max_lag[s]': self.max_lag_s,
                  'p99_lag[s]': float(np.percentile(self._block_lags, 99)) if self._block_lags else 0.0,
                  'late_commands': self.late_commands, 'startup_overruns': self.startup_overruns,
                  'startup_late_commands': self.startup_late_commands}
        if self.params.mode == 'predictor':
            values.update({'measured_publishers': self._measured_sub.get_publisher_count(),
                           'rejected_blocks': self.rejected_blocks, 'missing_blocks': self.missing_blocks,
                           'last_rejection': self.last_problem})
        if self.plant is not None:
            values.update({'stiffness_input_torque[N*m]': self.plant.stepper.input_torque_nm,
                           'stiffness_pinion_speed[rpm]': self.plant.stepper.pinion_speed_rpm,
                           'stiffness_rebuilds': self.plant.rebuilds,
                           'stiffness_rebuild_failures': self.plant.rebuild_failures})
        self._status_blocks = self.blocks
        self._status_pub.publish(diagnostic_array(t_ns, self.get_name(), 'steel-POM gear pair',
                                                  level, message, values))


#: The interpreter's thread switch interval in this process [s] (Python's default is 0.005): the plant's
#: stiffness rebuilds run in a thread (gear_model.bench.bench_plant.REBUILD_DELAY_S), and a block
#: whose wall-clock time has come gets the interpreter back from it within this.
SWITCH_INTERVAL_S = 0.0005


def main(args=None):
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    return run_node(GearPairNode, args)


if __name__ == '__main__':
    sys.exit(main())

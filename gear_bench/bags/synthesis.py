"""Offline bench: synthesize a measured bag from a plant model, without ROS.

The same chain as the bench nodes (docs/nodes.md), in one process and in
lockstep: the plant (:class:`gear_model.physics.dynamics.PlantStepper`, a model that
may hold hidden effects) is integrated block by block with the servo drive's
and the brake's commands from :mod:`gear_model.bench.actuators`, and measured by the
sensor models of :mod:`gear_model.bench.sensors` (the classes the sensor nodes
call, so the numbers are the bench's). The result is written with
``rosbags`` in the contract's topics and block framing, sqlite3 or mcap.

The bag holds measured topics only. The plant's effects (the truth a test
checks a diagnosis against) go to a separate JSON file, never into the bag;
the generator shares no state with any analysis: it only writes files.
"""
import collections
import json
import os
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from gear_model.bench import blocks
from gear_model.bench import chain
from gear_model.bench.actuators import (BRAKE_BLOCK_CHANNELS, DRIVE_BLOCK_CHANNELS, PLC_IO_DELAY_SCANS, RPM_TO_RAD_S,
                                        BrakeParameters, MagneticPowderBrake, OperatingPoint, ServoDrive, TorqueFluctuation,
                                        ServoDriveParameters, speed_reference_rad_s)
from gear_model.bench.bench_plant import BEARING_DRAG_NM, BenchPlant
from gear_model.physics.dynamics import CHANNELS, DEFAULT_SPEED_LOOP_BANDWIDTH_HZ
from gear_model.physics.parameters import ParameterError, default_config_path
from gear_model.bench.sensors import AccelerometerModel, EncoderModel, TorqueMeterModel
from gear_model.physics.parameters import node_parameters

__all__ = ['write_block_bag', 'synthesize_bag', 'sensor_parameter_messages', 'BLOCK_SAMPLES']

#: samples per DAQ block (10 ms at 50 kHz), as the bench
BLOCK_SAMPLES = 500
_STORAGE = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


def _block_message(typestore, t0_ns, fs_hz, seq, channels, data):
    cls = typestore.types['std_msgs/msg/Float64MultiArray']
    dim = typestore.types['std_msgs/msg/MultiArrayDimension']
    layout = typestore.types['std_msgs/msg/MultiArrayLayout']
    data = np.ascontiguousarray(data, dtype=np.float64)
    n, c = data.shape
    return cls(layout=layout(dim=[dim(label=blocks.sample_label(t0_ns, fs_hz, seq), size=n, stride=n * c),
                                  dim(label=blocks.channel_label(channels), size=c, stride=c)],
                             data_offset=0),
               data=data.ravel())


def write_block_bag(path, streams, storage='mcap', extra_messages=()):
    """Write block topics into a new rosbag2 bag.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    streams : dict
        ``{topic: iterable of (t0_ns, fs_hz, seq, channels, data)}``; each
        block becomes a ``std_msgs/Float64MultiArray`` stamped with the time of
        its last sample.
    storage : {'mcap', 'sqlite3'}
    extra_messages : iterable of (topic, msgtype, timestamp_ns, message)
        Other messages (any type of the ROS 2 Kilted typestore).

    Returns
    -------
    Path
    """
    if storage not in _STORAGE:
        raise ParameterError('storage', storage, "'mcap' or 'sqlite3'")
    typestore = get_typestore(Stores.ROS2_KILTED)
    path = Path(path)
    with Writer(path, version=9, storage_plugin=_STORAGE[storage]) as writer:
        conns = {topic: writer.add_connection(topic, 'std_msgs/msg/Float64MultiArray', typestore=typestore)
                 for topic in streams}
        # in time order across topics, as a recorder writes them
        stamped = sorted(((int(t0_ns + (len(data) - 1) * (10**9 // fs_hz)), order, topic, (t0_ns, fs_hz, seq,
                                                                                          channels, data))
                          for order, (topic, stream) in enumerate(streams.items())
                          for t0_ns, fs_hz, seq, channels, data in stream), key=lambda item: item[:2])
        for stamp, _, topic, block in stamped:
            msg = _block_message(typestore, *block)
            writer.write(conns[topic], stamp, typestore.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))
        for topic, msgtype, stamp, msg in extra_messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(conns[topic], int(stamp), typestore.serialize_cdr(msg, msgtype))
    return path


def _node_mapping(sensor_config, node, overrides):
    """Parameters of ``node``: the ROS params file's, then ``overrides[node]`` on top."""
    mapping = node_parameters(sensor_config, node) if sensor_config and os.path.exists(sensor_config) else {}
    mapping.update((overrides or {}).get(node) or {})
    return mapping


def sensor_parameter_messages(typestore, stamp_ns, mappings):
    """``(topic, msgtype, stamp, msg)`` of :data:`gear_model.bench.chain.SENSOR_PARAMETERS_TOPIC`, one per node."""
    string = typestore.types['std_msgs/msg/String']
    return [('/bench/' + chain.SENSOR_PARAMETERS_TOPIC, 'std_msgs/msg/String', stamp_ns,
             string(data=chain.sensor_parameters_json(node, mapping)))
            for node, mapping in mappings.items()]


def synthesize_bag(path, model, operating_points, storage='mcap', seed=0, truth_path=None,
                   sample_rate_hz=50_000, block_samples=BLOCK_SAMPLES, sensor_config=None,
                   sensor_parameters=None, start='rest', initial_pinion_angle_rad=0.0,
                   speed_loop_bandwidth_hz=None, record_sensor_parameters=True, drive_loop='motor'):
    """Run the bench offline (lockstep, docs/nodes.md) and write its measured topics to a bag.

    ``start='rest'`` (the bench): the plant
    (:class:`gear_model.bench.bench_plant.BenchPlant`) starts at rest, flanks
    touching, and rebuilds its stiffness for the running operating point; the
    servo drive and the brake run ``operating_points`` as their program
    (setpoint at each step's start, the brake at ``input_torque * z2/z1``),
    one PLC scan per block (the drive in speed mode: its speed loop is the
    plant's), with the PLC input-process-output delay: the commands computed
    from block ``k`` are published as drive/brake block
    ``k + PLC_IO_DELAY_SCANS`` (stamped with that block's ``t0_ns``) and
    applied by the plant during that block; blocks
    ``0 .. PLC_IO_DELAY_SCANS - 1`` run with the drive off and zero brake
    torque (:data:`gear_model.bench.actuators.PLC_IO_DELAY_SCANS`).

    ``start='rolling'`` (a recording started on a running bench, by a
    recorder that takes the DAQ only): the plant is in steady rolling at the
    first operating point at pinion angle ``initial_pinion_angle_rad`` when
    the first sample is taken, the encoders are zeroed there (under load), the
    drive's speed loop follows the speed setpoint ramped at the drive's
    ``ramp_rate_rpm_per_s`` and the brake torque is ramped at the brake's
    ``torque_ramp_rate_n_m_per_s`` between steps; no drive/brake blocks are
    written.

    Parameters
    ----------
    path : str or Path
        Bag directory to create.
    model : GearPairModel
        The "physical" pair (may hold effects the analysis does not know).
    operating_points : sequence of (pinion_speed_rpm, input_torque_nm, duration_s[, end_speed_rpm])
        A fourth value makes the step a speed sweep to that speed (run-up or coast-down).
    storage : {'mcap', 'sqlite3'}
    seed : int
        Seeds the sensors' noise (torque meters ``seed``, accelerometer ``seed + 1``) and the brake's
        torque fluctuation (``seed + 2``).
    truth_path : str or Path, optional
        JSON file for the plant's effects and overrides (never written into the bag).
    sample_rate_hz, block_samples : int
        DAQ rate [Hz] and samples per block.
    sensor_config : str, optional
        ROS params file for the sensor and actuator models (default config/bench.yaml).
    sensor_parameters : dict, optional
        ``{node: {parameter: value}}`` on top of ``sensor_config`` (e.g. another
        accelerometer path: ``{'accelerometer': {'loa_path_gain': 1.0}}``).
    start : {'rest', 'rolling'}
    initial_pinion_angle_rad : float
        ``start='rolling'``: pinion angle at the first sample [rad].
    speed_loop_bandwidth_hz : float, optional
        The drive's speed loop (default: ``speed_loop_bandwidth_hz`` of
        the gear_pair section, else the kernel's default).
    record_sensor_parameters : bool
        Write the sensor nodes' parameters to ``daq/sensor_parameters`` as the
        sensor nodes publish them (False: a recording without them).
    drive_loop : str
        Where the drive's loop closes with a compliant input shaft
        (:data:`gear_model.physics.dynamics.DRIVE_LOOPS`).

    Returns
    -------
    Path
    """
    ops = [OperatingPoint(*(float(v) for v in op)) for op in operating_points]
    if not ops:
        raise ParameterError('operating_points', operating_points, 'at least one (rpm, N m, s) step')
    if start not in ('rest', 'rolling'):
        raise ParameterError('start', start, "'rest' (the bench) or 'rolling' (recording a running bench)")
    sensor_config = sensor_config or os.path.join(os.path.dirname(default_config_path()), 'bench.yaml')
    fs = int(sample_rate_hz)
    n = int(block_samples)
    period_ns = 10**9 // fs
    mappings = {node: _node_mapping(sensor_config, node, sensor_parameters)
                for node in ('encoders', 'torque_meters', 'accelerometer')}
    encoders = EncoderModel.from_mapping(mappings['encoders'])
    torque = TorqueMeterModel.from_mapping(dict(mappings['torque_meters'], seed=int(seed)), sample_rate_hz=fs)
    accel = AccelerometerModel.from_mapping(dict(mappings['accelerometer'], seed=int(seed) + 1), sample_rate_hz=fs)
    plant_params = _node_mapping(sensor_config, 'gear_pair', sensor_parameters)
    if speed_loop_bandwidth_hz is None:
        speed_loop_bandwidth_hz = plant_params.get('speed_loop_bandwidth_hz', DEFAULT_SPEED_LOOP_BANDWIDTH_HZ)
    plant = BenchPlant(model, fs, ops[0].input_torque_nm, ops[0].pinion_speed_rpm, at_rest=start == 'rest',
                       window_s=plant_params.get('operating_point_update_s', 0.5),
                       tolerance=plant_params.get('operating_point_tolerance', 0.05),
                       speed_loop_bandwidth_hz=speed_loop_bandwidth_hz,
                       initial_pinion_angle_rad=float(initial_pinion_angle_rad), drive_loop=drive_loop,
                       drag_torque_nm=plant_params.get('drag_torque_nm', BEARING_DRAG_NM))
    actuators = dict(sensor_parameters or {})
    actuators['brake'] = dict(actuators.get('brake') or {}, fluctuation_seed=int(seed) + 2)
    program = (_program_from_rest if start == 'rest' else _program_rolling)(
        plant, ops, model, n, fs, sensor_config, actuators)
    streams = {'/bench/daq/encoders': [], '/bench/daq/torque': [], '/bench/daq/accel': []}
    for k, truth, actuator_rows in program:
        t0_ns = k * n * period_ns
        for topic, sensor in (('/bench/daq/encoders', encoders), ('/bench/daq/torque', torque),
                              ('/bench/daq/accel', accel)):
            streams[topic].append((t0_ns, fs, k, sensor.CHANNELS, sensor.measure(CHANNELS, truth)))
        for topic, seq_out, channels, row in actuator_rows:
            streams.setdefault(topic, []).append((seq_out * n * period_ns, fs // n, seq_out, channels, [row]))
    typestore = get_typestore(Stores.ROS2_KILTED)
    extra = sensor_parameter_messages(typestore, 0, mappings) if record_sensor_parameters else ()
    out = write_block_bag(path, streams, storage, extra_messages=extra)
    if truth_path is not None:
        with open(truth_path, 'w', encoding='utf-8') as fh:
            json.dump({'model': model.to_dict(), 'seed': int(seed), 'start': start,
                       'initial_pinion_angle_rad': float(initial_pinion_angle_rad),
                       'sensor_parameters': sensor_parameters or {},
                       'operating_points': [[op.pinion_speed_rpm, op.input_torque_nm, op.duration_s]
                                            + ([op.end_speed_rpm] if op.is_sweep else []) for op in ops]}, fh, indent=2, sort_keys=True, default=list)
    return out


def _program_from_rest(plant, ops, model, n, fs, sensor_config, overrides):
    """The bench's PLC program from rest: yields ``(seq, plant block, actuator block rows)``."""
    z1, z2 = model.params.pinion.teeth, model.params.wheel.teeth
    block_s = n / fs
    drive = ServoDrive(ServoDriveParameters.from_mapping(_node_mapping(sensor_config, 'servo_drive', overrides)))
    brake = MagneticPowderBrake(BrakeParameters.from_mapping(_node_mapping(sensor_config, 'brake', overrides)))
    starts = np.cumsum([0.0] + [op.duration_s for op in ops])
    step = -1
    # (speed reference [rad/s] or None = drive off, brake torque [N m]) in flight: the plant
    # applies at block k the commands from block k - delay (drive off before the first)
    in_flight = collections.deque([(None, 0.0)] * PLC_IO_DELAY_SCANS)
    for k in range(int(round(starts[-1] / block_s))):
        t_start = k * block_s
        current = int(np.searchsorted(starts, t_start, side='right') - 1)
        if current != step or ops[current].is_sweep:
            step = current
            op = ops[step]
            drive.request_setpoint(op.speed_at(t_start - starts[step]), t_start)
            brake.request_torque(op.input_torque_nm * z2 / z1)
        drive.feed_watchdog(t_start)
        reference_rad_s, brake_torque = in_flight.popleft()
        truth = plant.advance(n, 0.0, brake_torque, speed_reference_rad_s=reference_rad_s)
        cmd = drive.scan_plant_block(t_start + block_s, CHANNELS, truth, block_s)
        state = brake.scan(block_s)
        in_flight.append((speed_reference_rad_s(cmd.speed_reference_rpm, cmd.enabled), state.torque_n_m))
        seq_out = k + PLC_IO_DELAY_SCANS
        yield k, truth, (
            ('/bench/drive/block', seq_out, DRIVE_BLOCK_CHANNELS,
             [cmd.speed_reference_rpm, float(cmd.enabled), cmd.motor_speed_rpm]),
            ('/bench/brake/block', seq_out, BRAKE_BLOCK_CHANNELS, [state.torque_n_m, state.current_a]))


def _program_rolling(plant, ops, model, n, fs, sensor_config, overrides):
    """A running bench: speed and brake torque ramped between the steps (the torque with the brake's
    fluctuation), no actuator blocks."""
    z1, z2 = model.params.pinion.teeth, model.params.wheel.teeth
    block_s = n / fs
    speed_ramp = ServoDriveParameters.from_mapping(
        _node_mapping(sensor_config, 'servo_drive', overrides)).ramp_rate_rpm_per_s * RPM_TO_RAD_S
    brake = BrakeParameters.from_mapping(_node_mapping(sensor_config, 'brake', overrides))
    torque_ramp = brake.torque_ramp_rate_n_m_per_s
    fluctuation = TorqueFluctuation.of_brake(brake)
    starts = np.cumsum([0.0] + [op.duration_s for op in ops])
    speed = ops[0].pinion_speed_rpm * RPM_TO_RAD_S
    load = ops[0].input_torque_nm * z2 / z1
    for k in range(int(round(starts[-1] / block_s))):
        i = int(np.searchsorted(starts, k * block_s, side='right') - 1)
        op = ops[i]
        speed += float(np.clip(op.speed_at(k * block_s - starts[i]) * RPM_TO_RAD_S - speed, -speed_ramp * block_s,
                               speed_ramp * block_s))
        load += float(np.clip(op.input_torque_nm * z2 / z1 - load, -torque_ramp * block_s, torque_ramp * block_s))
        yield k, plant.advance(n, 0.0, load * fluctuation.factor(block_s), speed_reference_rad_s=speed), ()

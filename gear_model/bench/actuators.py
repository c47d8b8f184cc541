"""Bench actuators: PLC + servo drive (speed mode), magnetic-powder brake, scenario programs.

Pure classes with explicit state (no ROS import): the ``servo_drive`` and
``brake`` nodes are thin shells around them, and an offline synthesizer that
calls them with the same plant samples gets the same commands.

Equipment (paper Table 4): AC servo motor ECMA-C20807S with drive ASD-B2,
750 W rated, controlled by a PLC; servo reducer ratio 5; magnetic-powder brake
FZ-B-200 (rated 200 N m, permissible speed 800 rpm) with a tension controller.
Catalogue values not in the paper are marked ASSUMED in config/bench.yaml.

Sign conventions: speeds and torques positive in the driving direction; the
drive torque acts on the pinion (input) shaft after the reducer, the brake
torque resists on the wheel (output) shaft and is >= 0.
"""
import math
import os
from dataclasses import dataclass, fields

import numpy as np
import yaml

from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError, ParameterRange, default_config_path, load_parameters

__all__ = ['ServoDriveParameters', 'ServoDrive', 'DriveCommand',
           'BrakeParameters', 'MagneticPowderBrake', 'BrakeState', 'TorqueFluctuation',
           'OperatingPoint', 'Scenario', 'load_scenario', 'RPM_TO_RAD_S', 'PLC_IO_DELAY_SCANS',
           'DRIVE_BLOCK_CHANNELS', 'BRAKE_BLOCK_CHANNELS', 'speed_reference_rad_s']

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
#: Time constant of the drive's load estimate used by the rated-power interlock [s].
LOAD_ESTIMATE_TIME_S = 0.2
#: PLC input-process-output cycle, in scans (blocks of 10 ms): the inputs are latched
#: at the start of a scan, processed during it and the outputs written at its end, so
#: the command computed from plant block k is applied during block
#: k + PLC_IO_DELAY_SCANS. Blocks 0 .. PLC_IO_DELAY_SCANS - 1 run with the drive
#: off and zero brake torque. The brake's tension controller follows the same timing.
PLC_IO_DELAY_SCANS = 2
#: Channels of the one-sample drive and brake blocks (drive/block, brake/block).
DRIVE_BLOCK_CHANNELS = ('speed_reference[rpm]', 'drive_enabled[-]', 'motor_speed[rpm]')
BRAKE_BLOCK_CHANNELS = ('brake_torque[N*m]', 'brake_current[A]')


def speed_reference_rad_s(speed_reference_rpm, enabled):
    """The plant's ``speed_reference_rad_s`` for a drive command: rad/s, or None (drive off, no torque)."""
    return speed_reference_rpm * RPM_TO_RAD_S if enabled else None


def _check(name, value, low, high, unit):
    """Validated float in [low, high] or ParameterError naming ``name``."""
    return float(ParameterRange(low, high, unit, name).check(name, value))


def _check_ranges(obj):
    """Check every field of ``obj`` that its class's ``RANGES`` bounds."""
    for name, valid in obj.RANGES.items():
        valid.check(name, getattr(obj, name))


def _from_mapping(cls, mapping):
    """Build dataclass ``cls`` from the keys of ``mapping`` that are its fields."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in mapping.items() if k in names})


# --------------------------------------------------------------------------- servo drive

@dataclass(frozen=True)
class ServoDriveParameters:
    """Servo motor, drive, reducer and PLC (all SI units, named in the keys).

    Attributes
    ----------
    max_speed_rpm : float
        Interlock: highest accepted setpoint at the gear input shaft (brake's
        permissible speed, Table 4: 800 rpm).
    rated_power_w : float
        Motor rated power (Table 4: 750 W); the torque limit at speed is
        ``rated_power_w * reducer_efficiency / omega_input``.
    peak_motor_torque_n_m : float
        Motor torque limit at low speed (ECMA-C20807S: 7.16 N m peak).
    torque_constant_n_m_per_a : float
        Motor torque per phase current (2.39 N m / 5.1 A rated).
    reducer_ratio : float
        Servo reducer speed ratio (Table 4: 5).
    reducer_efficiency : float
        Reducer efficiency; pinion torque = motor torque * ratio * efficiency.
    ramp_rate_rpm_per_s : float
        PLC setpoint ramp at the input shaft.
    stop_ramp_rate_rpm_per_s : float
        Ramp used by the watchdog stop.
    watchdog_timeout_s : float
        Longest accepted gap between setpoints before the drive ramps to 0.
    """

    max_speed_rpm: float = 800.0
    rated_power_w: float = 750.0
    peak_motor_torque_n_m: float = 7.16
    torque_constant_n_m_per_a: float = 0.47
    reducer_ratio: float = 5.0
    reducer_efficiency: float = 0.95
    ramp_rate_rpm_per_s: float = 600.0
    stop_ramp_rate_rpm_per_s: float = 1200.0
    watchdog_timeout_s: float = 1.0

    #: Valid range of each field (the servo_drive node declares its parameters from it).
    RANGES = {
        'max_speed_rpm': ParameterRange(1.0, 6000.0, 'rpm', 'interlock: highest setpoint'),
        'rated_power_w': ParameterRange(1.0, 1e5, 'W', 'motor rated power'),
        'peak_motor_torque_n_m': ParameterRange(0.01, 1e3, 'N m', 'motor peak torque'),
        'torque_constant_n_m_per_a': ParameterRange(1e-3, 100.0, 'N m/A', 'motor torque constant'),
        'reducer_ratio': ParameterRange(1.0, 1000.0, '-', 'servo reducer speed ratio'),
        'reducer_efficiency': ParameterRange(0.1, 1.0, '-', 'reducer efficiency'),
        'ramp_rate_rpm_per_s': ParameterRange(1.0, 1e5, 'rpm/s', 'setpoint ramp at the input shaft'),
        'stop_ramp_rate_rpm_per_s': ParameterRange(1.0, 1e5, 'rpm/s', 'watchdog stop ramp'),
        'watchdog_timeout_s': ParameterRange(0.01, 3600.0, 's', 'longest gap between setpoints'),
    }

    def __post_init__(self):
        _check_ranges(self)

    @classmethod
    def from_mapping(cls, mapping):
        """From a dict of node parameters (extra keys ignored)."""
        return _from_mapping(cls, mapping)


@dataclass(frozen=True)
class DriveCommand:
    """Output of one PLC scan.

    Attributes
    ----------
    speed_reference_rpm : float
        Speed reference at the gear input shaft sent to the drive's speed loop
        for the block PLC_IO_DELAY_SCANS later.
    enabled : bool
        Drive output on; off (no torque) at standstill with a zero setpoint.
    motor_speed_rpm : float
        Motor shaft speed measured by the motor encoder over the scan.
    input_speed_rpm : float
        The same at the gear input shaft (motor speed / reducer ratio).
    torque_n_m : float
        Drive torque on the pinion shaft over the scan (reducer output, from
        the drive's current measurement).
    motor_torque_n_m, motor_current_a, power_w : float
        Motor torque, phase current and mechanical output power.
    torque_limit_n_m : float
        Pinion torque limit at this speed (peak torque or rated power).
    state : str
        ``'running'``, ``'stopped'``, ``'watchdog'`` or ``'torque_limit'``.
    """

    speed_reference_rpm: float
    enabled: bool
    motor_speed_rpm: float
    input_speed_rpm: float
    torque_n_m: float
    motor_torque_n_m: float
    motor_current_a: float
    power_w: float
    torque_limit_n_m: float
    state: str


class ServoDrive:
    """AC servo drive in speed mode, commanded by the PLC's ramped speed setpoint.

    One :meth:`scan` per PLC cycle (one 10 ms plant block): the PLC checks the
    setpoint (interlocks), feeds the watchdog, ramps the setpoint and writes it
    as the speed reference of the drive, which the drive receives
    PLC_IO_DELAY_SCANS scans later (input-process-output cycle). The drive's
    own PI speed loop on its motor encoder runs much faster than the PLC
    scan; it is therefore integrated with the plant (``gear_model.physics.dynamics``
    speed loop, ``speed_loop_bandwidth_hz`` of the gear_pair node), not here.
    The torque the drive delivered over the scan (its current measurement) is
    what the rated-power interlock and the torque-limit state use; the limit
    itself is monitored (state ``'torque_limit'``), not enforced inside the
    speed loop (docs/assumptions.md).

    Parameters
    ----------
    params : ServoDriveParameters
    setpoint_rpm : float
        Initial setpoint at the input shaft (checked like a request).
    """

    def __init__(self, params=ServoDriveParameters(), setpoint_rpm=0.0):
        self.params = params
        self.setpoint_rpm = 0.0            # accepted target [rpm] at the input shaft
        self.ramped_rpm = 0.0              # ramped reference [rpm]
        self.load_estimate_n_m = 0.0       # delivered torque low-passed (LOAD_ESTIMATE_TIME_S) [N m]
        self.last_setpoint_s = None        # bench time of the last accepted/refreshed setpoint
        self.last_motor_angle_rad = None   # motor encoder at the end of the previous plant block
        self.watchdog_tripped = False
        self.last_rejection = ''           # reason of the last refused setpoint
        self.rejections = 0
        ok, reason = self.request_setpoint(setpoint_rpm, None)
        if not ok:
            raise ParameterError('setpoint_rpm', setpoint_rpm, reason)

    def torque_limit_n_m(self, input_speed_rad_s):
        """Pinion torque limit at ``input_speed_rad_s``: peak torque, then rated power."""
        p = self.params
        limit = p.peak_motor_torque_n_m * p.reducer_ratio * p.reducer_efficiency
        if abs(input_speed_rad_s) > 1e-9:
            limit = min(limit, p.rated_power_w * p.reducer_efficiency / abs(input_speed_rad_s))
        return limit

    def request_setpoint(self, rpm, t_s):
        """Ask for a new speed setpoint at the gear input shaft.

        Parameters
        ----------
        rpm : float
            Requested speed [rpm].
        t_s : float or None
            Bench time of the request [s] (feeds the watchdog).

        Returns
        -------
        (bool, str)
            Accepted, and the reason when refused (also kept in
            ``last_rejection`` until a setpoint is accepted; the previous
            setpoint stays active).
        """
        p = self.params
        reason = ''
        if not isinstance(rpm, (int, float)) or not math.isfinite(rpm) or rpm < 0.0:
            reason = (f'setpoint {rpm!r} rpm refused: must be a finite speed in '
                      f'[0, {p.max_speed_rpm:g}] rpm (one direction of rotation)')
        elif rpm > p.max_speed_rpm:
            reason = (f'setpoint {rpm:g} rpm refused: above {p.max_speed_rpm:g} rpm, '
                      f'the magnetic-powder brake\'s permissible speed')
        else:
            load = abs(self.load_estimate_n_m)
            needed_w = load * rpm * RPM_TO_RAD_S / p.reducer_efficiency
            if needed_w > p.rated_power_w:
                reason = (f'setpoint {rpm:g} rpm refused: the present load of '
                          f'{load:.2f} N m needs {needed_w:.0f} W, above the '
                          f'rated {p.rated_power_w:g} W')
        if reason:
            self.last_rejection = reason
            self.rejections += 1
            return False, reason
        self.setpoint_rpm = float(rpm)
        self.last_rejection = ''
        self.feed_watchdog(t_s)
        return True, ''

    def feed_watchdog(self, t_s):
        """A setpoint source (topic or program) is alive at bench time ``t_s``."""
        self.last_setpoint_s = t_s
        self.watchdog_tripped = False

    def scan_plant_block(self, t_s, channels, data, dt_s):
        """One scan on the plant block just ended, read as the drive reads it.

        Speed: its motor encoder's angle difference over the scan
        (``motor_angle[rad]``, on the input-shaft side; the first block: its mean
        ``pinion_speed[rad/s]``); torque: its current measurement (mean
        ``input_torque[N*m]``). ``channels`` names the columns of ``data``
        (``gear_model.physics.dynamics.CHANNELS``). Returns :meth:`scan`'s DriveCommand.
        """
        channels = list(channels)
        angle = float(data[-1, channels.index('motor_angle[rad]')])
        if self.last_motor_angle_rad is None:
            speed = float(np.mean(data[:, channels.index('pinion_speed[rad/s]')]))
        else:
            speed = (angle - self.last_motor_angle_rad) / dt_s
        self.last_motor_angle_rad = angle
        return self.scan(t_s, speed, float(np.mean(data[:, channels.index('input_torque[N*m]')])), dt_s)

    def scan(self, t_s, input_speed_rad_s, input_torque_nm, dt_s):
        """One PLC scan.

        Parameters
        ----------
        t_s : float
            Bench time at the end of the scan [s].
        input_speed_rad_s : float
            Input-shaft speed from the motor encoder over the scan (motor
            speed / reducer ratio) [rad/s].
        input_torque_nm : float
            Torque the drive delivered on the pinion shaft over the scan [N m].
        dt_s : float
            Scan period [s].

        Returns
        -------
        DriveCommand
        """
        p = self.params
        if self.last_setpoint_s is None:
            self.last_setpoint_s = t_s
        moving = self.setpoint_rpm > 0.0 or self.ramped_rpm > 0.0
        if moving and not self.watchdog_tripped and t_s - self.last_setpoint_s > p.watchdog_timeout_s:
            self.watchdog_tripped = True
            self.setpoint_rpm = 0.0
        rate = p.stop_ramp_rate_rpm_per_s if self.watchdog_tripped else p.ramp_rate_rpm_per_s
        step = rate * dt_s
        self.ramped_rpm += min(max(self.setpoint_rpm - self.ramped_rpm, -step), step)
        standstill = self.setpoint_rpm == 0.0 and self.ramped_rpm == 0.0 and abs(input_speed_rad_s) < 0.5
        self.load_estimate_n_m += (input_torque_nm - self.load_estimate_n_m) * (
            1.0 - math.exp(-dt_s / LOAD_ESTIMATE_TIME_S))
        limit = self.torque_limit_n_m(input_speed_rad_s)
        motor_torque = input_torque_nm / (p.reducer_ratio * p.reducer_efficiency)
        if self.watchdog_tripped:
            state = 'watchdog'
        elif abs(input_torque_nm) >= limit:
            state = 'torque_limit'
        elif self.setpoint_rpm == 0.0 and self.ramped_rpm == 0.0:
            state = 'stopped'
        else:
            state = 'running'
        return DriveCommand(
            speed_reference_rpm=self.ramped_rpm,
            enabled=not standstill,
            motor_speed_rpm=input_speed_rad_s * p.reducer_ratio / RPM_TO_RAD_S,
            input_speed_rpm=input_speed_rad_s / RPM_TO_RAD_S,
            torque_n_m=input_torque_nm,
            motor_torque_n_m=motor_torque,
            motor_current_a=motor_torque / p.torque_constant_n_m_per_a,
            power_w=motor_torque * input_speed_rad_s * p.reducer_ratio,
            torque_limit_n_m=limit,
            state=state)


# --------------------------------------------------------------------------- brake

@dataclass(frozen=True)
class BrakeParameters:
    """Magnetic-powder brake FZ-B-200 with its tension controller.

    Attributes
    ----------
    rated_torque_n_m : float
        Rated torque (Table 4: 200 N m) at ``rated_current_a``.
    rated_current_a : float
        Excitation current at rated torque (ASSUMED 2.0 A, 24 V class).
    current_time_constant_s : float
        Controller current loop with the coil (first order).
    torque_time_constant_s : float
        Build-up of the powder chains: torque lags the magnetisation (first order).
    torque_ramp_rate_n_m_per_s : float
        Soft start/stop of the tension controller: torque setpoint changes are
        ramped at this rate (wheel torque) before they become a current command.
    hysteresis_current_a : float
        Width of the magnetisation hysteresis in current (play operator):
        the torque follows the current only after the current reverses by
        this much; leaves a remanent torque after release.
    torque_fluctuation : float
        Standard deviation of the powder's torque relative to its mean [-]
        (:class:`TorqueFluctuation`; 0 = a perfectly steady brake, as the
        paper's model has it). ASSUMED default 0.
    torque_fluctuation_time_s : float
        Correlation time of that fluctuation [s].
    fluctuation_seed : int
        Seeds the fluctuation.
    """

    rated_torque_n_m: float = 200.0
    rated_current_a: float = 2.0
    current_time_constant_s: float = 0.15
    torque_time_constant_s: float = 0.10
    torque_ramp_rate_n_m_per_s: float = 20.0
    hysteresis_current_a: float = 0.002
    torque_fluctuation: float = 0.0
    torque_fluctuation_time_s: float = 0.02
    fluctuation_seed: int = 3

    #: Valid range of each field (the brake node declares its parameters from it).
    RANGES = {
        'rated_torque_n_m': ParameterRange(0.1, 1e4, 'N m', 'rated brake torque'),
        'rated_current_a': ParameterRange(0.01, 100.0, 'A', 'excitation current at rated torque'),
        'current_time_constant_s': ParameterRange(1e-4, 10.0, 's', 'current loop + coil time constant'),
        'torque_time_constant_s': ParameterRange(1e-4, 10.0, 's', 'powder torque build-up time constant'),
        'torque_ramp_rate_n_m_per_s': ParameterRange(0.01, 1e6, 'N m/s',
                                                     'soft start/stop ramp of the wheel torque setpoint'),
        'hysteresis_current_a': ParameterRange(0.0, 20.0, 'A', 'magnetisation hysteresis width',
                                               note='at most 0.2 x rated_current_a'),
        'torque_fluctuation': ParameterRange(0.0, 0.05, '-', 'sd of the powder torque relative to its mean'),
        'torque_fluctuation_time_s': ParameterRange(1e-3, 10.0, 's', 'correlation time of the torque fluctuation'),
        'fluctuation_seed': ParameterRange(0, 10 ** 9, '-', 'seed of the torque fluctuation', integer=True),
    }

    def __post_init__(self):
        _check_ranges(self)
        self.RANGES['hysteresis_current_a'].check('hysteresis_current_a', self.hysteresis_current_a,
                                                  high=0.2 * self.rated_current_a)

    @property
    def torque_per_current_n_m_per_a(self):
        """Nominal (linear) torque-current characteristic."""
        return self.rated_torque_n_m / self.rated_current_a

    @classmethod
    def from_mapping(cls, mapping):
        """From a dict of node parameters (extra keys ignored)."""
        return _from_mapping(cls, mapping)


@dataclass(frozen=True)
class BrakeState:
    """Output of one controller scan.

    Attributes
    ----------
    torque_n_m : float
        Brake torque on the wheel shaft for the next scan (>= 0).
    current_a : float
        Excitation current.
    current_command_a : float
        Current the tension controller asks for (after its ramp).
    setpoint_n_m : float
        Torque setpoint (torque mode; the nominal torque of the current in current mode).
    mode : str
        ``'torque'`` or ``'current'``.
    """

    torque_n_m: float
    current_a: float
    current_command_a: float
    setpoint_n_m: float
    mode: str


class TorqueFluctuation:
    """Slow random fluctuation of a powder brake's torque: the factor ``1 + sd x`` per scan.

    ``x`` is a unit-variance first-order (Ornstein-Uhlenbeck) process with
    correlation time ``time_s``, sampled exactly at each scan. A powder brake's
    torque is never perfectly steady (the powder chains re-form as the rotor
    turns); the paper's model, and a bench simulator without it, turn an
    exactly locked speed into an exactly periodic motion, whose encoder
    counting error gathers in lines no noise-free motion estimate can place
    (docs/diagnosis.md, "Honest limits"). Signature: random, not synchronous
    with any shaft, so it averages out of the shaft TSAs and leaves broadband
    speed and DTE noise below the drive loop's bandwidth.
    """

    def __init__(self, sd, time_s, seed):
        self.sd = float(sd)
        self.time_s = float(time_s)
        self._rng = np.random.default_rng(int(seed))
        self._x = self._rng.standard_normal() if self.sd > 0.0 else 0.0

    def factor(self, dt_s):
        """The torque factor for the next scan of ``dt_s`` seconds (1 when ``sd`` is 0)."""
        if self.sd == 0.0:
            return 1.0
        a = math.exp(-dt_s / self.time_s)
        self._x = a * self._x + math.sqrt(1.0 - a * a) * self._rng.standard_normal()
        return 1.0 + self.sd * self._x

    @classmethod
    def of_brake(cls, params):
        """The fluctuation of a :class:`BrakeParameters`."""
        return cls(params.torque_fluctuation, params.torque_fluctuation_time_s, params.fluctuation_seed)


class MagneticPowderBrake:
    """Tension controller + powder brake: setpoint -> current loop -> hysteresis -> lagged torque.

    The tension controller ramps setpoint changes (soft start/stop) and is
    open loop on the nominal linear
    characteristic (``current = torque / (rated_torque / rated_current)``), as
    usual for powder brakes; the applied torque therefore differs from the
    setpoint by the hysteresis (half its width times the torque per current).
    Each :meth:`scan` advances the ramp, then the exact discretisation of the
    two first-order lags over ``dt_s`` with the command held constant; the
    torque it returns carries the powder's fluctuation (:class:`TorqueFluctuation`).
    """

    def __init__(self, params=BrakeParameters()):
        self.params = params
        self.fluctuation = TorqueFluctuation.of_brake(params)
        self.mode = 'torque'
        self.target_current_a = 0.0     # requested current (setpoint / nominal characteristic) [A]
        self.current_command_a = 0.0    # after the soft-start ramp [A]
        self.current_a = 0.0
        self.magnetisation_a = 0.0      # play-operator output [A]
        self.torque_n_m = 0.0
        self.last_rejection = ''
        self.rejections = 0

    def _refuse(self, reason):
        self.last_rejection = reason
        self.rejections += 1
        return False, reason

    def request_torque(self, n_m):
        """Torque-mode setpoint: brake torque on the wheel shaft [N m]; returns (accepted, reason)."""
        p = self.params
        if not isinstance(n_m, (int, float)) or not math.isfinite(n_m) or not 0.0 <= n_m <= p.rated_torque_n_m:
            return self._refuse(f'torque setpoint {n_m!r} N m refused: valid [0, {p.rated_torque_n_m:g}] N m '
                                f'(rated torque)')
        self.mode = 'torque'
        self.target_current_a = n_m / p.torque_per_current_n_m_per_a
        self.last_rejection = ''
        return True, ''

    def request_current(self, a):
        """Current-mode setpoint: excitation current [A]; returns (accepted, reason)."""
        p = self.params
        if not isinstance(a, (int, float)) or not math.isfinite(a) or not 0.0 <= a <= p.rated_current_a:
            return self._refuse(f'current setpoint {a!r} A refused: valid [0, {p.rated_current_a:g}] A '
                                f'(rated current)')
        self.mode = 'current'
        self.target_current_a = float(a)
        self.last_rejection = ''
        return True, ''

    def scan(self, dt_s):
        """Advance one scan of ``dt_s`` seconds; return the :class:`BrakeState` for the next scan."""
        p = self.params
        step = p.torque_ramp_rate_n_m_per_s / p.torque_per_current_n_m_per_a * dt_s
        self.current_command_a += min(max(self.target_current_a - self.current_command_a, -step), step)
        self.current_a += (self.current_command_a - self.current_a) * (
            1.0 - math.exp(-dt_s / p.current_time_constant_s))
        half = 0.5 * p.hysteresis_current_a
        self.magnetisation_a = min(max(self.magnetisation_a, self.current_a - half), self.current_a + half)
        static = p.torque_per_current_n_m_per_a * max(self.magnetisation_a, 0.0)
        self.torque_n_m += (static - self.torque_n_m) * (1.0 - math.exp(-dt_s / p.torque_time_constant_s))
        return BrakeState(torque_n_m=self.torque_n_m * self.fluctuation.factor(dt_s), current_a=self.current_a,
                          current_command_a=self.current_command_a,
                          setpoint_n_m=self.target_current_a * p.torque_per_current_n_m_per_a,
                          mode=self.mode)


# --------------------------------------------------------------------------- scenarios

@dataclass(frozen=True)
class OperatingPoint:
    """One step of a scenario program.

    Attributes
    ----------
    pinion_speed_rpm : float
        Drive setpoint at the gear input shaft.
    input_torque_nm : float
        Load on the pinion shaft; the brake is set to ``input_torque_nm * z2/z1`` on the wheel.
    duration_s : float
        Time the step lasts (including the transient).
    end_speed_rpm : float or None
        A speed sweep (run-up or coast-down): the drive setpoint moves linearly from
        ``pinion_speed_rpm`` to this over the step; None: constant.
    """

    pinion_speed_rpm: float
    input_torque_nm: float
    duration_s: float
    end_speed_rpm: float = None

    @property
    def is_sweep(self):
        return self.end_speed_rpm is not None

    def speed_at(self, t_in_step_s):
        """Drive setpoint [rpm] at ``t_in_step_s`` seconds into the step."""
        if self.end_speed_rpm is None:
            return self.pinion_speed_rpm
        share = min(max(t_in_step_s / self.duration_s, 0.0), 1.0)
        return self.pinion_speed_rpm + share * (self.end_speed_rpm - self.pinion_speed_rpm)


class Scenario:
    """A bench scenario file: the "physical" plant model and the operating-point program.

    Use :func:`load_scenario`.
    """

    def __init__(self, path, description, plant_tree, plant_base_dir, operating_points):
        self.path = path
        self.description = description
        self._plant_tree = plant_tree
        self._plant_base_dir = plant_base_dir
        self.operating_points = tuple(operating_points)
        self.total_duration_s = sum(op.duration_s for op in self.operating_points)
        self._starts_s = []
        t = 0.0
        for op in self.operating_points:
            self._starts_s.append(t)
            t += op.duration_s
        gp = plant_tree.get('gear_pair')
        gp_path = default_config_path() if gp is None else os.path.join(plant_base_dir, gp)
        params = load_parameters(gp_path)
        self.gear_ratio = params.gear_ratio

    def step_index_at(self, t_s):
        """Index of the program step running at program time ``t_s``, None after the end."""
        for i in range(len(self.operating_points) - 1, -1, -1):
            if t_s >= self._starts_s[i]:
                return i if t_s < self._starts_s[i] + self.operating_points[i].duration_s else None
        return 0

    def setpoint_at(self, t_s):
        """Operating point at program time ``t_s`` [s], None after the program's end."""
        i = self.step_index_at(t_s)
        return None if i is None else self.operating_points[i]

    def speed_at(self, t_s):
        """Drive setpoint [rpm] at program time ``t_s`` (a sweep step's running value), None after the end."""
        i = self.step_index_at(t_s)
        return None if i is None else self.operating_points[i].speed_at(t_s - self._starts_s[i])

    def plant_model(self):
        """The plant's :class:`gear_model.physics.model.GearPairModel` (hidden effects included)."""
        return GearPairModel.from_dict(self._plant_tree, base_dir=self._plant_base_dir)


class ProgramCursor:
    """Position of a PLC / tension-controller program in a scenario's operating points.

    :meth:`advance` moves to the step running at a program time and says whether
    it changed; :attr:`point` is then the operating point to apply (None once the
    program has ended, reported once).
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.step = -1              # index of the step applied, None after the end

    @property
    def running(self):
        """True until the program's end has been reported."""
        return self.step is not None

    @property
    def point(self):
        """The current :class:`OperatingPoint`, None after the end."""
        return None if self.step is None or self.step < 0 else self.scenario.operating_points[self.step]

    def advance(self, t_s):
        """Move to the step running at program time ``t_s`` [s]; True when the step changed, and on every
        call during a speed sweep (its setpoint moves)."""
        if self.step is None:
            return False
        step = self.scenario.step_index_at(t_s)
        changed = step != self.step
        self.step = step
        return changed or (step is not None and self.scenario.operating_points[step].is_sweep)


def load_scenario(path):
    """Read and validate a scenario YAML file (format in docs/nodes.md).

    Raises
    ------
    ParameterError
        Naming the key (``scenario.operating_points[1].duration_s`` ...), the value and the fix.
    FileNotFoundError
        ``path`` or the plant's model file does not exist.
    """
    with open(path, encoding='utf-8') as fh:
        tree = yaml.safe_load(fh) or {}
    root = tree.get('scenario') if isinstance(tree, dict) else None
    if not isinstance(root, dict) or set(tree) != {'scenario'}:
        raise ParameterError('scenario', tree, f'{path}: a mapping with the single top-level key "scenario"')
    unknown = sorted(set(root) - {'description', 'plant', 'operating_points'})
    if unknown:
        raise ParameterError('scenario.' + unknown[0], root[unknown[0]],
                             'unknown key; valid: description, plant, operating_points')
    plant = root.get('plant')
    if not isinstance(plant, dict) or 'model' not in plant:
        raise ParameterError('scenario.plant', plant, 'a mapping with "model" (model YAML path '
                             'relative to the scenario file) and optional hidden_effects, overrides, effect_files')
    unknown = sorted(set(plant) - {'model', 'hidden_effects', 'overrides', 'effect_files'})
    if unknown:
        raise ParameterError('scenario.plant.' + unknown[0], plant[unknown[0]],
                             'unknown key; valid: model, hidden_effects, overrides, effect_files')
    model_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), str(plant['model'])))
    if not os.path.isfile(model_path):
        raise ParameterError('scenario.plant.model', plant['model'],
                             f'path of an existing model YAML relative to the scenario file (no file at {model_path})')
    with open(model_path, encoding='utf-8') as fh:
        model_tree = yaml.safe_load(fh) or {}
    effects = dict(model_tree.get('effects') or {})
    hidden = plant.get('hidden_effects') or {}
    if not isinstance(hidden, dict):
        raise ParameterError('scenario.plant.hidden_effects', hidden, 'a mapping {effect: {param: value}}')
    effects.update(hidden)
    overrides = dict(model_tree.get('overrides') or {})
    overrides.update(plant.get('overrides') or {})
    plant_tree = dict(model_tree, effects=effects, overrides=overrides)
    extra_files = plant.get('effect_files') or []
    if not isinstance(extra_files, list) or not all(isinstance(f, str) for f in extra_files):
        raise ParameterError('scenario.plant.effect_files', extra_files,
                             'a list of effect files (*.py) relative to the scenario file')
    if extra_files:      # effects from outside the catalogue hidden in the plant (absolute: the model's dir differs)
        scenario_dir = os.path.dirname(os.path.abspath(path))
        model_files = model_tree.get('effect_files') or []
        model_files = [model_files] if isinstance(model_files, str) else list(model_files)
        plant_tree['effect_files'] = [os.path.join(os.path.dirname(model_path), f) for f in model_files] + [
            os.path.normpath(os.path.join(scenario_dir, f)) for f in extra_files]

    ops_raw = root.get('operating_points')
    if not isinstance(ops_raw, list) or not ops_raw:
        raise ParameterError('scenario.operating_points', ops_raw,
                             'a non-empty list of {pinion_speed_rpm, input_torque_nm, duration_s}')
    ops = []
    for i, op in enumerate(ops_raw):
        key = f'scenario.operating_points[{i}]'
        required = {'pinion_speed_rpm', 'input_torque_nm', 'duration_s'}
        if not isinstance(op, dict) or not required <= set(op) <= required | {'end_speed_rpm'}:
            raise ParameterError(key, op, 'a mapping with pinion_speed_rpm, input_torque_nm, duration_s and, '
                                 'for a speed sweep, end_speed_rpm')
        ops.append(OperatingPoint(
            pinion_speed_rpm=_check(key + '.pinion_speed_rpm', op['pinion_speed_rpm'], 0.0, 6000.0, 'rpm'),
            input_torque_nm=_check(key + '.input_torque_nm', op['input_torque_nm'], 0.0, 1000.0, 'N m'),
            duration_s=_check(key + '.duration_s', op['duration_s'], 0.01, 1e6, 's'),
            end_speed_rpm=None if op.get('end_speed_rpm') is None else _check(
                key + '.end_speed_rpm', op['end_speed_rpm'], 0.0, 6000.0, 'rpm')))
    scenario = Scenario(os.path.abspath(path), str(root.get('description', '')), plant_tree,
                        os.path.dirname(model_path), ops)
    scenario.plant_model()     # validate the plant model now (effects, overrides)
    return scenario

"""Bench sensors sampled by the 50 kHz DAQ: encoders, torque-speed meters, accelerometer.

Pure classes with explicit state (no ROS import). ``measure(channels, data)``
takes a block of plant samples (ground-truth channels of
``gear_model.physics.dynamics.CHANNELS``, any subset that contains what the sensor
needs) and returns the measured block for the channels in ``CHANNELS``.
Blocks must be fed in acquisition order; the state (filters, noise stream,
encoder zero) is carried between calls, so cutting a run into blocks
differently gives the same numbers. The ``encoders``, ``torque_meters`` and
``accelerometer`` nodes call exactly these classes, with the parameters of
config/bench.yaml (``X.from_mapping(node_parameters(...))``).
"""
import math

import numpy as np
from scipy import signal

from gear_model.physics.parameters import ParameterError, ParameterRange

__all__ = ['EncoderModel', 'TorqueMeterModel', 'AccelerometerModel', 'STANDARD_GRAVITY_M_S2']

STANDARD_GRAVITY_M_S2 = 9.80665
_RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)


def _check(name, value, low, high, unit):
    return ParameterRange(low, high, unit, name).check(name, value)


def _check_ranges(ranges, values, highs=None):
    """Check each of ``values`` ({name: value}) against ``ranges``; ``highs`` {name: bound} adds the
    bounds that depend on the DAQ rate."""
    for name, value in values.items():
        ranges[name].check(name, value, high=(highs or {}).get(name))


def _seed(value):
    """Validated noise seed (an integer >= 0) or ParameterError naming ``seed``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ParameterError('seed', value, 'an integer >= 0')
    return int(value)


def _column(channels, data, name):
    """Column ``name`` of a plant block, with a clear error if it is missing."""
    try:
        return data[:, list(channels).index(name)]
    except ValueError:
        raise ParameterError('channels', tuple(channels),
                             f'the plant block must contain {name!r}') from None


def _pick(mapping, keys):
    return {k: mapping[k] for k in keys if k in mapping}


class _FirstOrderLowPass:
    """Exact discrete first-order low-pass per column, state kept; starts settled on the first sample."""

    def __init__(self, cutoff_hz, sample_rate_hz):
        self.a = math.exp(-2.0 * math.pi * cutoff_hz / sample_rate_hz)
        self.state = None

    def __call__(self, x):
        if self.state is None:
            self.state = self.a * x[0].copy()
        y, zf = signal.lfilter([1.0 - self.a], [1.0, -self.a], x, axis=0, zi=self.state[None, :])
        self.state = zf[0]
        return y


class EncoderModel:
    """Incremental encoders on both shafts (E6C3-CWZ3EH 3600 P/R) counted x4 and sampled by the DAQ.

    The counters are reset at the first sample the DAQ acquires (the bench
    starts at rest at ``theta1 = theta2 = 0``), count edges without loss
    (hardware counter) and are latched at every DAQ sample:
    ``counts = floor((theta - theta_first) * counts_per_rev / 2 pi)``,
    ``angle = counts * 2 pi / counts_per_rev`` (floor-type: reads -1/2 count on average).

    Parameters
    ----------
    pulses_per_rev : int
        Encoder lines per revolution.
    quadrature_factor : int
        Edges counted per line: 1, 2 or 4.
    """

    CHANNELS = ('pinion_counts[count]', 'wheel_counts[count]', 'pinion_angle[rad]', 'wheel_angle[rad]')
    SOURCES = ('pinion_angle[rad]', 'wheel_angle[rad]')
    #: Valid range of each numeric parameter (the encoders node declares its parameters from it).
    RANGES = {'pulses_per_rev': ParameterRange(1, 10_000_000, '1/rev', 'encoder lines per revolution',
                                               integer=True)}

    def __init__(self, pulses_per_rev=3600, quadrature_factor=4):
        _check_ranges(self.RANGES, {'pulses_per_rev': pulses_per_rev})
        if quadrature_factor not in (1, 2, 4):
            raise ParameterError('quadrature_factor', quadrature_factor, 'one of 1, 2, 4 edges per line')
        self.counts_per_rev = int(pulses_per_rev) * int(quadrature_factor)
        self.zero_angles_rad = None     # (pinion, wheel) shaft angles at the first DAQ sample

    @classmethod
    def from_mapping(cls, mapping):
        """From the encoders node parameters."""
        return cls(**_pick(mapping, ('pulses_per_rev', 'quadrature_factor')))

    @property
    def count_rad(self):
        """One count in rad."""
        return 2.0 * math.pi / self.counts_per_rev

    def measure(self, channels, data):
        """Measured block (n, 4) in ``CHANNELS`` order from a plant block."""
        angles = np.stack([_column(channels, data, c) for c in self.SOURCES], axis=1)
        if self.zero_angles_rad is None:
            self.zero_angles_rad = angles[0].copy()
        counts = np.floor((angles - self.zero_angles_rad) / self.count_rad)
        return np.concatenate([counts, counts * self.count_rad], axis=1)


class TorqueMeterModel:
    """Input and output torque-speed meters (strain-gauge rotary torque sensors with speed pickup).

    Torque channel: true shaft torque through a first-order low-pass (the
    sensor's signal conditioner bandwidth), times the gain (span) error, plus
    zero offset and white noise: ``T_meas = gain * lowpass(T) + offset + noise``.
    Speed channel: shaft speed through a first-order low-pass (the pickup's
    frequency-to-voltage conversion), rounded to the display resolution.

    Parameters
    ----------
    sample_rate_hz : float
        DAQ rate.
    input_bandwidth_hz, output_bandwidth_hz : float
        -3 dB frequency of the torque channels.
    input_noise_std_n_m, output_noise_std_n_m : float
        White noise standard deviation per sample.
    input_offset_n_m, output_offset_n_m : float
        Zero offset.
    input_gain, output_gain : float
        Span: measured / true torque (1 = calibrated meter).
    speed_bandwidth_hz : float
        -3 dB frequency of the speed channels.
    speed_resolution_rpm : float
        Speed quantization step.
    seed : int
        Seed of the noise generator (numpy PCG64).
    """

    CHANNELS = ('input_torque[N*m]', 'output_torque[N*m]', 'input_speed[rpm]', 'output_speed[rpm]')
    SOURCES = ('input_torque[N*m]', 'output_torque[N*m]', 'pinion_speed[rad/s]', 'wheel_speed[rad/s]')
    KEYS = ('input_bandwidth_hz', 'output_bandwidth_hz', 'input_noise_std_n_m', 'output_noise_std_n_m',
            'input_offset_n_m', 'output_offset_n_m', 'input_gain', 'output_gain', 'speed_bandwidth_hz',
            'speed_resolution_rpm', 'seed')
    _NYQUIST = 'below the DAQ Nyquist frequency'
    #: Valid range of each numeric parameter (the torque_meters node declares its parameters from it).
    RANGES = {
        'input_bandwidth_hz': ParameterRange(0.01, 25_000.0, 'Hz', 'input torque channel -3 dB frequency',
                                             note=_NYQUIST),
        'output_bandwidth_hz': ParameterRange(0.01, 25_000.0, 'Hz', 'output torque channel -3 dB frequency',
                                              note=_NYQUIST),
        'input_noise_std_n_m': ParameterRange(0.0, 100.0, 'N m', 'input torque white noise std'),
        'output_noise_std_n_m': ParameterRange(0.0, 100.0, 'N m', 'output torque white noise std'),
        'input_offset_n_m': ParameterRange(-100.0, 100.0, 'N m', 'input torque zero offset'),
        'output_offset_n_m': ParameterRange(-100.0, 100.0, 'N m', 'output torque zero offset'),
        'input_gain': ParameterRange(0.5, 2.0, '-', 'input torque span: measured / true'),
        'output_gain': ParameterRange(0.5, 2.0, '-', 'output torque span: measured / true'),
        'speed_bandwidth_hz': ParameterRange(0.01, 25_000.0, 'Hz', 'speed channels -3 dB frequency',
                                             note=_NYQUIST),
        'speed_resolution_rpm': ParameterRange(0.0, 100.0, 'rpm', 'speed quantization step', note='0 = none'),
    }

    def __init__(self, sample_rate_hz=50_000, input_bandwidth_hz=500.0, output_bandwidth_hz=500.0,
                 input_noise_std_n_m=0.005, output_noise_std_n_m=0.01, input_offset_n_m=0.01,
                 output_offset_n_m=-0.02, input_gain=1.0, output_gain=1.0, speed_bandwidth_hz=100.0,
                 speed_resolution_rpm=0.1, seed=1):
        nyquist = 0.5 * _check('sample_rate_hz', sample_rate_hz, 1.0, 1e7, 'Hz')
        _check_ranges(self.RANGES, {
            'input_bandwidth_hz': input_bandwidth_hz, 'output_bandwidth_hz': output_bandwidth_hz,
            'input_noise_std_n_m': input_noise_std_n_m, 'output_noise_std_n_m': output_noise_std_n_m,
            'input_offset_n_m': input_offset_n_m, 'output_offset_n_m': output_offset_n_m,
            'input_gain': input_gain, 'output_gain': output_gain, 'speed_bandwidth_hz': speed_bandwidth_hz,
            'speed_resolution_rpm': speed_resolution_rpm},
            {name: nyquist for name in ('input_bandwidth_hz', 'output_bandwidth_hz', 'speed_bandwidth_hz')})
        self.noise_std_n_m = np.array([input_noise_std_n_m, output_noise_std_n_m], dtype=float)
        self.offset_n_m = np.array([input_offset_n_m, output_offset_n_m], dtype=float)
        self.gain = np.array([input_gain, output_gain], dtype=float)
        self.speed_resolution_rpm = float(speed_resolution_rpm)
        self._torque_filters = [_FirstOrderLowPass(f, sample_rate_hz)
                                for f in (input_bandwidth_hz, output_bandwidth_hz)]
        self._speed_filter = _FirstOrderLowPass(speed_bandwidth_hz, sample_rate_hz)
        self.rng = np.random.default_rng(_seed(seed))

    @classmethod
    def from_mapping(cls, mapping, sample_rate_hz=50_000):
        """From the torque_meters node parameters."""
        return cls(sample_rate_hz=sample_rate_hz, **_pick(mapping, cls.KEYS))

    def measure(self, channels, data):
        """Measured block (n, 4) in ``CHANNELS`` order from a plant block."""
        src = np.stack([_column(channels, data, c) for c in self.SOURCES], axis=1)
        torque = np.concatenate([f(src[:, i:i + 1]) for i, f in enumerate(self._torque_filters)], axis=1)
        torque = torque * self.gain + self.offset_n_m + self.rng.standard_normal((len(src), 2)) * self.noise_std_n_m
        speed = self._speed_filter(src[:, 2:4]) * _RAD_S_TO_RPM
        if self.speed_resolution_rpm > 0.0:
            speed = np.round(speed / self.speed_resolution_rpm) * self.speed_resolution_rpm
        return np.concatenate([torque, speed], axis=1)


class _ResonantPath:
    """One structural mode w^2 / (s^2 + 2 zeta w s + w^2) (unit static gain), ZOH-exact discretisation."""

    def __init__(self, resonance_hz, damping_ratio, sample_rate_hz):
        w = 2.0 * math.pi * resonance_hz
        num, den, _ = signal.cont2discrete(([w * w], [1.0, 2.0 * damping_ratio * w, w * w]),
                                           1.0 / sample_rate_hz, method='zoh')
        self.b = np.ravel(num)
        self.a = np.ravel(den)
        self.state = np.zeros(max(len(self.a), len(self.b)) - 1)

    def __call__(self, x):
        y, self.state = signal.lfilter(self.b, self.a, x, zi=self.state)
        return y


class AccelerometerModel:
    """ZHY-6001 accelerometers (100 mV/g) on the output-shaft bearing seat: line of action and x.

    Physics: with constant shaft torques the dynamic mesh force is
    ``-m_e * q''`` (Eq. 27), so the bearing seat is excited in proportion to
    the plant's ``dte_accel[m/s^2]`` along the line of action, and by
    ``cos(x_angle_from_loa_deg)`` of it in x (``response =
    'relative_acceleration'``). What a real seat responds to is a modelling
    choice: ``response = 'mesh_deflection'`` takes the second derivative of
    the elastic mesh deflection ``dte - e`` instead (``deflection_accel``), so
    a transmission error's own motion (a runout, a profile error) does not
    reach the accelerometer, only the vibration it excites (:data:`RESPONSES`).
    ``sampling`` is the DAQ's front end: ``'two_sample_mean'`` averages over
    +-1 sample (nulls at fs/2 and fs: the mesh harmonics near the DAQ rate
    do not fold), ``'point'`` samples the instant (no anti-alias filter: the
    mesh harmonics near m x fs fold onto low orders). ``*_path_gain`` is the
    transmissibility ``m_e / m_seat`` of the long path gear -> shaft ->
    bearing -> seat (the paper's explanation of its extra peaks), modelled as
    one structural mode per direction (``*_resonance_hz``, ``*_damping_ratio``)
    that also carries broadband structure-borne noise (bearings, coupling;
    ``structural_noise_std_m_s2``) and so shows as an extra, non-mesh peak.

    Voltage chain: ``V = a / g0 * sensitivity_v_per_g`` plus electrical noise
    ``electrical_noise_std_v``, clipped to the DAQ range ``+-adc_range_v`` and
    quantized to ``adc_bits``; the channel is that voltage converted back with
    the nominal sensitivity, in m/s^2.

    Parameters
    ----------
    sample_rate_hz : float
    sensitivity_v_per_g : float
    adc_range_v : float
    adc_bits : int
    loa_path_gain, x_path_gain : float
    loa_resonance_hz, x_resonance_hz : float
    loa_damping_ratio, x_damping_ratio : float
    x_angle_from_loa_deg : float
        Angle between the x direction and the line of action.
    structural_noise_std_m_s2 : float
    electrical_noise_std_v : float
    seed : int
    response : str
        What the seat responds to, one of :data:`RESPONSES`.
    sampling : str
        The DAQ's front end, one of :data:`SAMPLINGS`.
    """

    CHANNELS = ('accel_loa[m/s^2]', 'accel_x[m/s^2]')
    KEYS = ('sensitivity_v_per_g', 'adc_range_v', 'adc_bits', 'loa_path_gain', 'x_path_gain',
            'loa_resonance_hz', 'x_resonance_hz', 'loa_damping_ratio', 'x_damping_ratio',
            'x_angle_from_loa_deg', 'structural_noise_std_m_s2', 'electrical_noise_std_v', 'seed', 'response',
            'sampling')
    #: response -> the plant channel the seat is excited by.
    RESPONSES = {'relative_acceleration': 'dte_accel[m/s^2]', 'mesh_deflection': 'deflection_accel[m/s^2]'}
    SAMPLINGS = ('two_sample_mean', 'point')
    _MODE = 'below 0.4 x the DAQ rate'
    #: Valid range of each numeric parameter (the accelerometer node declares its parameters from it).
    RANGES = {
        'sensitivity_v_per_g': ParameterRange(1e-4, 100.0, 'V/g', 'sensor sensitivity'),
        'adc_range_v': ParameterRange(0.01, 100.0, 'V', 'DAQ input range +-'),
        'adc_bits': ParameterRange(4, 32, 'bit', 'DAQ resolution', integer=True),
        'loa_path_gain': ParameterRange(0.0, 100.0, '-', 'mesh -> bearing seat transmissibility, line of action'),
        'x_path_gain': ParameterRange(0.0, 100.0, '-', 'mesh -> bearing seat transmissibility, x'),
        'loa_resonance_hz': ParameterRange(1.0, 20_000.0, 'Hz', 'mounting-path mode, line of action', note=_MODE),
        'x_resonance_hz': ParameterRange(1.0, 20_000.0, 'Hz', 'mounting-path mode, x', note=_MODE),
        'loa_damping_ratio': ParameterRange(1e-3, 2.0, '-', 'mounting-path damping, line of action'),
        'x_damping_ratio': ParameterRange(1e-3, 2.0, '-', 'mounting-path damping, x'),
        'x_angle_from_loa_deg': ParameterRange(0.0, 90.0, 'deg', 'angle between x and the line of action'),
        'structural_noise_std_m_s2': ParameterRange(0.0, 1e4, 'm/s^2', 'broadband structure-borne noise'),
        'electrical_noise_std_v': ParameterRange(0.0, 10.0, 'V', 'sensor + cable noise'),
    }

    def __init__(self, sample_rate_hz=50_000, sensitivity_v_per_g=0.1, adc_range_v=5.0, adc_bits=16,
                 loa_path_gain=0.1, x_path_gain=0.1, loa_resonance_hz=2600.0, x_resonance_hz=1900.0,
                 loa_damping_ratio=0.05, x_damping_ratio=0.05, x_angle_from_loa_deg=70.0,
                 structural_noise_std_m_s2=0.5, electrical_noise_std_v=5e-4, seed=2,
                 response='relative_acceleration', sampling='two_sample_mean'):
        if response not in self.RESPONSES:
            raise ParameterError('response', response, 'one of ' + ', '.join(repr(r) for r in self.RESPONSES))
        if sampling not in self.SAMPLINGS:
            raise ParameterError('sampling', sampling, 'one of ' + ', '.join(repr(r) for r in self.SAMPLINGS))
        self.response, self.sampling = response, sampling
        self.source = self.RESPONSES[response]
        sample_rate_hz = _check('sample_rate_hz', sample_rate_hz, 1.0, 1e7, 'Hz')
        _check_ranges(self.RANGES, {
            'sensitivity_v_per_g': sensitivity_v_per_g, 'adc_range_v': adc_range_v, 'adc_bits': adc_bits,
            'loa_path_gain': loa_path_gain, 'x_path_gain': x_path_gain, 'loa_resonance_hz': loa_resonance_hz,
            'x_resonance_hz': x_resonance_hz, 'loa_damping_ratio': loa_damping_ratio,
            'x_damping_ratio': x_damping_ratio, 'x_angle_from_loa_deg': x_angle_from_loa_deg,
            'structural_noise_std_m_s2': structural_noise_std_m_s2, 'electrical_noise_std_v': electrical_noise_std_v},
            {'loa_resonance_hz': 0.4 * sample_rate_hz, 'x_resonance_hz': 0.4 * sample_rate_hz})
        self.sensitivity_v_per_g, self.adc_range_v = sensitivity_v_per_g, adc_range_v
        self.structural_noise_std_m_s2, self.electrical_noise_std_v = structural_noise_std_m_s2, electrical_noise_std_v
        self.lsb_v = 2.0 * adc_range_v / 2 ** adc_bits
        self.x_projection = math.cos(math.radians(x_angle_from_loa_deg))
        self.source_gains = (loa_path_gain, x_path_gain * self.x_projection)
        self._paths = [_ResonantPath(loa_resonance_hz, loa_damping_ratio, sample_rate_hz),
                       _ResonantPath(x_resonance_hz, x_damping_ratio, sample_rate_hz)]
        self.rng = np.random.default_rng(_seed(seed))

    @classmethod
    def from_mapping(cls, mapping, sample_rate_hz=50_000):
        """From the accelerometer node parameters."""
        return cls(sample_rate_hz=sample_rate_hz, **_pick(mapping, cls.KEYS))

    @property
    def volts_per_m_s2(self):
        """Nominal sensitivity in V per m/s^2."""
        return self.sensitivity_v_per_g / STANDARD_GRAVITY_M_S2

    def measure(self, channels, data):
        """Measured block (n, 2) in ``CHANNELS`` order from a plant block."""
        source = _column(channels, data, self.source)
        if self.sampling == 'point':
            # the instant's acceleration; the TE's own (slow) acceleration as sampled is taken out alike
            source = source + _column(channels, data, 'dte_accel_point[m/s^2]') - _column(channels, data,
                                                                                          'dte_accel[m/s^2]')
        n = len(source)
        noise = self.rng.standard_normal((n, 4))
        out = np.empty((n, 2))
        for i, (path, gain) in enumerate(zip(self._paths, self.source_gains)):
            seat = path(gain * source + self.structural_noise_std_m_s2 * noise[:, i])
            volts = seat * self.volts_per_m_s2 + self.electrical_noise_std_v * noise[:, 2 + i]
            volts = np.clip(np.round(volts / self.lsb_v) * self.lsb_v, -self.adc_range_v, self.adc_range_v)
            out[:, i] = volts / self.volts_per_m_s2
        return out

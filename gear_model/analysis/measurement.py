"""What a bag measured: the DAQ channels on one time base and its steady operating conditions.

:class:`Measurement` holds the measured channels of a bag (never ground
truth), the operating conditions :func:`find_segments` finds in them
(plateaus of measured speed and torques), how the encoders were zeroed and
the sensor parameters the bench recorded. It is the input of
:mod:`gear_model.analysis.compare`, :mod:`gear_model.analysis.calibration` and
:mod:`gear_model.analysis.diagnosis`.
"""
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from gear_model.analysis import signals as an
from gear_model.physics.parameters import ParameterError

__all__ = ['Segment', 'find_segments', 'Measurement', 'ENCODER_ZERO_AT_REST', 'ENCODER_ZERO_UNDER_LOAD',
           'rail_mask', 'RAIL_MIN_SAMPLES', 'SATURATION_LIMIT']

#: The encoders were zeroed with the bench at rest and unloaded (this bench: flanks touching):
#: the measured DTE is relative to the unloaded contact.
ENCODER_ZERO_AT_REST = 'at_rest'
#: The recording started on a running, loaded bench: the encoders' zero is an arbitrary shaft
#: position, so the DTE's mean (and the maximum DTE) and the mesh phase are not known.
ENCODER_ZERO_UNDER_LOAD = 'under_load'
#: A condition is steady once its mean DTE stays within this of its final value [m]
#: (a step of 4.5 um within a condition left 1.4e-7 m at wheel order 1 of its TSA, 2x its floor).
DRIFT_TOLERANCE_M = 1.5e-6
#: Band of that mean, as a fraction of the wheel frequency (below every shaft order).
DRIFT_BAND_WHEEL_ORDERS = 0.3
#: Below these the first 10 ms count as "at rest": input speed [rpm], torques [N m].
_REST_SPEED_RPM = 1.0
_REST_TORQUE_NM = 0.5
#: Samples that must sit exactly on a channel's extreme value before it counts as a rail of the
#: DAQ: a clipped channel repeats its full-scale code, a noisy unclipped one visits its extreme
#: once or twice.
RAIL_MIN_SAMPLES = 4
#: Fraction of a span's accelerometer samples on the rails above which the span's acceleration
#: is saturated (a clipped peak spreads its power over every order).
SATURATION_LIMIT = 1e-4


@dataclass(frozen=True)
class Segment:
    """One steady operating condition of a measurement.

    Attributes
    ----------
    start_s, stop_s : float
        Span in the measurement's time base [s].
    pinion_speed_rpm, input_torque_nm, output_torque_nm : float
        Means of the measured input speed and shaft torques over the span.
    """

    start_s: float
    stop_s: float
    pinion_speed_rpm: float
    input_torque_nm: float
    output_torque_nm: float

    @property
    def label(self):
        return '%.0f rpm, %.2f N m' % (self.pinion_speed_rpm, self.input_torque_nm)


#: Speed swing (sd within SWING_WINDOW_S windows, share of the mean speed) above which a record's
#: drive train is said to oscillate rather than to run steadily.
SWING_SHARE = 0.05
SWING_WINDOW_S = 0.05


def oscillation(time_s, input_speed_rpm, input_torque_nm):
    """Why no condition is steady, when the drive train oscillates: the speed swinging by more than
    ``SWING_SHARE`` of its mean within ``SWING_WINDOW_S`` windows (median over the second half of
    the record), in words with the input torque's strongest frequency, also in pinion orders (on a
    mesh harmonic: an input-shaft mode the mesh excites); '' otherwise."""
    t = np.asarray(time_s, dtype=float)
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    w = max(2, int(round(SWING_WINDOW_S / np.median(np.diff(t)))))

    def swing(values):
        v = np.asarray(values, dtype=float)[half]
        v = v[:v.size // w * w].reshape(-1, w)
        return float(np.median(v.std(axis=1))), float(np.mean(v))

    if half.sum() < 2 * w:
        return ''
    speed_sd, speed = swing(input_speed_rpm)
    torque_sd, torque = swing(input_torque_nm)
    if not speed_sd > SWING_SHARE * abs(speed):
        return ''
    torque_half = np.asarray(input_torque_nm, dtype=float)[half]
    spectrum = np.abs(np.fft.rfft((torque_half - torque_half.mean()) * np.hanning(torque_half.size)))
    freq_hz = np.fft.rfftfreq(torque_half.size, float(np.median(np.diff(t))))
    peak_hz = float(freq_hz[np.argmax(np.where(freq_hz > 1.0, spectrum, 0.0))])
    pinion_orders = peak_hz / max(abs(speed) / 60.0, 1e-9)
    return ('the drive train oscillates at %.0f Hz (%.2f pinion orders): within %.2f s the input speed swings '
            '+-%.0f rpm (sd) about %.0f rpm and the input torque +-%.1f N m about %.1f N m (on a whole '
            'multiple of the pinion\'s teeth in pinion orders: a shaft mode the mesh excites, e.g. an input-shaft '
            'mode, the catalogue\'s input_shaft_compliance; elsewhere: a self-excited oscillation, e.g. an unstable '
            'speed loop); record at another speed, or damp or retune the drive' % (
                peak_hz, pinion_orders, SWING_WINDOW_S, speed_sd, speed, torque_sd, torque))


def why_no_condition(time_s, input_speed_rpm, input_torque_nm):
    """What to do about a record without a steady condition: its :func:`oscillation`, else record longer."""
    return oscillation(time_s, input_speed_rpm, input_torque_nm) or 'record longer at constant speed and load'


#: Span of the running median of window means a plateau is judged on [s] (module's find_segments).
PLATEAU_MEDIAN_S = 0.45


def find_segments(time_s, input_speed_rpm, input_torque_nm, output_torque_nm, output_speed_rpm,
                  min_wheel_revolutions=3.0, settle_s=0.3, window_s=0.05, gap_times_s=()):
    """Steady plateaus of measured speed and torques.

    Consecutive ``window_s`` windows whose mean speed and torques stay within
    a tolerance of the plateau's running mean (speed: 3 rpm or 1 %; torques:
    0.25 N m or 5 %) form a plateau; ramps and load steps break it, so do the
    times in ``gap_times_s`` (dropped blocks). The first ``settle_s`` and
    trailing windows off the plateau's median by more than a quarter of the
    tolerance and more than 3 robust sd of its window means (the next step's
    onset) are dropped; plateaus shorter than
    ``min_wheel_revolutions``, slower than 30 rpm or whose drive train
    oscillates (:func:`oscillation`) are not conditions. The window means are
    judged through a centred running median over ``PLATEAU_MEDIAN_S``: it keeps
    the edges of steps and ramps where they are, and a bench whose speed
    scatters about a steady mean (a fluctuating brake torque behind a slow
    speed loop: +-1 % of 450 rpm within 50 ms windows, measured on a drawn
    bench with a 1 % brake fluctuation) stays one plateau instead of breaking
    at every excursion. Where the record's window means scatter more than the
    tolerance allows (a speed scattering by 3 %), the tolerance is 4 sd of that
    scatter as it remains in the median (a robust sd from successive window
    means, which a step or a ramp barely moves).

    Parameters
    ----------
    time_s, input_speed_rpm, input_torque_nm, output_torque_nm, output_speed_rpm : array_like
        Measured channels on one time base [s, rpm, N m, N m, rpm].
    min_wheel_revolutions, settle_s, window_s : float
    gap_times_s : sequence of float
        Times [s] where the record has a gap.

    Returns
    -------
    list of Segment
    """
    t = an._finite_1d('time_s', time_s)
    cols = [an._finite_1d(n, v) for n, v in (('input_speed_rpm', input_speed_rpm),
                                              ('input_torque_nm', input_torque_nm),
                                              ('output_torque_nm', output_torque_nm),
                                              ('output_speed_rpm', output_speed_rpm))]
    an._same_length('time_s and the channels', [t] + cols)
    fs = 1.0 / np.median(np.diff(t))
    w = max(1, int(round(window_s * fs)))
    nwin = t.size // w
    if nwin < 1:
        return []
    means = np.array([c[:nwin * w].reshape(nwin, w).mean(axis=1) for c in cols]).T
    span = 2 * int(round(PLATEAU_MEDIAN_S / window_s / 2.0)) + 1
    judged = ndimage.median_filter(means, size=(span, 1), mode='nearest')
    # the record's own scatter of window means (robust sd from successive differences, which a step
    # or a ramp barely moves), as it remains in the median: 4 sd of it are no change of condition
    noise = (1.4826 * np.median(np.abs(np.diff(means, axis=0)), axis=0) / math.sqrt(2.0) if nwin > 1
             else np.zeros(means.shape[1]))
    judged_scatter = 4.0 * 1.2533 * noise / math.sqrt(span)
    starts = t[:nwin * w:w]
    gaps = np.sort(np.asarray(gap_times_s, dtype=float))

    def steady(values, ref, scale, scatter=(0.0, 0.0, 0.0)):
        return (abs(values[0] - ref[0]) <= max(scale * max(3.0, 0.01 * abs(ref[0])), scatter[0])
                and all(abs(values[i] - ref[i]) <= max(scale * max(0.25, 0.05 * abs(ref[i])), scatter[i])
                        for i in (1, 2)))

    runs, cur = [], [0]
    for j in range(1, nwin):
        if steady(judged[j], judged[cur].mean(axis=0), 1.0, judged_scatter) and \
                not np.any((gaps > starts[cur[0]]) & (gaps <= starts[j] + window_s)):
            cur.append(j)
        else:
            runs.append(cur)
            cur = [j]
    runs.append(cur)
    skip = int(round(settle_s / window_s))
    out = []
    for run in runs:
        body = run[skip:]             # the first settle_s: the drive and brake still settle
        if len(body) < 2:
            continue
        ref = np.median(means[body], axis=0)
        # the plateau's own scatter of window means (a speed meter's counts alternating between two
        # values: +-0.8 rpm at 200 rpm) is no drift: 3 robust sd of it at least
        scatter = 3.0 * 1.4826 * np.median(np.abs(means[body] - ref), axis=0)
        while len(body) > 2 and not steady(means[body[-1]], ref, 0.25, scatter):
            body.pop()                # the onset of the next step already drifts
        start, stop = starts[body[0]], starts[body[-1]] + w / fs
        sel = (t >= start) & (t < stop)
        speed, tin, tout, wheel_rpm = (c[sel].mean() for c in cols)
        if speed < 30.0 or (stop - start) * wheel_rpm / 60.0 < min_wheel_revolutions:
            continue
        if oscillation(t[sel], cols[0][sel], cols[1][sel]):
            continue                  # window means of a drive train in resonance can look steady: not a condition
        out.append(Segment(float(start), float(stop), float(speed), float(tin), float(tout)))
    return out


def rail_mask(values):
    """The samples of ``values`` on a rail of the DAQ (clipped at its range).

    A rail is the channel's maximum (or minimum) when at least
    :data:`RAIL_MIN_SAMPLES` samples sit exactly on it, more than on the
    nearest other value: a saturated ADC returns its full-scale code for every
    clipped sample, while a channel that does not reach its range thins out
    towards its extreme (a noise's tail; only a signal within a few codes of
    the quantization step repeats its extreme code without clipping).

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> x = np.round(rng.normal(0.0, 30.0, 100_000) / 0.015) * 0.015
    >>> int(rail_mask(x).sum()), int(rail_mask(np.clip(x, -90.0, 90.0)).sum())
    (0, 292)
    """
    values = np.asarray(values, dtype=float)
    mask = np.zeros(values.size, dtype=bool)
    if values.size == 0:
        return mask
    levels, counts = np.unique(values, return_counts=True)
    for end, inner in ((-1, -2), (0, 1)):
        if counts[end] >= RAIL_MIN_SAMPLES and (levels.size < 2 or counts[end] > counts[inner]):
            mask |= values == levels[end]
    return mask


def _counts_per_rev(counts, angle_rad):
    i = np.flatnonzero(np.abs(counts) >= 1000)
    if not i.size:
        return an.ENCODER_COUNTS_PER_REV
    return int(round(2 * np.pi * counts[i[0]] / angle_rad[i[0]]))


@dataclass
class Measurement:
    """Measured DAQ channels of a bag on the encoders' time base.

    Attributes
    ----------
    time_s : ndarray
        Sample times from the first encoder sample [s] (exact, from block labels).
    t0_ns : int
        Acquisition time of the first sample [ns].
    sample_rate_hz : float
    pinion_angle_rad, wheel_angle_rad : ndarray
        Quantized encoder angles [rad].
    input_torque_nm, output_torque_nm, input_speed_rpm, output_speed_rpm : ndarray
        Torque-speed meters.
    accel_loa_m_s2 : ndarray
        Accelerometer along the line of action [m/s^2].
    counts_per_rev : int
        Encoder counts per revolution (from counts vs angle channels).
    segments : list of Segment
    warnings : list of str
    gap_times_s : list of float
    encoder_zero : str
        :data:`ENCODER_ZERO_AT_REST` or :data:`ENCODER_ZERO_UNDER_LOAD`, from
        the first 10 ms (speed below 1 rpm and torques below 0.5 N m: at rest).
    sensor_parameters : dict
        ``{node: {parameter: value}}`` the bench recorded on
        ``daq/sensor_parameters`` (empty if the bag has none).
    """

    time_s: np.ndarray
    t0_ns: int
    sample_rate_hz: float
    pinion_angle_rad: np.ndarray
    wheel_angle_rad: np.ndarray
    input_torque_nm: np.ndarray
    output_torque_nm: np.ndarray
    input_speed_rpm: np.ndarray
    output_speed_rpm: np.ndarray
    accel_loa_m_s2: np.ndarray
    counts_per_rev: int = an.ENCODER_COUNTS_PER_REV
    segments: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    gap_times_s: list = field(default_factory=list)
    encoder_zero: str = ENCODER_ZERO_AT_REST
    sensor_parameters: dict = field(default_factory=dict)

    @classmethod
    def from_bag(cls, bag, **segment_options):
        """From :class:`gear_bench.bags.reader.BagData` (measured topics only).

        Torque and accelerometer samples are matched to the encoder samples by
        their exact times (one DAQ); a topic on another time base is
        interpolated onto the encoder times, with a warning.
        """
        enc = bag.measured('daq/encoders')
        warnings = list(bag.warnings)
        t_ns = enc.time_ns
        keep = np.ones(t_ns.size, dtype=bool)
        others = {}
        for rel in ('daq/torque', 'daq/accel'):
            ts = bag.measured(rel)
            common, ie, io = np.intersect1d(t_ns, ts.time_ns, assume_unique=True, return_indices=True)
            if common.size >= 0.5 * t_ns.size:
                mask = np.zeros(t_ns.size, dtype=bool)
                mask[ie] = True
                keep &= mask
                others[rel] = (ts, ie, io)
            else:
                warnings.append('%s is not sampled with the encoders (%d of %d sample times shared): '
                                'interpolated onto the encoder times' % (ts.topic, common.size, t_ns.size))
                others[rel] = (ts, None, None)
        if keep.sum() < t_ns.size:
            warnings.append('%d encoder samples without torque/accel samples at the same time were left out'
                            % (t_ns.size - keep.sum()))

        def column(rel, name):
            ts, ie, io = others[rel]
            if ie is None:
                return np.interp(enc.time_ns[keep], ts.time_ns, ts.channel(name))
            full = np.empty(enc.time_ns.size)
            full[ie] = ts.channel(name)[io]
            return full[keep]

        t_ns = t_ns[keep]
        time_s = (t_ns - t_ns[0]) * 1e-9
        gap_times = sorted({(ts.time_ns[i] - t_ns[0]) * 1e-9 for ts in (enc,) + tuple(o[0] for o in others.values())
                            for i, _ in ts.gaps})
        m = cls(time_s=time_s, t0_ns=int(t_ns[0]), sample_rate_hz=float(enc.fs_hz),
                pinion_angle_rad=enc.channel('pinion_angle')[keep],
                wheel_angle_rad=enc.channel('wheel_angle')[keep],
                input_torque_nm=column('daq/torque', 'input_torque'),
                output_torque_nm=column('daq/torque', 'output_torque'),
                input_speed_rpm=column('daq/torque', 'input_speed'),
                output_speed_rpm=column('daq/torque', 'output_speed'),
                accel_loa_m_s2=column('daq/accel', 'accel_loa'),
                counts_per_rev=_counts_per_rev(enc.channel('pinion_counts')[keep],
                                               enc.channel('pinion_angle')[keep]),
                warnings=warnings, gap_times_s=gap_times,
                sensor_parameters=dict(bag.sensor_parameters))
        m.encoder_zero = _encoder_zero(m)
        m.segments = find_segments(m.time_s, m.input_speed_rpm, m.input_torque_nm, m.output_torque_nm,
                                   m.output_speed_rpm, gap_times_s=gap_times, **segment_options)
        if not m.segments:
            m.warnings.append('no steady operating condition of >= 3 wheel revolutions found: '
                              + why_no_condition(m.time_s, m.input_speed_rpm, m.input_torque_nm))
        return m

    def accel_saturation(self, segment):
        """``(fraction, rails)``: the fraction of ``segment``'s accelerometer samples on the DAQ's rails
        (:func:`rail_mask`, the rails found over the whole recording) and the rail values [m/s^2]."""
        on = rail_mask(self.accel_loa_m_s2)
        sl = self.segment_slice(segment)
        rails = sorted({float(v) for v in self.accel_loa_m_s2[on]})
        return float(np.mean(on[sl])), rails

    @property
    def dte_mean_known(self):
        """True when the encoders were zeroed at rest, so the DTE's mean (max DTE) is measured."""
        return self.encoder_zero == ENCODER_ZERO_AT_REST

    def segment_slice(self, segment):
        """Sample slice of ``segment`` in this measurement's arrays."""
        lo, hi = np.searchsorted(self.time_s, [segment.start_s, segment.stop_s])
        if hi - lo < 2:
            raise ParameterError('segment', segment, 'a span inside the measurement (%.3f .. %.3f s)'
                                 % (self.time_s[0], self.time_s[-1]))
        return slice(int(lo), int(hi))

    def steady_segments(self, geometry, min_wheel_revolutions=3.0):
        """The conditions with the spans where the DTE's mean still moves cut off, and warnings.

        A plateau of speed and torques is not yet steady while the mean mesh
        deflection moves (the thermal backlash and modulus settle, a load
        still creeps): its mean (the encoder DTE low-passed at
        ``DRIFT_BAND_WHEEL_ORDERS`` of the wheel frequency) must stay within
        ``DRIFT_TOLERANCE_M`` of its value over the condition's second half.
        The start (and end) where it does not is cut off; a condition left
        shorter than ``min_wheel_revolutions`` is dropped. The cuts are
        warnings.
        """
        out, warnings = [], []
        for seg in self.segments:
            sl = self.segment_slice(seg)
            wheel_hz = seg.pinion_speed_rpm / 60.0 * geometry.z1 / geometry.z2
            # filtered over the condition and up to 1 s either side, so its own edges stay outside
            margin = int(self.sample_rate_hz)
            wide = slice(max(sl.start - margin, 0), min(sl.stop + margin, self.time_s.size))
            dte = an.dte_from_encoders(self.pinion_angle_rad[wide], self.wheel_angle_rad[wide], geometry.rb1,
                                       geometry.rb2, self.counts_per_rev)
            mean = an.lowpass_zero_phase(dte, self.sample_rate_hz, DRIFT_BAND_WHEEL_ORDERS * wheel_hz)
            mean = mean[sl.start - wide.start:sl.stop - wide.start]
            t = self.time_s[sl]
            edge = 0
            n = mean.size
            reference = float(np.median(mean[n // 2:]))
            off = np.abs(mean - reference) > DRIFT_TOLERANCE_M
            head = np.flatnonzero(off[edge:n // 2])
            tail = np.flatnonzero(off[n // 2:n - edge])
            start = t[edge + head[-1]] if head.size else seg.start_s
            stop = t[n // 2 + tail[0]] if tail.size else seg.stop_s
            if start > seg.start_s or stop < seg.stop_s:
                moved = float(np.max(np.abs(mean[edge:n - edge] - reference)))
                if (stop - start) * wheel_hz < min_wheel_revolutions:
                    warnings.append('%s: left out, its DTE mean moves by %.2g m (more than %.2g m: thermal or '
                                    'load settling); record longer at steady speed and load'
                                    % (seg.label, moved, DRIFT_TOLERANCE_M))
                    continue
                warnings.append('%s: %.2f s at the start%s left out, the DTE mean still moved by %.2g m there '
                                '(thermal or load settling)' % (
                                    seg.label, start - seg.start_s,
                                    '' if stop >= seg.stop_s else ' and %.2f s at the end' % (seg.stop_s - stop),
                                    moved))
                sel = (self.time_s >= start) & (self.time_s < stop)
                seg = Segment(float(start), float(stop), seg.pinion_speed_rpm,
                              float(np.mean(self.input_torque_nm[sel])), float(np.mean(self.output_torque_nm[sel])))
            out.append(seg)
        return out, warnings



def _encoder_zero(m):
    """How the encoders were zeroed: at rest if the first 10 ms are at rest and unloaded."""
    n = max(1, int(round(0.01 * m.sample_rate_hz)))
    at_rest = (np.max(np.abs(m.input_speed_rpm[:n])) < _REST_SPEED_RPM
               and np.max(np.abs(m.input_torque_nm[:n])) < _REST_TORQUE_NM
               and np.max(np.abs(m.output_torque_nm[:n])) < _REST_TORQUE_NM)
    return ENCODER_ZERO_AT_REST if at_rest else ENCODER_ZERO_UNDER_LOAD

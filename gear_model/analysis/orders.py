"""Order analysis of a speed sweep (run-up, coast-down): the order map against speed and the mesh mode it shows.

Computed order tracking: the signal (DTE from the encoders, or the acceleration) is
band-limited once (half a mesh order above the highest mesh harmonic kept, at the highest
speed), resampled uniformly in the pinion's encoder angle, and cut into windows of whole
pinion revolutions; a Hann-windowed FFT of each gives the peak amplitude of every pinion
order (resolution 1 / revolutions per window), at the window's mean speed
(:func:`order_map`).

A mesh harmonic k sweeps the frequency ``k z1 n / 60``; where it crosses a mode of the
pair its amplitude peaks. :func:`fit_mode` fits one damped mode to the mesh harmonics'
amplitudes against their frequency, jointly (one natural frequency and damping ratio, one
static amplitude per harmonic): the DTE responds as the mesh deflection of a
single-degree-of-freedom oscillator excited by the static transmission error,
``|X_k(f)| = c_k |H(f)|``, ``H = 1 / (1 - r^2 + 2 i zeta r)``, ``r = f / f_n``; the
acceleration as ``c_k f^2 |H(f)|``. The crossing speed of harmonic k is
``60 f_n / (k z1)`` [rpm].
"""
import math
from dataclasses import dataclass

import numpy as np

from gear_model.analysis.signals import (ENCODER_COUNTS_PER_REV, TWO_PI, dte_from_encoders, lowpass_zero_phase,
                                         smooth_encoder_angle)
from gear_model.physics.parameters import ParameterError

__all__ = ['OrderMap', 'order_map', 'ModeFit', 'fit_mode', 'crossing_speeds_rpm', 'sweep_signal']

#: Slowest pinion speed an order map uses [rpm] (slower: too few revolutions, a grid too fine).
MIN_SPEED_RPM = 20.0


@dataclass(frozen=True)
class OrderMap:
    """Pinion-order amplitudes against speed.

    Attributes
    ----------
    time_s, pinion_speed_rpm : ndarray
        Centre time [s] and mean pinion speed [rpm] of each window.
    orders : ndarray
        Pinion orders ``0, 1/R, 2/R, ...`` (R revolutions per window).
    amplitude : ndarray
        ``[window, order]`` peak amplitude [unit of the signal].
    z1 : int
        Pinion teeth (mesh order k is pinion order ``k z1``).
    unit : str
        Unit of the signal.
    """

    time_s: np.ndarray
    pinion_speed_rpm: np.ndarray
    orders: np.ndarray
    amplitude: np.ndarray
    z1: int
    unit: str

    def mesh_harmonic(self, k):
        """Amplitude of mesh harmonic ``k`` (pinion order ``k z1``) in every window."""
        j = int(np.argmin(np.abs(self.orders - k * self.z1)))
        return self.amplitude[:, j]

    def frequency_hz(self, order):
        """Frequency of pinion ``order`` in every window [Hz]."""
        return order * self.pinion_speed_rpm / 60.0


def _forward_span(angle_rad, sample_rate_hz):
    """Slice of the samples where the pinion turns forward faster than MIN_SPEED_RPM throughout."""
    speed_rpm = np.gradient(angle_rad) * sample_rate_hz * 60.0 / TWO_PI
    slow = np.flatnonzero(speed_rpm < MIN_SPEED_RPM)
    if slow.size == 0:
        return slice(0, angle_rad.size)
    gaps = np.diff(np.concatenate([[-1], slow, [angle_rad.size]]))
    j = int(np.argmax(gaps))
    start = (-1 if j == 0 else slow[j - 1]) + 1
    return slice(int(start), int(start + gaps[j] - 1))


def order_map(time_s, pinion_angle_rad, x, sample_rate_hz, z1, max_mesh_harmonic=8, revolutions_per_window=4,
              hop_revolutions=1, counts_per_rev=ENCODER_COUNTS_PER_REV, unit=''):
    """The order map of ``x`` over the part of the record where the pinion turns faster than MIN_SPEED_RPM.

    Parameters
    ----------
    time_s : array_like
        Sample times [s].
    pinion_angle_rad : array_like
        The pinion encoder's angle [rad] (quantized; smoothed here).
    x : array_like
        Signal (DTE [m], acceleration [m/s^2]).
    sample_rate_hz : float
        [Hz].
    z1 : int
        Pinion teeth.
    max_mesh_harmonic : int
        Highest mesh harmonic kept (pinion orders up to ``(K + 1/2) z1``).
    revolutions_per_window, hop_revolutions : int
        Window length and step [pinion revolutions].
    counts_per_rev : int
        Encoder counts per revolution.
    unit : str
        Unit of ``x``.

    Returns
    -------
    OrderMap
    """
    t = np.asarray(time_s, dtype=float)
    fs = float(sample_rate_hz)
    top_order = (max_mesh_harmonic + 0.5) * z1
    raw = np.asarray(pinion_angle_rad, dtype=float)
    f1_max = float(np.percentile(np.gradient(raw), 99.5) * fs / TWO_PI)
    if f1_max * 60.0 < MIN_SPEED_RPM:
        raise ParameterError('pinion_angle_rad', 'top speed %.3g rpm' % (f1_max * 60.0),
                             'a record where the pinion turns faster than %g rpm' % MIN_SPEED_RPM)
    cutoff = min(top_order * f1_max, 0.4 * fs)
    angle = smooth_encoder_angle(raw, fs, cutoff, counts_per_rev)
    span = _forward_span(angle, fs)
    angle, xs, ts = angle[span], lowpass_zero_phase(np.asarray(x, dtype=float), fs, cutoff)[span], t[span]
    if angle.size < 2 or angle[-1] - angle[0] < TWO_PI * revolutions_per_window:
        raise ParameterError('pinion_angle_rad', 'span %.3g rev above %g rpm' % (
            (angle[-1] - angle[0]) / TWO_PI if angle.size > 1 else 0.0, MIN_SPEED_RPM),
            'at least %d revolutions of the pinion; record longer' % revolutions_per_window)
    # grid: its Nyquist order above the band edge even at the slowest speed used
    samples_per_rev = int(2 ** math.ceil(math.log2(max(2.5 * cutoff / (MIN_SPEED_RPM / 60.0), 4 * top_order))))
    step = TWO_PI / samples_per_rev
    grid = np.arange(math.ceil(angle[0] / step), math.floor(angle[-1] / step) + 1) * step
    xg = np.interp(grid, angle, xs)
    tg = np.interp(grid, angle, ts)
    n = revolutions_per_window * samples_per_rev
    hop = hop_revolutions * samples_per_rev
    window = np.hanning(n)
    gain = 2.0 / window.sum()
    n_orders = int(top_order * revolutions_per_window) + 1
    rows, times, speeds = [], [], []
    for start in range(0, grid.size - n + 1, hop):
        seg = xg[start:start + n]
        spectrum = np.abs(np.fft.rfft((seg - seg.mean()) * window)) * gain
        rows.append(spectrum[:n_orders])
        dt = tg[start + n - 1] - tg[start]
        times.append(0.5 * (tg[start] + tg[start + n - 1]))
        speeds.append(60.0 * revolutions_per_window / dt)
    return OrderMap(np.array(times), np.array(speeds), np.arange(n_orders) / revolutions_per_window,
                    np.array(rows), int(z1), unit)


def sweep_signal(measurement, geometry, channel):
    """``(signal, unit)`` of a measurement for :func:`order_map`: the encoder DTE [m] or the acceleration [m/s^2]."""
    m = measurement
    if channel == 'dte':
        return dte_from_encoders(m.pinion_angle_rad, m.wheel_angle_rad, geometry.rb1, geometry.rb2,
                                 m.counts_per_rev), 'm'
    if channel == 'accel':
        return np.asarray(m.accel_loa_m_s2, dtype=float), 'm/s^2'
    raise ParameterError('channel', channel, "'dte' or 'accel'")


@dataclass(frozen=True)
class ModeFit:
    """One damped mode fitted to the mesh harmonics of a sweep.

    Attributes
    ----------
    natural_frequency_hz, damping_ratio : float
    harmonics : tuple of int
        The mesh harmonics fitted.
    rms_log_error : float
        RMS of log(measured / fitted amplitude) over the points fitted.
    n_points : int
    """

    natural_frequency_hz: float
    damping_ratio: float
    harmonics: tuple
    rms_log_error: float
    n_points: int


def _response(f, fn, zeta, channel):
    r = f / fn
    h = 1.0 / np.sqrt((1.0 - r ** 2) ** 2 + (2.0 * zeta * r) ** 2)
    return h * f ** 2 if channel == 'accel' else h


def fit_mode(order_map, harmonics, channel='dte', frequency_range_hz=(200.0, 5000.0),
             damping_range=(0.02, 0.8)):
    """Fit one damped mode to the amplitudes of ``harmonics`` against frequency (module docstring).

    A grid over the natural frequency (1 % steps) and the damping ratio (2 % steps), the
    static amplitudes solved in closed form in log space at each point, refined once on a
    finer grid around the best.

    Returns
    -------
    ModeFit
    """
    f, a, k_of = [], [], []
    for k in harmonics:
        amp = order_map.mesh_harmonic(k)
        ok = amp > 0
        f.append(order_map.frequency_hz(k * order_map.z1)[ok])
        a.append(np.log(amp[ok]))
        k_of.append(np.full(int(ok.sum()), k))
    f, log_a, k_of = np.concatenate(f), np.concatenate(a), np.concatenate(k_of)
    if f.size < 3 * len(harmonics):
        raise ParameterError('order_map', '%d points' % f.size, 'a sweep with more windows (record longer)')

    order = np.argsort(k_of, kind='stable')
    f, log_a, k_of = f[order], log_a[order], k_of[order]
    starts = np.flatnonzero(np.r_[True, np.diff(k_of) != 0])
    counts = np.diff(np.r_[starts, k_of.size])

    def search(fns, zetas):
        """(misfit, fn, zeta) of the best grid point: each harmonic's static amplitude is its mean log ratio."""
        best = (np.inf, None, None)
        for fn in fns:
            resid = log_a[None, :] - np.log(_response(f[None, :], fn, zetas[:, None], channel))
            resid -= np.repeat(np.add.reduceat(resid, starts, axis=1) / counts, counts, axis=1)
            rms = np.sqrt(np.mean(resid ** 2, axis=1))
            j = int(np.argmin(rms))
            if rms[j] < best[0]:
                best = (float(rms[j]), float(fn), float(zetas[j]))
        return best

    lo, hi = frequency_range_hz
    best = search(np.geomspace(lo, hi, int(math.log(hi / lo) / math.log(1.01)) + 1),
                  np.geomspace(*damping_range, int(math.log(damping_range[1] / damping_range[0]) / math.log(1.02)) + 1))
    _, fn, zeta = best
    best = search(fn * np.linspace(0.99, 1.01, 21), zeta * np.linspace(0.98, 1.02, 9))
    return ModeFit(best[1], best[2], tuple(int(k) for k in harmonics), best[0], int(f.size))


def crossing_speeds_rpm(natural_frequency_hz, z1, harmonics):
    """``{k: 60 f_n / (k z1)}``: the pinion speed [rpm] at which mesh harmonic k crosses the mode."""
    return {int(k): 60.0 * natural_frequency_hz / (k * z1) for k in harmonics}

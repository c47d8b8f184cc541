"""Analysis of bench signals: DTE from encoders, spectra, orders, TSA, floor.

Small pure functions on numpy arrays (no ROS import), used by the live
analyzer (:mod:`gear_model.analysis.streaming`), ``gear-bench compare`` and the
diagnosis.

- DTE on the line of action from the two encoder angles: Eq. 32 of the paper
  (``DTE = theta2 * i - theta1`` in pinion angle) multiplied by ``-rb1``, the
  contract's sign: ``dte_m = rb1*theta1 - rb2*theta2`` (positive when the
  pinion drives; Eq. 27's ``q + e``).
- The encoders count 3600 P/R x4 = 14400 counts/rev, i.e. 1.3e-5 m (pinion)
  and 2.3e-5 m (wheel) along the line of action: as large as the DTE itself.
  DTE figures are therefore taken in the angle domain, low-passed far below
  the count order and time-synchronously averaged (TSA) per shaft; the
  quantization is asynchronous with the shaft angle at running speed and
  averages down as 1/sqrt(revolutions). :func:`measurement_floor` gives the
  floor that remains. See docs/analysis.md.

Examples
--------
>>> import numpy as np
>>> from gear_model.analysis.signals import order_spectrum
>>> x = np.cos(21 * 2 * np.pi * np.arange(1344) / 1344)
>>> orders, c = order_spectrum(x)
>>> int(orders[np.argmax(abs(c))]), round(float(abs(c[21])), 6)
(21, 1.0)
"""
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import signal

from gear_model.physics.parameters import ParameterError

__all__ = [
    'ENCODER_COUNTS_PER_REV', 'dte_from_angles', 'dte_from_encoders', 'encoder_count_loa_m', 'lowpass_zero_phase',
    'smooth_encoder_angle', 'shaft_frequency_hz', 'amplitude_spectrum', 'order_axis',
    'resample_to_angle', 'Tsa', 'time_synchronous_average', 'order_spectrum', 'ShaftTsa',
    'shaft_tsa', 'shaft_tsas', 'without_mesh_orders', 'OrderComponent', 'order_components', 'OrderSplit',
    'split_energy_by_order',
    'split_by_tooth', 'split_by_sector', 'describe_order_split', 'dominant_mesh_harmonic',
    'mesh_frequency_estimate', 'MeasurementFloor', 'measurement_floor',
]

#: 3600 pulses/rev (Table 4, E6C3-CWZ3EH) counted x4 in quadrature.
ENCODER_COUNTS_PER_REV = 14400
TWO_PI = 2.0 * np.pi


def _finite_1d(name, x):
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ParameterError(name, 'array of shape %s' % (a.shape,), 'a 1-D array of samples')
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ParameterError(name, '%s at sample %d' % (a[bad[0]], bad[0]),
                             'finite samples only; drop or repair the NaN/inf samples')
    return a


def _positive(name, value):
    if not (np.isfinite(value) and value > 0):
        raise ParameterError(name, value, 'a finite number > 0')
    return float(value)


def _same_length(names, arrays):
    n = {len(a) for a in arrays}
    if len(n) != 1:
        raise ParameterError(names, [len(a) for a in arrays], 'arrays of equal length')


def dte_from_angles(pinion_angle_rad, wheel_angle_rad, rb1_m, rb2_m):
    """DTE along the line of action, Eq. 32 in the contract's sign.

    Parameters
    ----------
    pinion_angle_rad, wheel_angle_rad : array_like
        Shaft angles theta1, theta2 [rad].
    rb1_m, rb2_m : float
        Base radii [m].

    Returns
    -------
    ndarray
        ``rb1*theta1 - rb2*theta2`` [m] (= -rb1 x Eq. 32).
    """
    t1 = _finite_1d('pinion_angle_rad', pinion_angle_rad)
    t2 = _finite_1d('wheel_angle_rad', wheel_angle_rad)
    _same_length('pinion_angle_rad, wheel_angle_rad', (t1, t2))
    return _positive('rb1_m', rb1_m) * t1 - _positive('rb2_m', rb2_m) * t2


def dte_from_encoders(pinion_angle_rad, wheel_angle_rad, rb1_m, rb2_m,
                      counts_per_rev=ENCODER_COUNTS_PER_REV):
    """DTE [m] from quantized encoder angles, Eq. 32 with the counting bias removed.

    Whole-count (``floor``) counting reads each angle half a count low on
    average, which would bias the DTE by ``(rb2 - rb1) * pi / counts_per_rev``
    (+5e-6 m here); half a count is added back to both angles.
    """
    half_count = np.pi / _positive('counts_per_rev', counts_per_rev)
    return dte_from_angles(pinion_angle_rad, wheel_angle_rad, rb1_m, rb2_m) + (rb1_m - rb2_m) * half_count


def encoder_count_loa_m(base_radius_m, counts_per_rev=ENCODER_COUNTS_PER_REV):
    """One encoder count expressed on the line of action [m]: ``rb * 2 pi / counts``."""
    return _positive('base_radius_m', base_radius_m) * TWO_PI / _positive('counts_per_rev', counts_per_rev)


def lowpass_zero_phase(x, sample_rate_hz, cutoff_hz, order=4):
    """Zero-phase Butterworth low-pass (``scipy.signal.sosfiltfilt``).

    Parameters
    ----------
    x : array_like
        Samples.
    sample_rate_hz, cutoff_hz : float
        Sample rate and -3 dB cut-off (applied twice) [Hz]; ``0 < cutoff < fs/2``.
    order : int
        Butterworth order.
    """
    a = _finite_1d('x', x)
    fs = _positive('sample_rate_hz', sample_rate_hz)
    fc = _positive('cutoff_hz', cutoff_hz)
    if fc >= 0.5 * fs:
        raise ParameterError('cutoff_hz', fc, 'below the Nyquist frequency %.6g Hz' % (0.5 * fs))
    sos = _butter_sos(int(order), fc, fs)
    if a.size <= 3 * (2 * len(sos) + 1):
        raise ParameterError('x', '%d samples' % a.size, 'more samples than the filter padding')
    return signal.sosfiltfilt(sos, a)


def smooth_encoder_angle(angle_rad, sample_rate_hz, cutoff_hz, counts_per_rev=ENCODER_COUNTS_PER_REV):
    """Quantized encoder angle -> smooth angle (low-passed about its linear trend).

    The encoder counts whole counts (``floor``), which reads half a count low
    on average; half a count is added back.

    Parameters
    ----------
    angle_rad : array_like
        Quantized angle [rad] (counts x 2 pi / counts_per_rev).
    sample_rate_hz, cutoff_hz : float
        [Hz], as :func:`lowpass_zero_phase`.
    counts_per_rev : int or None
        Encoder counts per revolution (x4 quadrature included); None for an
        exact (model) angle: low-passed only.
    """
    a = _finite_1d('angle_rad', angle_rad)
    n = np.arange(a.size, dtype=float)
    slope, intercept = _line_fit(n, a)
    trend = slope * n + intercept
    half_count = 0.0 if counts_per_rev is None else np.pi / _positive('counts_per_rev', counts_per_rev)
    return trend + lowpass_zero_phase(a - trend, sample_rate_hz, cutoff_hz) + half_count


def shaft_frequency_hz(time_s, angle_rad):
    """Mean rotation frequency of a shaft: least-squares slope of its angle / 2 pi [Hz]."""
    t = _finite_1d('time_s', time_s)
    a = _finite_1d('angle_rad', angle_rad)
    _same_length('time_s, angle_rad', (t, a))
    if t.size < 2 or t[-1] <= t[0]:
        raise ParameterError('time_s', '%d samples' % t.size, 'at least 2 samples with increasing time')
    return float(_line_fit(t - t[0], a)[0] / TWO_PI)


def _line_fit(x, y):
    """Least-squares ``(slope, intercept)`` of ``y`` on ``x`` (closed form).

    Plain sums, not ``np.dot``: BLAS threads spinning on a loaded 2-core
    machine made the dot product 40x slower.
    """
    xm, ym = x.mean(), y.mean()
    dx = x - xm
    slope = float(np.sum(dx * (y - ym)) / np.sum(dx * dx))
    return slope, ym - slope * xm


def amplitude_spectrum(x, sample_rate_hz, window='hann'):
    """Single-sided amplitude spectrum (peak amplitude of each sinusoid).

    Parameters
    ----------
    x : array_like
        Samples (the mean is kept at 0 Hz).
    sample_rate_hz : float
        [Hz].
    window : str or tuple
        ``scipy.signal.get_window`` name; the coherent gain is divided out,
        so a sinusoid of amplitude A on a bin reads A.

    Returns
    -------
    frequency_hz, amplitude : ndarray
    """
    a = _finite_1d('x', x)
    fs = _positive('sample_rate_hz', sample_rate_hz)
    if a.size < 2:
        raise ParameterError('x', '%d samples' % a.size, 'at least 2 samples')
    w = _get_window(window, a.size)
    spec = np.abs(np.fft.rfft(a * w)) * (2.0 / w.sum())
    spec[0] *= 0.5
    if a.size % 2 == 0:
        spec[-1] *= 0.5
    return np.fft.rfftfreq(a.size, 1.0 / fs), spec


@lru_cache(maxsize=64)
def _butter_sos(order, cutoff_hz, sample_rate_hz):
    return signal.butter(order, cutoff_hz, fs=sample_rate_hz, output='sos')


@lru_cache(maxsize=16)
def _get_window(window, n):
    return signal.get_window(window, n)


def order_axis(frequency_hz, shaft_frequency_hz):
    """Frequency axis [Hz] -> order axis [-] of a shaft (or of the mesh, with ``fm``)."""
    return np.asarray(frequency_hz, dtype=float) / _positive('shaft_frequency_hz', shaft_frequency_hz)


def resample_to_angle(angle_rad, x, samples_per_rev):
    """Resample ``x`` uniformly in shaft angle (linear interpolation).

    Parameters
    ----------
    angle_rad : array_like
        Smooth, strictly increasing shaft angle [rad] of every sample.
    x : array_like
        Signal, already low-passed below the grid's Nyquist order.
    samples_per_rev : int
        Grid points per revolution.

    Returns
    -------
    angle_grid_rad, x_grid : ndarray
        Grid points ``k * 2 pi / samples_per_rev`` inside the angle span.
    """
    a = _finite_1d('angle_rad', angle_rad)
    v = _finite_1d('x', x)
    _same_length('angle_rad, x', (a, v))
    back = np.flatnonzero(np.diff(a) <= 0)
    if back.size:
        raise ParameterError('angle_rad', 'not increasing at sample %d' % back[0],
                             'a shaft turning forward; smooth quantized encoder angles first '
                             '(smooth_encoder_angle) and analyse only running segments')
    step = TWO_PI / int(samples_per_rev)
    k = np.arange(int(np.ceil(a[0] / step)), int(np.floor(a[-1] / step)) + 1)
    grid = k * step
    return grid, np.interp(grid, a, v)


@dataclass(frozen=True)
class Tsa:
    """Time-synchronous average over whole revolutions of one shaft.

    Attributes
    ----------
    angle_rad : ndarray
        Grid ``0 .. 2 pi`` (exclusive): angle of the shaft mod 2 pi.
    mean : ndarray
        The average revolution [unit of the signal].
    n_revolutions : int
        Revolutions averaged.
    asynchronous_rms : float
        RMS of the signal minus its TSA (noise and non-synchronous content).
    """

    angle_rad: np.ndarray
    mean: np.ndarray
    n_revolutions: int
    asynchronous_rms: float

    @property
    def samples_per_rev(self):
        return self.mean.size


def time_synchronous_average(angle_rad, x, samples_per_rev):
    """TSA of ``x`` over the whole revolutions its shaft angle spans.

    Revolutions start at multiples of 2 pi, so grid index ``i`` is the shaft
    angle ``i * 2 pi / samples_per_rev`` mod 2 pi.

    Parameters
    ----------
    angle_rad, x, samples_per_rev
        As :func:`resample_to_angle`.

    Returns
    -------
    Tsa
    """
    n = int(samples_per_rev)
    grid, xg = resample_to_angle(angle_rad, x, n)
    first = (-int(np.round(grid[0] / (TWO_PI / n)))) % n
    n_rev = (grid.size - first) // n
    if n_rev < 1:
        raise ParameterError('angle_rad', 'span %.4g rev' % ((grid[-1] - grid[0]) / TWO_PI),
                             'at least one whole revolution of the shaft; record longer')
    revs = xg[first:first + n_rev * n].reshape(n_rev, n)
    mean = revs.mean(axis=0)
    return Tsa(np.arange(n) * (TWO_PI / n), mean, n_rev, float(np.sqrt(np.mean((revs - mean) ** 2))))


def order_spectrum(tsa_mean):
    """Complex order amplitudes of one average revolution.

    Returns
    -------
    orders : ndarray of int
        Shaft orders 0 .. samples_per_rev/2.
    complex_amplitude : ndarray
        ``c[k]`` with ``x(phi) = sum Re(c[k] exp(i k phi))``; ``|c[k]|`` is the
        peak amplitude of order k (``c[0]`` the mean).
    """
    x = _finite_1d('tsa_mean', tsa_mean)
    c = np.fft.rfft(x) * (2.0 / x.size)
    c[0] *= 0.5
    if x.size % 2 == 0:
        c[-1] *= 0.5
    return np.arange(c.size), c


@dataclass(frozen=True)
class ShaftTsa:
    """Per-shaft TSAs of one band-limited signal, with what was left over.

    Attributes
    ----------
    pinion, wheel : Tsa
        TSA over whole pinion / wheel revolutions.
    cutoff_hz : float
        Band edge the signal and angles were low-passed at.
    pinion_frequency_hz, wheel_frequency_hz : float
        Mean shaft speeds.
    band_rms, band_mean : float
        RMS about the mean, and mean, of the band-limited signal.
    synchronous_max : float
        Maximum over the record of the synchronous part of the signal (pinion
        TSA at theta1 plus the wheel TSA's non-mesh orders at theta2): a
        maximum free of quantization and noise.
    asynchronous_rms : float
        RMS of the band-limited signal minus its synchronous part (noise,
        quantization, non-synchronous content).
    """

    pinion: Tsa
    wheel: Tsa
    cutoff_hz: float
    pinion_frequency_hz: float
    wheel_frequency_hz: float
    band_rms: float
    band_mean: float
    synchronous_max: float
    asynchronous_rms: float

    @property
    def synchronous_noise_rms(self):
        """Expected noise RMS of the synchronous part: asynchronous RMS x sqrt(1/n_p + 1/n_w)."""
        return float(self.asynchronous_rms * np.sqrt(1.0 / self.pinion.n_revolutions
                                                     + 1.0 / self.wheel.n_revolutions))

    @property
    def pinion_orders(self):
        return order_spectrum(self.pinion.mean)[1]

    @property
    def wheel_orders(self):
        return order_spectrum(self.wheel.mean)[1]


def _band_edge_hz(max_mesh_harmonic, mesh_frequency_hz, sample_rate_hz):
    """Half a mesh order above harmonic ``max_mesh_harmonic`` (3 significant digits, so that
    the filter designs of a steady run are reused), at most 0.4 x the sample rate."""
    return min(float('%.3g' % ((max_mesh_harmonic + 0.5) * mesh_frequency_hz)), 0.4 * sample_rate_hz)


def without_mesh_orders(tsa_mean, z):
    """An average revolution without its mean and its mesh orders ``k z`` (zero-phase)."""
    c = np.fft.rfft(_finite_1d('tsa_mean', tsa_mean))
    c[::int(z)] = 0.0
    return np.fft.irfft(c, n=len(tsa_mean))


def _along(tsa, angle_rad):
    """Values of an average revolution at the shaft angles ``angle_rad`` (periodic linear interpolation)."""
    n = tsa.mean.size
    x = angle_rad * (n / TWO_PI)
    i = np.floor(x)
    frac = x - i
    i = i.astype(np.int64) % n
    return tsa.mean[i] * (1.0 - frac) + tsa.mean[(i + 1) % n] * frac


def shaft_tsa(time_s, pinion_angle_rad, wheel_angle_rad, x, sample_rate_hz, z1, z2,
              max_mesh_harmonic=4, samples_per_tooth=64, counts_per_rev=ENCODER_COUNTS_PER_REV):
    """Band-limit ``x`` and average it per shaft (pinion TSA and wheel TSA).

    The band ends half a mesh order above mesh harmonic ``max_mesh_harmonic``
    (far below the count order 14400), applied zero-phase to ``x`` and to
    both encoder angles; filter edges (5 cut-off periods) are dropped.

    Parameters
    ----------
    time_s : array_like
        Exact sample times [s].
    pinion_angle_rad, wheel_angle_rad : array_like
        Encoder angles [rad] (quantized).
    x : array_like
        Signal to average (e.g. DTE [m] or acceleration [m/s^2]).
    sample_rate_hz : float
        [Hz].
    z1, z2 : int
        Tooth numbers.
    max_mesh_harmonic : int
        Highest mesh harmonic kept.
    samples_per_tooth : int
        Angle grid points per tooth (per shaft).
    counts_per_rev : int or None
        Encoder counts per revolution (None: exact angles, e.g. of a model).

    Returns
    -------
    ShaftTsa
    """
    return shaft_tsas(time_s, pinion_angle_rad, wheel_angle_rad, [x], sample_rate_hz, z1, z2,
                      max_mesh_harmonic, samples_per_tooth, counts_per_rev)[0]


def shaft_tsas(time_s, pinion_angle_rad, wheel_angle_rad, signals, sample_rate_hz, z1, z2,
               max_mesh_harmonic=4, samples_per_tooth=64, counts_per_rev=ENCODER_COUNTS_PER_REV):
    """:func:`shaft_tsa` of several signals sharing one smoothing of the encoder angles.

    With ``counts_per_rev`` None the angles are exact (a model's): used as
    they are, without smoothing; each ShaftTsa's ``synchronous_max`` is then
    the band-limited signal's maximum and its ``asynchronous_rms`` 0 (a model
    has no noise).

    Returns
    -------
    list of ShaftTsa
        One per signal, in order.
    """
    t = _finite_1d('time_s', time_s)
    fs = _positive('sample_rate_hz', sample_rate_hz)
    f1 = shaft_frequency_hz(t, pinion_angle_rad)
    if f1 <= 0:
        raise ParameterError('pinion_angle_rad', 'mean speed %.4g Hz' % f1,
                             'a pinion turning forward (positive speed)')
    cutoff = _band_edge_hz(max_mesh_harmonic, z1 * f1, fs)
    trim = int(np.ceil(5.0 * fs / cutoff))
    if t.size <= 2 * trim + 2:
        raise ParameterError('time_s', '%d samples' % t.size, 'more than %d samples' % (2 * trim + 2))
    keep = slice(trim, t.size - trim)
    exact = counts_per_rev is None
    if exact:
        th1 = _finite_1d('pinion_angle_rad', pinion_angle_rad)[keep]
        th2 = _finite_1d('wheel_angle_rad', wheel_angle_rad)[keep]
        return _exact_shaft_tsas(t[keep], th1, th2, signals, fs, cutoff, f1, keep, z1 * samples_per_tooth,
                                 z2 * samples_per_tooth)
    else:
        th1 = smooth_encoder_angle(pinion_angle_rad, fs, cutoff, counts_per_rev)[keep]
        th2 = smooth_encoder_angle(wheel_angle_rad, fs, cutoff, counts_per_rev)[keep]
    f2 = shaft_frequency_hz(t[keep], th2)
    out = []
    for x in signals:
        xf = lowpass_zero_phase(x, fs, cutoff)[keep]
        pin = time_synchronous_average(th1, xf, z1 * samples_per_tooth)
        whl = time_synchronous_average(th2, xf, z2 * samples_per_tooth)
        if exact:
            out.append(ShaftTsa(pin, whl, cutoff, f1, f2, float(np.std(xf)), float(np.mean(xf)), float(xf.max()), 0.0))
            continue
        wheel_extra = Tsa(whl.angle_rad, without_mesh_orders(whl.mean, z2), whl.n_revolutions, 0.0)
        sync = _along(pin, th1) + _along(wheel_extra, th2)
        out.append(ShaftTsa(pin, whl, cutoff, f1, f2, float(np.std(xf)), float(np.mean(xf)),
                            float(sync.max()), float(np.sqrt(np.mean((xf - sync) ** 2)))))
    return out


def _exact_shaft_tsas(t, th1, th2, signals, fs, cutoff, f1, keep, n1, n2):
    """shaft_tsas on a model's exact angles: the signals band-limited together and each shaft's angle grid
    (the interpolation of :func:`resample_to_angle`) found once for all of them."""
    x = np.vstack([np.asarray(v, dtype=float) for v in signals])
    if not np.all(np.isfinite(x)):
        raise ParameterError('signals', 'a non-finite sample', 'finite samples only')
    sos = _butter_sos(4, cutoff, fs)
    xf = signal.sosfiltfilt(sos, x, axis=-1)[:, keep]
    f2 = shaft_frequency_hz(t, th2)
    tsas = [_AngleGrid(th, n).tsas(xf) for th, n in ((th1, n1), (th2, n2))]
    std, mean, top = np.std(xf, axis=1), np.mean(xf, axis=1), np.max(xf, axis=1)
    return [ShaftTsa(tsas[0][i], tsas[1][i], cutoff, f1, f2, float(std[i]), float(mean[i]), float(top[i]), 0.0)
            for i in range(x.shape[0])]


class _AngleGrid:
    """The uniform angle grid of a shaft's whole revolutions and the linear interpolation onto it
    (:func:`resample_to_angle` and :func:`time_synchronous_average`, for many signals at once)."""

    def __init__(self, angle_rad, samples_per_rev):
        a = np.asarray(angle_rad, dtype=float)
        if np.any(np.diff(a) <= 0):
            raise ParameterError('angle_rad', 'not increasing', 'a shaft turning forward')
        n = int(samples_per_rev)
        step = TWO_PI / n
        k = np.arange(int(np.ceil(a[0] / step)), int(np.floor(a[-1] / step)) + 1)
        grid = k * step
        first = (-int(np.round(grid[0] / step))) % n
        self.n, self.n_rev = n, (grid.size - first) // n
        if self.n_rev < 1:
            raise ParameterError('angle_rad', 'span %.4g rev' % ((grid[-1] - grid[0]) / TWO_PI),
                                 'at least one whole revolution of the shaft; record longer')
        grid = grid[first:first + self.n_rev * n]
        self.index = np.clip(np.searchsorted(a, grid, side='right') - 1, 0, a.size - 2)
        self.weight = (grid - a[self.index]) / (a[self.index + 1] - a[self.index])

    def tsas(self, x):
        """Tsa of each row of ``x`` (signals x samples)."""
        xg = x[:, self.index] * (1.0 - self.weight) + x[:, self.index + 1] * self.weight
        revs = xg.reshape(x.shape[0], self.n_rev, self.n)
        mean = revs.mean(axis=1)
        rms = np.sqrt(np.mean((revs - mean[:, None, :]) ** 2, axis=(1, 2)))
        angle = np.arange(self.n) * (TWO_PI / self.n)
        return [Tsa(angle, mean[i], self.n_rev, float(rms[i])) for i in range(x.shape[0])]


@dataclass(frozen=True)
class OrderComponent:
    """One named order component (mesh harmonic, shaft order or sideband).

    ``shaft`` is the TSA it was read from ('pinion' or 'wheel'), ``order`` the
    shaft order there, ``complex_amplitude`` its complex peak amplitude.
    """

    label: str
    kind: str
    shaft: str
    order: int
    mesh_harmonic: int
    sideband: int
    complex_amplitude: complex


def _label(k, m, shaft_letter):
    if m == 0:
        return '%dfm' % k if k > 1 else 'fm'
    if k == 0:
        return '%df%s' % (m, shaft_letter)
    return '%s%+d f%s' % ('%dfm' % k if k > 1 else 'fm', m, shaft_letter)


def order_components(pinion_spectrum, wheel_spectrum, z1, z2, max_mesh_harmonic=4, max_sideband=3):
    """Mesh harmonics ``k fm``, shaft orders ``n f`` and sidebands ``k fm +- n f``.

    Mesh harmonics are read from the pinion TSA (pinion order ``k z1``), the
    pinion's shaft orders and sidebands from the pinion TSA, the wheel's from
    the wheel TSA (wheel order ``k z2 +- n``).

    Parameters
    ----------
    pinion_spectrum, wheel_spectrum : ndarray
        Complex order amplitudes (:func:`order_spectrum`) of the two TSAs.
    z1, z2 : int
        Tooth numbers.
    max_mesh_harmonic, max_sideband : int
        Highest k and n listed.

    Returns
    -------
    list of OrderComponent
    """
    out = []
    for k in range(1, max_mesh_harmonic + 1):
        out.append(OrderComponent(_label(k, 0, 'p'), 'mesh', 'pinion', k * z1, k, 0,
                                  complex(pinion_spectrum[k * z1])))
    for shaft, z, spec, letter in (('pinion', z1, pinion_spectrum, 'p'), ('wheel', z2, wheel_spectrum, 'w')):
        for n in range(1, max_sideband + 1):
            out.append(OrderComponent(_label(0, n, letter), shaft + '_order', shaft, n, 0, n,
                                      complex(spec[n])))
        for k in range(1, max_mesh_harmonic + 1):
            for n in range(1, max_sideband + 1):
                for m in (-n, n):
                    out.append(OrderComponent(_label(k, m, letter), shaft + '_sideband', shaft,
                                              k * z + m, k, m, complex(spec[k * z + m])))
    return out


@dataclass(frozen=True)
class OrderSplit:
    """Energy of a synchronous signal (mean removed) split by order.

    Attributes
    ----------
    energy_total : float
        Mean square of the synchronous signal [unit^2]: pinion TSA energy plus
        the wheel TSA's energy outside the mesh orders (the mesh-periodic part
        is in both TSAs and counted once).
    fractions : dict
        Fraction of ``energy_total`` per kind: 'mesh', 'pinion_order',
        'pinion_sideband', 'wheel_order', 'wheel_sideband'.
    families : list of (str, float)
        Fraction per order family, largest first: 'mesh harmonics', and
        'pinion order n' / 'wheel order n' (the shaft order n together with its
        sidebands ``k fm +- n f`` around every mesh harmonic).
    mesh_harmonics : dict
        Fraction per mesh harmonic label ('fm', '2fm', ...).
    sideband_share : dict
        Per shaft-order family, the part of its energy in the sidebands
        ``k fm +- n f`` (the rest is at the shaft order itself).
    """

    energy_total: float
    fractions: dict
    families: list
    mesh_harmonics: dict
    sideband_share: dict


def split_energy_by_order(pinion_tsa_mean, wheel_tsa_mean, z1, z2):
    """Split a synchronous signal's energy into mesh, shaft-order and sideband parts.

    Parameters
    ----------
    pinion_tsa_mean, wheel_tsa_mean : array_like
        Average revolutions of the two shafts (e.g. TSA residuals).
    z1, z2 : int
        Tooth numbers.

    Returns
    -------
    OrderSplit
    """
    fractions = dict.fromkeys(('mesh', 'pinion_order', 'pinion_sideband', 'wheel_order',
                               'wheel_sideband'), 0.0)
    families, mesh, share = {}, {}, {}
    for shaft, z, tsa in (('pinion', z1, pinion_tsa_mean), ('wheel', z2, wheel_tsa_mean)):
        orders, c = order_spectrum(tsa)
        n, e = orders[1:], 0.5 * np.abs(c[1:]) ** 2
        k = np.floor(n / z + 0.5).astype(int)
        m = n - k * z
        on_mesh = m == 0
        if shaft == 'pinion':     # the mesh-periodic part is in both TSAs: count it once
            fractions['mesh'] = float(e[on_mesh].sum())
            families['mesh harmonics'] = fractions['mesh']
            mesh = {_label(int(kk), 0, 'p'): float(ee) for kk, ee in zip(k[on_mesh], e[on_mesh])}
        fractions[shaft + '_order'] = float(e[~on_mesh & (k == 0)].sum())
        fractions[shaft + '_sideband'] = float(e[~on_mesh & (k > 0)].sum())
        per_order = np.bincount(np.abs(m[~on_mesh]), weights=e[~on_mesh])
        sidebands = np.bincount(np.abs(m[~on_mesh & (k > 0)]), weights=e[~on_mesh & (k > 0)],
                                minlength=per_order.size)
        for mm in np.flatnonzero(per_order):
            families['%s order %d' % (shaft, mm)] = float(per_order[mm])
            share['%s order %d' % (shaft, mm)] = float(sidebands[mm] / per_order[mm])
    total = sum(fractions.values())
    scale = 1.0 / total if total > 0 else 0.0
    return OrderSplit(total, {k: v * scale for k, v in fractions.items()},
                      sorted(((k, v * scale) for k, v in families.items()), key=lambda kv: -kv[1]),
                      {k: v * scale for k, v in mesh.items()}, share)


def split_by_tooth(tsa_mean, z, remove_tooth_average=True):
    """RMS of an average revolution per tooth window.

    Window ``j`` spans shaft angles ``[j, j+1) * 2 pi / z``: tooth ``j`` of that
    shaft enters contact at its start (contract convention).

    Parameters
    ----------
    tsa_mean : array_like
        Average revolution, length a multiple of ``z``.
    z : int
        Tooth number of the shaft.
    remove_tooth_average : bool
        Subtract the average tooth first, so the result is each tooth's
        deviation from the others (a single defective tooth stands out).
    """
    x = _finite_1d('tsa_mean', tsa_mean)
    if x.size % int(z):
        raise ParameterError('tsa_mean', '%d samples' % x.size, 'a multiple of z=%d samples' % z)
    teeth = x.reshape(int(z), -1) - x.mean()
    if remove_tooth_average:
        teeth = teeth - teeth.mean(axis=0)
    return np.sqrt(np.mean(teeth ** 2, axis=1))


def split_by_sector(tsa_mean, n_sectors=8):
    """RMS (mean removed) of an average revolution in ``n_sectors`` equal angle sectors."""
    x = _finite_1d('tsa_mean', tsa_mean)
    edges = np.linspace(0, x.size, int(n_sectors) + 1).astype(int)
    d = x - x.mean()
    return np.array([np.sqrt(np.mean(d[a:b] ** 2)) for a, b in zip(edges[:-1], edges[1:])])


def describe_order_split(split, what='residual', min_fraction=0.15):
    """Words for an :class:`OrderSplit`, e.g.

    "the residual's energy is 68 % at pinion order 1 and its sidebands around fm, 20 % at the
    mesh harmonics (mostly fm), 12 % elsewhere" ("at pinion order 1" alone when less than
    10 % of that family is in sidebands, "at the sidebands fm +- 1 fp" when more than 90 %).
    Families below ``min_fraction`` are not named; a shaft's energy spread thinly over many
    of its orders (a local feature of one revolution, e.g. one tooth) is named as such.
    """
    if split.energy_total <= 0:
        return "the %s has no synchronous energy" % what
    parts, covered, listed = [], 0.0, {}
    for name, frac in split.families[:2]:
        if frac < min_fraction:
            break
        if name == 'mesh harmonics':
            top = max(split.mesh_harmonics.items(), key=lambda kv: kv[1])[0]
            parts.append('%.0f %% at the mesh harmonics (mostly %s)' % (100 * frac, top))
        else:
            shaft, _, n = name.split()
            sb = split.sideband_share[name]
            where = (name if sb < 0.1 else 'the sidebands fm +- %s f%s' % (n, shaft[0]) if sb > 0.9
                     else '%s and its sidebands around fm' % name)
            parts.append('%.0f %% at %s' % (100 * frac, where))
            listed[shaft] = listed.get(shaft, 0.0) + frac
        covered += frac
    f = split.fractions
    for shaft in ('pinion', 'wheel'):
        spread = f[shaft + '_order'] + f[shaft + '_sideband'] - listed.get(shaft, 0.0)
        if spread >= min_fraction:
            parts.append('%.0f %% spread over %s %s orders and their sidebands (a local feature of one '
                         '%s revolution)' % (100 * spread, 'other' if shaft in listed else 'many', shaft, shaft))
            covered += spread
    if not parts:
        return "the %s's energy is spread over many orders, none above %.0f %%" % (what, 100 * min_fraction)
    return "the %s's energy is %s, %.0f %% elsewhere" % (what, ', '.join(parts), 100 * max(1.0 - covered, 0.0))


def dominant_mesh_harmonic(frequency_hz, amplitude, mesh_frequency_hz, n_harmonics=10):
    """Mesh harmonic k (of ``k fm``) with the largest spectral peak.

    The peak of each harmonic is the largest amplitude within +-2 % of ``k fm``.

    Returns
    -------
    k : int
    amplitude : float
    """
    f = np.asarray(frequency_hz, dtype=float)
    a = np.asarray(amplitude, dtype=float)
    fm = _positive('mesh_frequency_hz', mesh_frequency_hz)
    best = (0, -1.0)
    for k in range(1, int(n_harmonics) + 1):
        sel = np.abs(f - k * fm) <= 0.02 * k * fm + (f[1] - f[0])
        if sel.any() and a[sel].max() > best[1]:
            best = (k, float(a[sel].max()))
    if best[0] == 0:
        raise ParameterError('mesh_frequency_hz', fm, 'mesh harmonics inside the spectrum')
    return best


def mesh_frequency_estimate(frequency_hz, amplitude, expected_hz, search_fraction=0.1):
    """Peak frequency near ``expected_hz``, refined by a parabola through log amplitudes [Hz]."""
    f = np.asarray(frequency_hz, dtype=float)
    a = np.asarray(amplitude, dtype=float)
    fe = _positive('expected_hz', expected_hz)
    idx = np.flatnonzero(np.abs(f - fe) <= search_fraction * fe)
    if idx.size < 3:
        raise ParameterError('expected_hz', fe, 'a frequency with at least 3 spectrum bins around it')
    i = idx[np.argmax(a[idx])]
    if i == 0 or i == f.size - 1:
        return float(f[i])
    y0, y1, y2 = np.log(a[i - 1:i + 2] + 1e-300)
    den = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(f[i] + shift * (f[1] - f[0]))


@dataclass(frozen=True)
class MeasurementFloor:
    """What quantization and sensor noise leave in the DTE figures [m].

    Attributes
    ----------
    sample_rms_m : float
        RMS of the raw per-sample DTE error: both encoders' quantization
        ``count_loa / sqrt(12)`` and ``noise_rms_m`` in quadrature.
    band_rms_m : float
        What remains of it in the analysis band (white: times sqrt(band / Nyquist)).
    pinion_tsa_rms_m, wheel_tsa_rms_m : float
        Expected RMS noise of each per-shaft TSA (band_rms / sqrt(revolutions)).
    synchronous_rms_m : float
        Expected RMS noise of a synchronous DTE (pinion TSA + wheel TSA).
    residual_rms_m : float
        Expected RMS of a model-minus-measurement synchronous residual when both
        went through the same encoder model (sqrt(2) x synchronous_rms_m).
    """

    sample_rms_m: float
    band_rms_m: float
    pinion_tsa_rms_m: float
    wheel_tsa_rms_m: float
    synchronous_rms_m: float
    residual_rms_m: float


def measurement_floor(rb1_m, rb2_m, sample_rate_hz, cutoff_hz, n_pinion_revolutions,
                      n_wheel_revolutions, counts_per_rev=ENCODER_COUNTS_PER_REV, noise_rms_m=0.0):
    """Measurement floor of the encoder DTE after band-limiting and TSA.

    Quantization error of a running encoder is uniform over one count, so
    it has RMS ``count/sqrt(12)`` per encoder. Treated as white noise it keeps
    the fraction ``cutoff/(fs/2)`` of its power in the band and averages down
    as ``1/sqrt(revolutions)`` in a TSA. This is an upper estimate: at a
    steady speed the quantization error is nearly periodic in time and its
    tones mostly fall outside the band (measured: 4x lower in band at
    600 rpm); :attr:`ShaftTsa.synchronous_noise_rms` is the empirical
    counterpart from the data.

    Parameters
    ----------
    rb1_m, rb2_m : float
        Base radii [m].
    sample_rate_hz, cutoff_hz : float
        DAQ rate and analysis band edge [Hz].
    n_pinion_revolutions, n_wheel_revolutions : int
        Revolutions in the two TSAs.
    counts_per_rev : int
        Encoder counts per revolution.
    noise_rms_m : float
        Further white noise on the DTE [m] (e.g. electrical), if known.

    Returns
    -------
    MeasurementFloor
    """
    q1 = encoder_count_loa_m(rb1_m, counts_per_rev)
    q2 = encoder_count_loa_m(rb2_m, counts_per_rev)
    sample = float(np.sqrt((q1 ** 2 + q2 ** 2) / 12.0 + noise_rms_m ** 2))
    nyquist_hz = 0.5 * _positive('sample_rate_hz', sample_rate_hz)
    band = sample * np.sqrt(min(1.0, _positive('cutoff_hz', cutoff_hz) / nyquist_hz))
    p = band / np.sqrt(_positive('n_pinion_revolutions', n_pinion_revolutions))
    w = band / np.sqrt(_positive('n_wheel_revolutions', n_wheel_revolutions))
    sync = float(np.hypot(p, w))
    return MeasurementFloor(sample, float(band), float(p), float(w), sync, float(np.sqrt(2.0) * sync))

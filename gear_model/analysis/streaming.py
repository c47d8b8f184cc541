"""The live analyzer: DTE, spectra and metrics over a sliding window of streamed DAQ blocks.

The stateful part of the analysis (the analyzer node's), kept apart from the
pure functions it calls (:mod:`gear_model.analysis.signals`). No ROS import.
"""
from collections import deque

import numpy as np

from gear_model.analysis.condition_indicators import shaft_indicators, with_na4_reference
from gear_model.analysis.signals import (ENCODER_COUNTS_PER_REV, _band_edge_hz, _positive, amplitude_spectrum,
                                         describe_order_split, dominant_mesh_harmonic, dte_from_angles,
                                         dte_from_encoders, lowpass_zero_phase, mesh_frequency_estimate,
                                         shaft_frequency_hz, shaft_tsa, shaft_tsas, split_energy_by_order)
from gear_model.physics.parameters import ParameterError

__all__ = ['StreamingAnalyzer', 'MESH_FREQUENCY_TOLERANCE']

#: The accelerometer's peak near z1 f1 is the mesh frequency when it lies within this share of the encoders'
#: z1 f1 (or two frequency bins, if wider); else it is another line (a resonance, a sideband) and is flagged.
MESH_FREQUENCY_TOLERANCE = 0.01


class _Ring:
    """Last ``capacity`` samples of a contiguous stream of blocks; a time gap restarts it."""

    def __init__(self, capacity, n_channels):
        self.capacity = int(capacity)
        self.blocks = deque()
        self.n_samples = 0
        self.next_t0_ns = None
        self.newest_ns = None
        self.n_channels = n_channels
        self._window = None

    def push(self, t0_ns, period_ns, data):
        self._window = None
        data = np.asarray(data, dtype=float).reshape(-1, self.n_channels)
        if self.next_t0_ns is not None and t0_ns != self.next_t0_ns:
            self.blocks.clear()
            self.n_samples = 0
        self.blocks.append((t0_ns, data))
        self.n_samples += data.shape[0]
        self.next_t0_ns = t0_ns + data.shape[0] * period_ns
        self.newest_ns = self.next_t0_ns - period_ns
        while self.n_samples - self.blocks[0][1].shape[0] >= self.capacity:
            self.n_samples -= self.blocks.popleft()[1].shape[0]

    def window(self):
        """``(t0_ns, data)`` of the buffered samples, oldest first (built once per push)."""
        if not self.blocks:
            return None, np.empty((0, self.n_channels))
        if self._window is None:
            self._window = (self.blocks[0][0], np.concatenate([d for _, d in self.blocks]))
        return self._window


class StreamingAnalyzer:
    """Live DTE, spectra and metrics over the last ``window_s`` of blocks.

    Feed it the measured encoder and accelerometer blocks (and, when a
    predictor runs, its predicted ``dte[m]``) as they arrive; ask for
    :meth:`metrics` at the publish rate. A time gap in a stream restarts that
    stream's window (a window never spans a dropped block).

    Parameters
    ----------
    rb1_m, rb2_m : float
        Base radii [m].
    z1, z2 : int
        Tooth numbers.
    sample_rate_hz : int
        DAQ rate [Hz].
    window_s : float
        Analysis window [s].
    counts_per_rev : int
        Encoder counts per revolution.
    max_mesh_harmonic : int
        DTE band edge (half an order above this mesh harmonic).
    prediction_delay_s : float
        The residual leaves out the newest this-many seconds of the window,
        which the predictor may not have reached yet [s].
    """

    def __init__(self, rb1_m, rb2_m, z1, z2, sample_rate_hz, window_s=1.0,
                 counts_per_rev=ENCODER_COUNTS_PER_REV, max_mesh_harmonic=4, prediction_delay_s=0.05):
        self.rb1_m = _positive('rb1_m', rb1_m)
        self.rb2_m = _positive('rb2_m', rb2_m)
        self.z1, self.z2 = int(z1), int(z2)
        self.fs = _positive('sample_rate_hz', sample_rate_hz)
        self.period_ns = int(round(1e9 / self.fs))
        capacity = int(round(_positive('window_s', window_s) * self.fs))
        self.counts_per_rev = counts_per_rev
        self.max_mesh_harmonic = max_mesh_harmonic
        self._enc = _Ring(capacity, 2)
        self._acc = _Ring(capacity, 1)
        self._pred = _Ring(2 * capacity, 3)     # may run ahead of the measured window
        if not 0.0 <= prediction_delay_s < window_s:
            raise ParameterError('prediction_delay_s', prediction_delay_s, '0 <= delay < window_s=%g s' % window_s)
        self.prediction_delay_samples = int(round(prediction_delay_s * self.fs))
        self._accel_spectrum_cache = (None, None)
        self._residual_variance_sum = {}       # NA4's reference: residual variances summed over the updates
        self._indicator_updates = 0

    @property
    def newest_sample_ns(self):
        """Acquisition time of the newest encoder or accelerometer sample [ns], or None."""
        times = [r.newest_ns for r in (self._enc, self._acc) if r.newest_ns is not None]
        return max(times) if times else None

    def push_encoders(self, t0_ns, pinion_angle_rad, wheel_angle_rad):
        """Add an encoder block (angles [rad]) starting at ``t0_ns``."""
        self._enc.push(int(t0_ns), self.period_ns, np.column_stack([pinion_angle_rad, wheel_angle_rad]))

    def push_accel(self, t0_ns, accel_loa_m_s2):
        """Add an accelerometer block (acceleration along the line of action [m/s^2])."""
        self._acc.push(int(t0_ns), self.period_ns, accel_loa_m_s2)

    def push_prediction(self, t0_ns, dte_m, pinion_angle_rad, wheel_angle_rad):
        """Add a predictor block (the model's ``dte[m]`` and shaft angles [rad]) for residual metrics."""
        self._pred.push(int(t0_ns), self.period_ns, np.column_stack([dte_m, pinion_angle_rad, wheel_angle_rad]))

    def _pinion_frequency(self, th1):
        t = np.arange(th1.size) / self.fs
        return shaft_frequency_hz(t, th1) if th1.size > 2 else 0.0

    def _band(self, f1):
        return _band_edge_hz(self.max_mesh_harmonic, self.z1 * f1, self.fs)

    def _filtered_dte(self):
        t0, enc = self._enc.window()
        if enc.shape[0] < 64:
            return t0, None, 0.0
        dte = dte_from_encoders(enc[:, 0], enc[:, 1], self.rb1_m, self.rb2_m, self.counts_per_rev)
        f1 = self._pinion_frequency(enc[:, 0])
        if f1 <= 0 or self._band(f1) * enc.shape[0] / self.fs < 4:
            return t0, dte, f1   # standing still or window too short to band-limit
        return t0, lowpass_zero_phase(dte, self.fs, self._band(f1)), f1

    def metrics(self):
        """Current metrics; keys name their units (NaN where not yet computable)."""
        m = dict.fromkeys(('dte_mean_m', 'dte_rms_m', 'max_dte_m', 'dte_p2p_m', 'accel_rms_m_s2',
                           'pinion_frequency_hz', 'mesh_frequency_hz', 'mesh_frequency_from_encoder_hz',
                           'dominant_mesh_harmonic', 'residual_rms_m', 'residual_mean_m',
                           'window_s', 'mesh_frequency_mismatch_pct', 'mesh_frequency_tolerance_pct',
                           'speed_change_pct'), float('nan'))
        m['residual_summary'] = ''
        t0, dte, f1 = self._filtered_dte()
        if dte is not None:
            _, enc = self._enc.window()
            half = enc.shape[0] // 2
            first = self._pinion_frequency(enc[:half, 0]) if half > 2 else 0.0
            if f1 > 0 and first > 0:     # the speed's change over the window: a peak is judged when it is steady
                m['speed_change_pct'] = 100.0 * (self._pinion_frequency(enc[half:, 0]) / first - 1.0)
            m.update(dte_mean_m=float(dte.mean()), dte_rms_m=float(dte.std()), max_dte_m=float(dte.max()),
                     dte_p2p_m=float(np.ptp(dte)), pinion_frequency_hz=f1,
                     mesh_frequency_from_encoder_hz=f1 * self.z1, window_s=dte.size / self.fs)
            self._residual(m, t0)
        _, acc = self._acc.window()
        if acc.shape[0] >= 64:
            a = acc[:, 0]
            m['accel_rms_m_s2'] = float(np.sqrt(np.mean((a - a.mean()) ** 2)))
            if f1 > 0 and self.z1 * f1 * 1.1 < 0.5 * self.fs:
                freq, amp = self._accel_spectrum()
                if freq[1] < 0.05 * self.z1 * f1:
                    m['mesh_frequency_hz'] = mesh_frequency_estimate(freq, amp, self.z1 * f1)
                    m['mesh_frequency_mismatch_pct'] = float(100.0 * (m['mesh_frequency_hz'] / (self.z1 * f1) - 1.0))
                    m['mesh_frequency_tolerance_pct'] = 100.0 * max(
                        MESH_FREQUENCY_TOLERANCE, 2.0 * float(freq[1] - freq[0]) / (self.z1 * f1))
                    n_harm = max(1, min(10, int(0.5 * self.fs / (self.z1 * f1)) - 1))
                    m['dominant_mesh_harmonic'] = float(
                        dominant_mesh_harmonic(freq, amp, m['mesh_frequency_hz'], n_harm)[0])
        return m

    def _residual(self, m, t0):
        """Synchronous residual: measured minus predicted DTE, per-shaft TSA each on its own angles.

        Over the measured window without its newest ``prediction_delay_s``
        (the predictor runs behind the bench), once the predictions cover that
        span, so the numbers do not depend on when predicted blocks arrive.
        Each record is averaged against its own shaft angles (the predictor's
        angles need not equal the bench's: the tooth geometry is referenced to
        each one's angle), the split and the RMS as ``gear-bench compare``:
        ``residual_rms_m`` (mean removed), ``residual_mean_m`` (difference of
        the means: it holds the offset between the encoders' zero and the
        model's DTE zero) and ``residual_summary``.
        """
        p0, pred = self._pred.window()
        _, enc = self._enc.window()
        if p0 is None:
            return
        n = enc.shape[0] - self.prediction_delay_samples
        if n < 64 or p0 > t0 or p0 + pred.shape[0] * self.period_ns < t0 + n * self.period_ns:
            m['residual_summary'] = 'waiting for predictions that cover the measured window'
            return
        j = (t0 - p0) // self.period_ns
        # fresh contiguous copies: the same numbers to the last digit whatever the ring layout
        enc, pred = np.array(enc[:n], order='F'), np.array(pred[j:j + n], order='F')
        t = np.arange(n) / self.fs
        try:
            meas = shaft_tsa(t, enc[:, 0], enc[:, 1], dte_from_encoders(
                enc[:, 0], enc[:, 1], self.rb1_m, self.rb2_m, self.counts_per_rev), self.fs, self.z1, self.z2,
                self.max_mesh_harmonic, counts_per_rev=self.counts_per_rev)
            model = shaft_tsa(t, pred[:, 1], pred[:, 2], pred[:, 0], self.fs, self.z1, self.z2,
                              self.max_mesh_harmonic, counts_per_rev=self.counts_per_rev)
        except ParameterError:      # less than a revolution of each shaft in common
            return
        dp, dw = meas.pinion.mean - model.pinion.mean, meas.wheel.mean - model.wheel.mean
        split = split_energy_by_order(dp, dw, self.z1, self.z2)
        m['residual_rms_m'] = float(np.sqrt(split.energy_total))
        m['residual_mean_m'] = float(dp.mean())
        m['residual_summary'] = describe_order_split(split)

    def condition_indicators(self):
        """Gear condition indicators of the window's DTE and acceleration TSAs, per shaft.

        Over the span the encoder and accelerometer windows share (the DTE alone when the
        accelerometer has none); NA4 against the mean residual variance of every update so far,
        this one included (NA4's definition: the runs up to the current one are its reference).

        Returns
        -------
        dict
            ``'<signal>_<shaft>'`` -> :class:`gear_model.analysis.condition_indicators.ConditionIndicators`;
            empty until the window holds a whole revolution of each shaft, turning forward.
        """
        t_enc, enc = self._enc.window()
        t_acc, acc = self._acc.window()
        if enc.shape[0] < 64:
            return {}
        start, stop = t_enc, t_enc + enc.shape[0] * self.period_ns
        with_accel = acc.shape[0] >= 64
        if with_accel:
            start, stop = max(start, t_acc), min(stop, t_acc + acc.shape[0] * self.period_ns)
            with_accel = stop - start >= 64 * self.period_ns
            if not with_accel:
                start, stop = t_enc, t_enc + enc.shape[0] * self.period_ns
        e = enc[(start - t_enc) // self.period_ns:(stop - t_enc) // self.period_ns]
        signals = {'dte': dte_from_encoders(e[:, 0], e[:, 1], self.rb1_m, self.rb2_m, self.counts_per_rev)}
        if with_accel:
            signals['accel'] = acc[(start - t_acc) // self.period_ns:(stop - t_acc) // self.period_ns, 0]
        if self._pinion_frequency(e[:, 0]) <= 0:
            return {}
        t = np.arange(e.shape[0]) / self.fs
        try:
            tsas = shaft_tsas(t, e[:, 0], e[:, 1], list(signals.values()), self.fs, self.z1, self.z2,
                              self.max_mesh_harmonic, counts_per_rev=self.counts_per_rev)
        except ParameterError:      # less than a revolution of a shaft, or not turning forward throughout
            return {}
        current = shaft_indicators(dict(zip(signals, tsas)), self.z1, self.z2)
        self._indicator_updates += 1
        for key, ind in current.items():
            self._residual_variance_sum[key] = self._residual_variance_sum.get(key, 0.0) + ind.residual_variance
        return {key: with_na4_reference(ind, self._residual_variance_sum[key] / self._indicator_updates)
                for key, ind in current.items()}

    def _accel_spectrum(self):
        """Amplitude spectrum of the accelerometer window (computed once per new block)."""
        key = (self._acc.newest_ns, self._acc.n_samples)
        if self._accel_spectrum_cache[0] != key:
            a = self._acc.window()[1][:, 0]
            self._accel_spectrum_cache = (key, amplitude_spectrum(a - a.mean(), self.fs))
        return self._accel_spectrum_cache[1]

    def spectra(self, max_frequency_hz=None):
        """``{'dte': (frequency_hz, amplitude_m), 'accel': (frequency_hz, amplitude_m_s2)}``."""
        out = {}
        _, enc = self._enc.window()
        if enc.shape[0] >= 64:
            dte = dte_from_angles(enc[:, 0], enc[:, 1], self.rb1_m, self.rb2_m)
            out['dte'] = amplitude_spectrum(dte - dte.mean(), self.fs)
        if self._acc.window()[1].shape[0] >= 64:
            out['accel'] = self._accel_spectrum()
        if max_frequency_hz is not None:
            out = {k: (f[f <= max_frequency_hz], a[f <= max_frequency_hz]) for k, (f, a) in out.items()}
        return out

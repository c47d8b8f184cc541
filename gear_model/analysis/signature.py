"""Angle-domain signatures: per-shaft order spectra of the DTE and the mesh acceleration.

The second step of a comparison. A record (measured, or a model replay) is
band-limited to ``DTE_MESH_HARMONICS`` mesh harmonics and time-synchronously
averaged per shaft (:func:`gear_model.analysis.signals.shaft_tsas`); the complex
order amplitudes of the two TSAs are its :class:`Signature`. In it:

* pinion orders ``1 .. (K + 1/2) z1`` (the mesh harmonics ``k z1``, the
  pinion's shaft orders and their sidebands);
* wheel orders ``1 .. (K + 1/2) z2`` without the mesh harmonics ``k z2``
  (already in the pinion TSA): the wheel's shaft orders and sidebands.

The mean (order 0) is left out: it is relative to the encoders' zero.

The measured noise of each order (:func:`noise_floor`) comes from two
disjoint halves of the condition: their TSAs share the synchronous content,
so half the power of their difference, smoothed over bands of orders, is the
noise of a half's TSA; it falls as 1/revolutions for the whole condition.
The encoders' counting error is estimated apart
(:func:`quantization_floor`, the model is compared unquantized) and the
larger of the two is the floor of each order, to which the model's own
discretisation error is added (:func:`integration_floor`).
"""
import math
from dataclasses import dataclass, replace

import numpy as np

from gear_model.analysis import signals as an

__all__ = ['DTE_MESH_HARMONICS', 'BLOCKS', 'Signature', 'measured_signature', 'model_signature',
           'NoiseFloor', 'noise_floor', 'quantization_floor', 'rigid_body_ripple', 'integration_floor', 'aligned_wheel_revolutions',
           'shifted_tsa_mean']

#: Mesh harmonics kept in the DTE and acceleration bands.
DTE_MESH_HARMONICS = 4
#: (signal, shaft) blocks of a signature: DTE [m], acceleration [m/s^2], input torque [N m].
BLOCKS = (('dte', 'pinion'), ('dte', 'wheel'), ('accel', 'pinion'), ('accel', 'wheel'),
          ('torque', 'pinion'), ('torque', 'wheel'))
#: The signals of a signature and their units.
SIGNAL_UNITS = {'dte': 'm', 'accel': 'm/s^2', 'torque': 'N m'}


@dataclass(frozen=True)
class Signature:
    """Per-shaft TSAs of DTE [m] and acceleration [m/s^2], and the order spectra of those and the input torque [N m].

    Attributes
    ----------
    dte, accel : gear_model.analysis.signals.ShaftTsa
    z1, z2 : int
    orders : dict
        shaft -> int array of the orders kept (module docstring).
    spectra : dict
        (signal, shaft) -> complex amplitudes at ``orders[shaft]``.
    torque : gear_model.analysis.signals.ShaftTsa
        Of the input torque.
    """

    dte: an.ShaftTsa
    accel: an.ShaftTsa
    z1: int
    z2: int
    orders: dict
    spectra: dict
    torque: an.ShaftTsa = None

    def frequencies_hz(self, shaft):
        """Frequency of each order of ``shaft`` at the mean running speed [Hz]."""
        f = self.dte.pinion_frequency_hz if shaft == 'pinion' else self.dte.wheel_frequency_hz
        return self.orders[shaft] * f

    def n_revolutions(self, shaft):
        return int(getattr(self.dte, shaft).n_revolutions)

    @property
    def max_dte_m(self):
        """Maximum of the synchronous DTE relative to the encoders' zero (Table 5 style) [m]."""
        return self.dte.synchronous_max

    @property
    def dte_mean_m(self):
        """Mean of the pinion TSA of the DTE [m] (relative to the encoders' zero)."""
        return float(self.dte.pinion.mean.mean())


def _orders(z, keep_mesh):
    n = np.arange(1, int(math.floor((DTE_MESH_HARMONICS + 0.5) * z)) + 1)
    return n if keep_mesh else n[n % z != 0]


def _signature(dte, accel, torque, z1, z2, accel_forms=None):
    """Signature of the TSAs; ``accel_forms`` {spectra key: ShaftTsa}: a model's acceleration in the
    accelerometer's other forms (:func:`model_signature`)."""
    orders = {'pinion': _orders(z1, True), 'wheel': _orders(z2, False)}
    spectra = {}
    for signal, tsa in (('dte', dte), ('accel', accel), ('torque', torque)) + tuple((accel_forms or {}).items()):
        for shaft in ('pinion', 'wheel'):
            c = an.order_spectrum(getattr(tsa, shaft).mean)[1]
            spectra[signal, shaft] = c[orders[shaft]]
    return Signature(dte, accel, z1, z2, orders, spectra, torque)


def measured_signature(measurement, sl, geometry):
    """:class:`Signature` of the measured encoders, accelerometer and input torque meter in a sample slice."""
    m = measurement
    dte = an.dte_from_encoders(m.pinion_angle_rad[sl], m.wheel_angle_rad[sl], geometry.rb1, geometry.rb2,
                               m.counts_per_rev)
    tsas = an.shaft_tsas(m.time_s[sl], m.pinion_angle_rad[sl], m.wheel_angle_rad[sl],
                         [dte, m.accel_loa_m_s2[sl], m.input_torque_nm[sl]], m.sample_rate_hz, geometry.z1,
                         geometry.z2, max_mesh_harmonic=DTE_MESH_HARMONICS, counts_per_rev=m.counts_per_rev)
    return _signature(tsas[0], tsas[1], tsas[2], geometry.z1, geometry.z2)


def model_signature(replay, geometry, part=slice(None)):
    """:class:`Signature` of a model replay (exact angles; acceleration before the sensor path).

    Its spectra also hold the acceleration in the accelerometer's other forms
    (:meth:`gear_model.bench.chain.MeasurementChain.accel_source`): ``accel_deflection``
    (the mesh deflection's, response ``mesh_deflection``), ``accel_point`` (sampled at the
    instant, sampling ``point``: what the model's own high harmonics fold onto) and
    ``accel_deflection_point``; a form that equals another (no transmission error) is
    not averaged again.
    """
    r = replay
    mean, deflection, point = (r.dte_accel_m_s2[part], r.deflection_accel_m_s2[part],
                               r.dte_accel_point_m_s2[part])
    has_te = not np.array_equal(deflection, mean)
    forms = {'accel_point': point}
    if has_te:
        forms.update(accel_deflection=deflection, accel_deflection_point=deflection + point - mean)
    names = list(forms)
    tsas = an.shaft_tsas(r.time_s[part], r.pinion_angle_rad[part], r.wheel_angle_rad[part],
                         [r.dte_m[part], mean, r.input_torque_nm[part]] + [forms[n] for n in names],
                         r.sample_rate_hz, geometry.z1, geometry.z2, max_mesh_harmonic=DTE_MESH_HARMONICS,
                         counts_per_rev=None)
    accel_forms = dict(zip(names, tsas[3:]))
    if not has_te:
        accel_forms.update(accel_deflection=tsas[1], accel_deflection_point=accel_forms['accel_point'])
    return _signature(tsas[0], tsas[1], tsas[2], geometry.z1, geometry.z2, accel_forms)


def shifted_tsa_mean(tsa_mean, angle_rad):
    """An average revolution seen ``angle_rad`` further on: ``x(phi + angle)`` (Fourier shift)."""
    x = np.asarray(tsa_mean, dtype=float)
    c = np.fft.rfft(x)
    return np.fft.irfft(c * np.exp(1j * np.arange(c.size) * angle_rad), n=x.size)


@dataclass(frozen=True)
class NoiseFloor:
    """Measured noise of a condition's signature: variance of each complex order amplitude.

    Attributes
    ----------
    variance : dict
        (signal, shaft) -> ``E|noise|^2`` per order of ``Signature.orders[shaft]``
        for the whole condition [m^2 or (m/s^2)^2].
    method : str
        ``'half split'`` or ``'asynchronous'`` (condition too short to split).
    """

    variance: dict
    method: str

    def scaled(self, factor):
        """The floor of a record ``1/factor`` as long (variance x factor)."""
        return replace(self, variance={k: v * factor for k, v in self.variance.items()})

    def rms(self, signal):
        """Synchronous RMS of this noise over both shafts' orders [m or m/s^2]."""
        return math.sqrt(0.5 * sum(float(np.sum(self.variance[signal, s])) for s in ('pinion', 'wheel')))


def aligned_wheel_revolutions(minimum, z1, z2, span=4):
    """Wheel revolutions (``minimum`` .. ``minimum + span - 1``) closest to whole pinion revolutions.

    A TSA over a window that is not a whole number of revolutions of the
    *other* shaft keeps part of that shaft's orders (39 % of pinion order 1
    in the wheel TSA of 3 wheel revolutions of the 21/37 pair, 5 % with 4 =
    7.05 pinion revolutions): two halves of a condition are compared on the
    count with the smallest mismatch ``|n z2/z1 - round(n z2/z1)|``.
    """
    counts = range(int(minimum), int(minimum) + span)
    return min(counts, key=lambda n: abs(n * z2 / z1 - round(n * z2 / z1)))


def _band_mean(power, orders, z, keep_mesh):
    """Mean of ``power`` over bands of ~z/2 orders, mesh orders left out of the means."""
    out = np.empty_like(power)
    width = max(2, z // 2)
    edges = np.arange(0, orders[-1] + width, width)
    use = np.ones(orders.size, dtype=bool) if not keep_mesh else (orders % z != 0)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (orders > lo) & (orders <= hi)
        pick = sel & use
        out[sel] = power[pick].mean() if pick.any() else power[sel].mean()
    return out


def _halves(segment, z1, z2):
    """Two disjoint aligned stretches of ``segment`` (Segments), or None if it is too short."""
    wheel_hz = segment.pinion_speed_rpm / 60.0 * z1 / z2
    half_revs = int((segment.stop_s - segment.start_s) * wheel_hz / 2.0 - 1.0)
    if half_revs < 2:
        return None
    n = aligned_wheel_revolutions(2, z1, z2, span=half_revs - 1)
    length_s = (n + 1.0) / wheel_hz
    return [replace(segment, start_s=segment.start_s + k * length_s, stop_s=segment.start_s + (k + 1) * length_s)
            for k in range(2)]


def noise_floor(measurement, segment, geometry, signature):
    """Measured noise of ``signature`` (the whole ``segment``), module docstring.

    Falls back to the asynchronous RMS spread evenly over the in-band orders
    when the segment holds less than two aligned halves of >= 2 wheel
    revolutions.
    """
    z1, z2 = geometry.z1, geometry.z2
    halves = _halves(segment, z1, z2)
    variance = {}
    if halves is not None:
        sigs = [measured_signature(measurement, measurement.segment_slice(h), geometry) for h in halves]
        for signal, shaft in BLOCKS:
            z = z1 if shaft == 'pinion' else z2
            d = sigs[0].spectra[signal, shaft] - sigs[1].spectra[signal, shaft]
            revs = min(h.n_revolutions(shaft) for h in sigs) / signature.n_revolutions(shaft)
            variance[signal, shaft] = _band_mean(0.5 * np.abs(d) ** 2, signature.orders[shaft], z,
                                                 shaft == 'pinion') * revs
        return NoiseFloor(variance, 'half split')
    for signal, shaft in BLOCKS:
        tsa = getattr(getattr(signature, signal), shaft)
        n_band = _orders(z1 if shaft == 'pinion' else z2, True).size
        variance[signal, shaft] = np.full(signature.orders[shaft].size,
                                          2.0 * tsa.asynchronous_rms ** 2 / (tsa.n_revolutions * n_band))
    return NoiseFloor(variance, 'asynchronous')


def _quantized_signature(replay, part, geometry, counts_per_rev, offsets):
    """Signature of a replay seen through encoders whose count edges sit ``offsets`` counts off."""
    c = 2.0 * math.pi / counts_per_rev
    q1 = (np.floor(replay.pinion_angle_rad[part] / c + offsets[0]) - offsets[0]) * c
    q2 = (np.floor(replay.wheel_angle_rad[part] / c + offsets[1]) - offsets[1]) * c
    dte = an.dte_from_encoders(q1, q2, geometry.rb1, geometry.rb2, counts_per_rev)
    tsas = an.shaft_tsas(replay.time_s[part], q1, q2, [dte, replay.dte_accel_m_s2[part], replay.input_torque_nm[part]],
                         replay.sample_rate_hz, geometry.z1, geometry.z2, max_mesh_harmonic=DTE_MESH_HARMONICS,
                         counts_per_rev=counts_per_rev)
    return _signature(tsas[0], tsas[1], tsas[2], geometry.z1, geometry.z2)


def quantization_floor(replay, geometry, counts_per_rev, part=slice(None), draws=8, seed=0,
                       measured_pinion_angle_rad=None):
    """Power of the encoders' counting error in a signature, per order (family mean, worst draw).

    The model is compared without quantization (its angles are exact), the
    measurement with it. The counting error does not all average out: at a
    DAQ rate that is a whole multiple of the shaft frequency (50 kHz and 600
    rpm: 5000 samples per pinion revolution) part of it repeats every
    revolution, and it jitters the angle axis of the TSA, which spreads the
    mesh harmonics into their neighbours. It is estimated on the model's
    motion: the replay's angles are counted by encoders whose edges sit at
    ``draws`` random sub-count offsets (where the real edges sit is unknown);
    the power of the difference from the exact signature is averaged over
    each order family (the error is a modulation of the shaft motion, so it
    gathers in families of sidebands), and the largest of the draws is the
    floor of that family (which family it fills depends on the offset).

    Which counts the samples fall between depends on the shafts' whole
    motion, and the replay's pinion follows the encoder angle smoothed far
    below the shaft orders: it lacks the drive train's rigid-body ripple
    (the speed loop's reaction to a shaft-order torque). Given
    ``measured_pinion_angle_rad`` (the encoder angle over the replay's
    samples), that ripple, the encoder angle minus the replayed one below
    the mesh frequency (:func:`rigid_body_ripple`), is added to both shafts'
    angles (the wheel's through the ratio, so the DTE is unchanged: a
    transmission error the model lacks does not raise the floor) before they
    are counted. Measured on a 12 um pinion runout at 600 rpm, the runout in
    the model: without the ripple the floor of the wheel's family 16 was 8x
    below what the encoders put there.

    Returns
    -------
    dict
        (signal, shaft) -> variance per order of the span ``part`` of the replay.
    """
    if measured_pinion_angle_rad is not None:
        ripple = rigid_body_ripple(replay, measured_pinion_angle_rad, geometry)
        replay = replace(replay, pinion_angle_rad=replay.pinion_angle_rad + ripple,
                         wheel_angle_rad=replay.wheel_angle_rad + ripple * (geometry.z1 / geometry.z2))
    exact = model_signature(replay, geometry, part)
    rng = np.random.default_rng(seed)
    floor = {block: np.zeros(exact.orders[block[1]].size) for block in BLOCKS}
    for _ in range(int(draws)):
        quantized = _quantized_signature(replay, part, geometry, counts_per_rev, rng.uniform(size=2))
        for block in BLOCKS:
            z = geometry.z1 if block[1] == 'pinion' else geometry.z2
            power = _family_mean(np.abs(quantized.spectra[block] - exact.spectra[block]) ** 2,
                                 exact.orders[block[1]], z)
            floor[block] = np.maximum(floor[block], power)
    return floor


def rigid_body_ripple(replay, measured_pinion_angle_rad, geometry):
    """The measured pinion angle minus the replayed one, low-passed at the mean mesh frequency [rad].

    The drive train's rigid-body motion that the replay's smoothed reference
    leaves out (:func:`quantization_floor`); above the mesh frequency the
    difference is mostly the encoder's own counting error.
    """
    pinion_hz = abs(replay.pinion_angle_rad[-1] - replay.pinion_angle_rad[0]) / (
        2.0 * math.pi * max(replay.time_s[-1] - replay.time_s[0], 1e-12))
    mesh_hz = min(max(pinion_hz * geometry.z1, 1.0), 0.4 * replay.sample_rate_hz)
    difference = np.asarray(measured_pinion_angle_rad, dtype=float) - replay.pinion_angle_rad
    return an.lowpass_zero_phase(difference, replay.sample_rate_hz, mesh_hz)


def integration_floor(replay, refined, geometry, part=slice(None)):
    """The model's own discretisation error, per order (family mean): a replay minus the same
    replay with more RK4 steps per sample.

    The fixed-step integrator crosses the kinks of the pair stiffness table
    (engagement, off-line meshing ramps) at a phase of the 50 kHz sample grid
    that repeats every revolution (at 600 rpm it cycles twice per revolution:
    an acceleration of ~1e-4 of the mesh harmonics at pinion order 2 and its
    sidebands). The bench's data have an error like it that the model cannot
    predict (another phase, another simulator), so it is a floor, not a
    prediction.

    Returns
    -------
    dict
        (signal, shaft) -> variance per order.
    """
    a, b = model_signature(replay, geometry, part), model_signature(refined, geometry, part)
    return {block: _family_mean(np.abs(a.spectra[block] - b.spectra[block]) ** 2, a.orders[block[1]],
                                geometry.z1 if block[1] == 'pinion' else geometry.z2) for block in BLOCKS}


def _family_mean(power, orders, z):
    """Mean of ``power`` over each order family (the shaft order m and its sidebands k z +- m)."""
    family = np.abs(orders - np.round(orders / z) * z).astype(int)
    out = np.empty_like(power)
    for f in np.unique(family):
        sel = family == f
        out[sel] = power[sel].mean()
    return out

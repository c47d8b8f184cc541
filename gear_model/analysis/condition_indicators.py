"""Gear condition indicators of a time-synchronous average (TSA), as condition-monitoring toolboxes define them.

The TSA of one shaft (:func:`gear_model.analysis.signals.time_synchronous_average`) is split in
the order domain (order ``k``: ``k`` cycles per revolution of that shaft, ``z`` its teeth):

* **regular signal**: the shaft orders ``1 .. shaft_harmonics`` and the mesh orders ``m z``;
* **residual signal**: the TSA without its mean and without the regular signal;
* **difference signal**: the residual without the first-order sidebands ``m z +- 1`` either.

and the indicators are (the sources are cited in docs/analysis.md, "Condition indicators"):

* FM0: peak-to-peak of the TSA over the sum of its mesh-order amplitudes (2 for a pure mesh tone);
* FM4: normalized kurtosis of the difference signal (3 for Gaussian noise);
* NA4: 4th moment of the residual over the square of the reference runs' residual variance
  (3 for Gaussian noise, the run its own reference);
* M6A, M8A: normalized 6th and 8th moments of the difference signal (15 and 105 for Gaussian noise);
* energy ratio: RMS of the difference signal over the RMS of the mesh orders;
* sideband level factor: the first-order sidebands of the fundamental mesh order over std(TSA);
* sideband index: the mean amplitude of those two sidebands [unit of the signal].

A localized tooth fault (crack, void) shows in FM4, NA4, M6A and M8A (a short event in the
difference/residual signal); a runout or an eccentric load in the sidebands; a wear of
every tooth in FM0 and the energy ratio.

>>> import numpy as np
>>> phi = np.arange(1024) * 2 * np.pi / 1024
>>> round(fm0(np.cos(16 * phi), 16), 6)
2.0
"""
from dataclasses import asdict, dataclass, replace

import numpy as np

from gear_model.physics.parameters import ParameterError

__all__ = ['SHAFT_HARMONICS', 'ConditionIndicators', 'regular_signal', 'mesh_signal', 'residual_signal',
           'difference_signal', 'fm0', 'fm4', 'na4', 'm6a', 'm8a', 'energy_ratio', 'sideband_level_factor',
           'sideband_index', 'condition_indicators', 'INDICATOR_UNITS', 'SIGNAL_SHAFTS', 'SIGNAL_UNITS',
           'shaft_indicators', 'with_na4_reference']

#: Shaft orders counted in the regular signal (1, 2, 3: the shaft's own once- to thrice-per-revolution
#: content; an assumption: toolboxes let the user choose it, and three is their usual choice).
SHAFT_HARMONICS = 3

#: Unit of each indicator; ``'signal'`` means the unit of the averaged signal (m for DTE, m/s^2 for acceleration).
INDICATOR_UNITS = {'fm0': '1', 'fm4': '1', 'na4': '1', 'm6a': '1', 'm8a': '1', 'energy_ratio': '1',
                   'sideband_level_factor': '1', 'sideband_index': 'signal', 'residual_variance': 'signal^2'}


def _tsa(tsa_mean, z):
    x = np.asarray(tsa_mean, dtype=float)
    if x.ndim != 1 or x.size < 8 or not np.all(np.isfinite(x)):
        raise ParameterError('tsa_mean', 'shape %s' % (x.shape,), 'one finite average revolution of >= 8 samples')
    if int(z) < 2 or int(z) * 2 > x.size:
        raise ParameterError('z', z, 'the teeth of this shaft: 2 <= z <= samples per revolution / 2')
    return x, int(z)


def _orders_kept(n, z, shaft_harmonics, mesh, sidebands):
    """Boolean mask over the rfft orders 0 .. n/2 of the orders a part keeps."""
    k = np.arange(n // 2 + 1)
    keep = np.zeros(k.size, dtype=bool)
    if mesh:
        keep |= (k > 0) & (k % z == 0)
    keep |= (k >= 1) & (k <= shaft_harmonics)
    if sidebands:
        keep |= (k > 1) & (((k + 1) % z == 0) | ((k - 1) % z == 0))
    return keep


def _part(x, keep):
    c = np.fft.rfft(x)
    return np.fft.irfft(np.where(keep, c, 0.0), n=x.size)


def regular_signal(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """The shaft orders ``1 .. shaft_harmonics`` and mesh orders ``m z`` of an average revolution (mean removed)."""
    x, z = _tsa(tsa_mean, z)
    return _part(x, _orders_kept(x.size, z, shaft_harmonics, True, False))


def mesh_signal(tsa_mean, z):
    """The mesh orders ``m z`` alone (the regular meshing components of the energy ratio)."""
    x, z = _tsa(tsa_mean, z)
    return _part(x, _orders_kept(x.size, z, 0, True, False))


def residual_signal(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """The average revolution without its mean and its regular signal."""
    x, z = _tsa(tsa_mean, z)
    return x - x.mean() - regular_signal(x, z, shaft_harmonics)


def difference_signal(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """The residual signal without the first-order sidebands ``m z +- 1`` of every mesh order."""
    x, z = _tsa(tsa_mean, z)
    keep = _orders_kept(x.size, z, shaft_harmonics, True, True)
    return x - x.mean() - _part(x, keep)


def _mesh_amplitudes(x, z):
    c = np.abs(np.fft.rfft(x)) * (2.0 / x.size)
    return c[z::z]


def fm0(tsa_mean, z):
    """FM0: peak-to-peak of the average revolution over the sum of its mesh-order peak amplitudes.

    A pure mesh tone gives 2; heavy wear (mesh orders fall) or a tooth fault (the peak-to-peak
    grows) raise it.
    """
    x, z = _tsa(tsa_mean, z)
    mesh = _mesh_amplitudes(x, z).sum()
    return float((x.max() - x.min()) / mesh) if mesh > 0 else float('inf')


def _normalized_moment(d, power, variance=None):
    """``mean(d^p) / variance^(p/2)`` of a signal about its mean; ``variance`` its own unless given."""
    d = d - d.mean()
    v = np.mean(d ** 2) if variance is None else float(variance)
    return float(np.mean(d ** power) / v ** (power / 2)) if v > 0 else float('nan')


def fm4(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """FM4: normalized kurtosis ``N sum d^4 / (sum d^2)^2`` of the difference signal (3 for Gaussian noise)."""
    return _normalized_moment(difference_signal(tsa_mean, z, shaft_harmonics), 4)


def m6a(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """M6A: ``N^2 sum d^6 / (sum d^2)^3`` of the difference signal (15 for Gaussian noise)."""
    return _normalized_moment(difference_signal(tsa_mean, z, shaft_harmonics), 6)


def m8a(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """M8A: ``N^3 sum d^8 / (sum d^2)^4`` of the difference signal (105 for Gaussian noise)."""
    return _normalized_moment(difference_signal(tsa_mean, z, shaft_harmonics), 8)


def na4(tsa_mean, z, reference_variance=None, shaft_harmonics=SHAFT_HARMONICS):
    """NA4: 4th moment of the residual signal over the square of the reference runs' mean residual variance.

    Parameters
    ----------
    tsa_mean : array_like
        The average revolution of the run judged.
    z : int
        Teeth of the shaft.
    reference_variance : float or None
        Mean variance of the residual signal over the reference runs [signal unit^2] (the healthy
        runs recorded so far, as NA4 is defined; ``residual_variance`` of their
        :class:`ConditionIndicators`). None: this run's own, when NA4 is the residual's kurtosis.
    """
    return _normalized_moment(residual_signal(tsa_mean, z, shaft_harmonics), 4, reference_variance)


def energy_ratio(tsa_mean, z, shaft_harmonics=SHAFT_HARMONICS):
    """Energy ratio: RMS of the difference signal over the RMS of the mesh orders."""
    d = difference_signal(tsa_mean, z, shaft_harmonics)
    mesh = np.sqrt(np.mean(mesh_signal(tsa_mean, z) ** 2))
    return float(np.sqrt(np.mean(d ** 2)) / mesh) if mesh > 0 else float('inf')


def _first_sidebands(x, z):
    c = np.abs(np.fft.rfft(x)) * (2.0 / x.size)
    return c[z - 1], c[z + 1]


def sideband_index(tsa_mean, z):
    """Sideband index: mean peak amplitude of orders ``z - 1`` and ``z + 1`` [unit of the signal]."""
    x, z = _tsa(tsa_mean, z)
    return float(np.mean(_first_sidebands(x, z)))


def sideband_level_factor(tsa_mean, z):
    """Sideband level factor: sum of the peak amplitudes of orders ``z -+ 1`` over the TSA's standard deviation."""
    x, z = _tsa(tsa_mean, z)
    sd = np.std(x)
    return float(sum(_first_sidebands(x, z)) / sd) if sd > 0 else float('nan')


@dataclass(frozen=True)
class ConditionIndicators:
    """The indicators of one average revolution (units: :data:`INDICATOR_UNITS`).

    ``na4`` is against ``reference_variance`` when one was given, else this run's own
    residual variance; ``residual_variance`` [signal unit^2] is what a later run's NA4 takes
    as its reference when this run is healthy.
    """

    fm0: float
    fm4: float
    na4: float
    m6a: float
    m8a: float
    energy_ratio: float
    sideband_level_factor: float
    sideband_index: float
    residual_variance: float

    def as_dict(self):
        return asdict(self)


def with_na4_reference(indicators, reference_variance):
    """The same indicators with NA4 taken against ``reference_variance`` [signal unit^2] instead.

    NA4 = mean(r^4) / variance^2, so the residual's own NA4 rescales exactly; the other
    indicators do not depend on a reference.
    """
    if not reference_variance > 0:
        return indicators
    own = indicators.residual_variance
    return replace(indicators, na4=indicators.na4 * (own / reference_variance) ** 2)


def condition_indicators(tsa_mean, z, reference_variance=None, shaft_harmonics=SHAFT_HARMONICS):
    """All indicators of one shaft's average revolution.

    Parameters
    ----------
    tsa_mean : array_like
        One average revolution (e.g. ``Tsa.mean``), uniform in the shaft's angle.
    z : int
        Teeth of that shaft.
    reference_variance : float or None
        For NA4 (:func:`na4`).
    shaft_harmonics : int
        Shaft orders in the regular signal (:data:`SHAFT_HARMONICS`).

    Returns
    -------
    ConditionIndicators
    """
    x, z = _tsa(tsa_mean, z)
    residual = residual_signal(x, z, shaft_harmonics)
    return ConditionIndicators(
        fm0=fm0(x, z), fm4=fm4(x, z, shaft_harmonics),
        na4=_normalized_moment(residual, 4, reference_variance),
        m6a=m6a(x, z, shaft_harmonics), m8a=m8a(x, z, shaft_harmonics),
        energy_ratio=energy_ratio(x, z, shaft_harmonics), sideband_level_factor=sideband_level_factor(x, z),
        sideband_index=sideband_index(x, z), residual_variance=float(np.var(residual)))


#: The (signal, shaft) TSAs the indicators are computed of, and the unit of each signal.
SIGNAL_SHAFTS = (('dte', 'pinion'), ('dte', 'wheel'), ('accel', 'pinion'), ('accel', 'wheel'))
SIGNAL_UNITS = {'dte': 'm', 'accel': 'm/s^2'}


def shaft_indicators(tsas, z1, z2, reference_variance=None):
    """Indicators of each shaft's TSA of each signal.

    Parameters
    ----------
    tsas : dict
        signal -> :class:`gear_model.analysis.signals.ShaftTsa` (``'dte'``, ``'accel'``; either may be absent).
    z1, z2 : int
        Teeth of the pinion and the wheel.
    reference_variance : dict or None
        ``'<signal>_<shaft>'`` -> residual variance of the reference runs, for NA4 (:func:`na4`).

    Returns
    -------
    dict
        ``'<signal>_<shaft>'`` (e.g. ``'dte_pinion'``) -> :class:`ConditionIndicators`.
    """
    out = {}
    for signal, shaft in SIGNAL_SHAFTS:
        if signal not in tsas:
            continue
        key = '%s_%s' % (signal, shaft)
        out[key] = condition_indicators(getattr(tsas[signal], shaft).mean, z1 if shaft == 'pinion' else z2,
                                        (reference_variance or {}).get(key))
    return out

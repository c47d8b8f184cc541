"""Model vs measurement, per operating condition, in words and numbers.

What ``gear-bench compare`` reports. The comparison itself is
:class:`gear_model.analysis.residual.Comparison` (replay locked to the encoders,
angle-domain signatures through the measurement chain, mesh phase and
accelerometer gain profiled); this module turns its :class:`Evaluation`
into figures per condition: the DTE RMS error, the maximum-DTE error in %
(Table 5 style, only when the encoders were zeroed at rest: zeroed under
load, the DTE's mean is not known), the acceleration RMS error, the error at
each mesh harmonic and shaft-order sideband, the residual split by order,
by tooth and by revolution sector, the floor, the torque balance, how well
the replay held the encoder angle, and words.

All DTE figures follow the contract sign ``dte = rb1 theta1 - rb2 theta2``
(Eq. 32 on the line of action) and the conventions of docs/analysis.md.
"""
import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

from gear_model.analysis import signals as an
from gear_model.analysis.calibration import settings_of
from gear_model.analysis.condition_indicators import shaft_indicators
from gear_model.physics.dynamics import static_rolling_state
from gear_model.physics.parameters import ParameterError, default_config_path
from gear_model.analysis.replay import ANGLE_LOCK_LIMIT_RAD, angle_lock_warning
from gear_model.analysis.residual import SATURATION_LIMIT, Comparison
from gear_model.analysis.signature import DTE_MESH_HARMONICS, measured_signature

__all__ = ['ConditionResult', 'CompareResult', 'compare', 'compare_history', 'default_model_path',
           'comparison_for', 'tsa_of_orders', 'rest_dte_m', 'signature_indicators', 'measured_condition_indicators']


def default_model_path():
    """config/models/paper.yaml next to the default gear-pair file."""
    return os.path.join(os.path.dirname(default_config_path()), 'models', 'paper.yaml')


def comparison_for(measurement, model, chain, segments=None):
    """The :class:`Comparison` compare uses: the model's calibration settings, else the defaults."""
    s = settings_of(model)
    if segments is not None:
        measurement = replace(measurement, segments=list(segments))
    return Comparison(measurement, model, chain, s['tolerance'], s['accel_gain_sd'], s['torque_covariance'])


def rest_dte_m(model, first):
    """The model's DTE at rest, flanks touching, unloaded, theta1 = 0: where encoders zeroed at rest
    read 0 (with the stiffness of the measurement's first condition) [m]."""
    spec = model.build_spec(max(first.input_torque_nm, 1e-3), first.pinion_speed_rpm)
    y = static_rolling_state(spec, 0.0, 0.0)
    return float(spec.geometry.rb1 * y[0] - spec.geometry.rb2 * y[1])


def tsa_of_orders(orders, values, n):
    """An average revolution of ``n`` points from complex amplitudes at ``orders`` (mean 0)."""
    c = np.zeros(n // 2 + 1, dtype=complex)
    c[orders] = values
    return np.fft.irfft(c, n=n) * n / 2.0


def _full_spectrum(orders, values, size):
    c = np.zeros(size, dtype=complex)
    c[orders] = values
    return c


@dataclass(frozen=True)
class ConditionResult:
    """Comparison on one operating condition (``metrics``/``orders``/``split`` are JSON-ready).

    ``measured_tsa`` / ``model_tsa``: {(signal, shaft): average revolution} as
    compared (band-limited, mean removed; the model's at the fitted mesh phase).
    """

    segment: object
    metrics: dict
    orders: list
    accel_orders: list
    split: dict
    summary: str
    measured_tsa: dict = field(default_factory=dict)
    model_tsa: dict = field(default_factory=dict)

    def to_json(self):
        d = dict(self.metrics)
        d.update(orders=self.orders, accel_orders=self.accel_orders, split=self.split, summary=self.summary)
        return d


def _standout(rms, what):
    j = int(np.argmax(rms))
    others = np.median(np.delete(rms, j))
    if rms[j] > 3.0 * others:
        return '%s %d stands out (%.2g vs median %.2g)' % (what, j, rms[j], others)
    return None


def _order_rows(measured, model, g, residual_energy, unit):
    """Rows of the mesh harmonics, shaft orders and sidebands (JSON-ready)."""
    rows = []
    for cm, cp in zip(an.order_components(measured['pinion'], measured['wheel'], g.z1, g.z2, DTE_MESH_HARMONICS),
                      an.order_components(model['pinion'], model['wheel'], g.z1, g.z2, DTE_MESH_HARMONICS)):
        r = abs(cm.complex_amplitude - cp.complex_amplitude)
        rows.append({'label': cm.label, 'kind': cm.kind, 'shaft': cm.shaft, 'order': cm.order,
                     'measured_' + unit: abs(cm.complex_amplitude), 'model_' + unit: abs(cp.complex_amplitude),
                     'residual_' + unit: r,
                     'residual_energy_fraction': 0.5 * r ** 2 / residual_energy if residual_energy > 0 else 0.0})
    return rows


def _rms(values):
    return math.sqrt(0.5 * sum(float(np.sum(np.abs(v) ** 2)) for v in values))


def signature_indicators(signature, accel_used=True, reference_variance=None):
    """``{'<signal>_<shaft>': {indicator: value}}`` of a measured signature's DTE and acceleration TSAs
    (:mod:`gear_model.analysis.condition_indicators`); without the acceleration when it is not used
    (a saturated accelerometer). ``reference_variance``: for NA4, as :func:`shaft_indicators`."""
    tsas = {'dte': signature.dte, 'accel': signature.accel} if accel_used else {'dte': signature.dte}
    return {k: v.as_dict() for k, v in
            shaft_indicators(tsas, signature.z1, signature.z2, reference_variance).items()}


def measured_condition_indicators(measurement, geometry, reference_variance=None):
    """The condition indicators of each steady condition of a measurement, no model needed.

    Returns
    -------
    list of (Segment, dict)
        Per condition, :func:`signature_indicators` of its measured signature.
    """
    segments, _ = measurement.steady_segments(geometry)
    out = []
    for seg in segments:
        sig = measured_signature(measurement, measurement.segment_slice(seg), geometry)
        used = measurement.accel_saturation(seg)[0] <= SATURATION_LIMIT
        out.append((seg, signature_indicators(sig, used, reference_variance)))
    return out


def _condition(comparison, evaluation, index, detail, dte_mean_known):
    g = comparison.geometry
    t = comparison.targets['full'][index]
    seg = t.segment
    sig = t.measured
    res = evaluation.residual[index]
    model = evaluation.aligned[index]
    n_tsa = {'pinion': g.z1 * 64, 'wheel': g.z2 * 64}
    tsa = {}
    for label, source in (('measured', sig.spectra), ('model', model), ('residual', res)):
        tsa[label] = {(s, sh): tsa_of_orders(sig.orders[sh], source[s, sh], n_tsa[sh])
                      for (s, sh) in source}
    err = evaluation.rms_error('dte', index)
    meas_rms = _rms([sig.spectra['dte', 'pinion'], sig.spectra['dte', 'wheel']])
    model_rms = _rms([model['dte', 'pinion'], model['dte', 'wheel']])
    floor = math.sqrt(0.5 * sum(float(np.sum(t.noise['dte', s])) for s in ('pinion', 'wheel')))
    accel_floor = math.sqrt(0.5 * sum(float(np.sum(t.noise['accel', s])) for s in ('pinion', 'wheel')))
    split = an.split_energy_by_order(tsa['residual']['dte', 'pinion'], tsa['residual']['dte', 'wheel'], g.z1, g.z2)
    max_meas = sig.max_dte_m if dte_mean_known else None
    lock_rad = detail['angle_error_rms_rad']
    loss_meas = t.loss_torque_nm(comparison.chain, g.z1, g.z2)
    metrics = {
        'pinion_speed_rpm': seg.pinion_speed_rpm, 'input_torque_nm': seg.input_torque_nm,
        'output_torque_nm': seg.output_torque_nm, 'start_s': seg.start_s, 'duration_s': seg.stop_s - seg.start_s,
        'n_pinion_revolutions': sig.n_revolutions('pinion'), 'n_wheel_revolutions': sig.n_revolutions('wheel'),
        'dte_rms_error_m': err, 'dte_rms_measured_m': meas_rms, 'dte_rms_model_m': model_rms,
        'dte_mean_known': bool(dte_mean_known),
        'dte_mean_measured_m': sig.dte_mean_m if dte_mean_known else None,
        'max_dte_measured_m': max_meas,
        # None where the accelerometer clips: its acceleration is not compared (ConditionTarget.accel_used)
        'accel_rms_error_m_s2': evaluation.rms_error('accel', index) if t.accel_used else None,
        'accel_rms_measured_m_s2': _rms([sig.spectra['accel', 'pinion'], sig.spectra['accel', 'wheel']]),
        'accel_rms_model_m_s2': _rms([model['accel', 'pinion'], model['accel', 'wheel']]),
        'floor_dte_residual_rms_m': floor, 'floor_accel_residual_rms_m_s2': accel_floor,
        'residual_to_floor_ratio': math.sqrt(evaluation.chi2_of(index) / evaluation.dof_of(index)),
        'mesh_phase_rad': evaluation.mesh_phase_rad, 'accel_gain_scale': evaluation.accel_gain_scale,
        'loss_torque_measured_nm': loss_meas, 'loss_torque_model_nm': evaluation.loss_torque_nm[index],
        'loss_torque_sd_nm': t.torque_sd_nm,
        'replay_pinion_angle_error_rms_rad': lock_rad, 'replay_angle_locked': lock_rad <= ANGLE_LOCK_LIMIT_RAD,
        'condition_indicators': signature_indicators(sig, t.accel_used),
    }
    full = {'pinion': g.z1 * 32 + 1, 'wheel': g.z2 * 32 + 1}
    spectra = {label: {sh: _full_spectrum(sig.orders[sh], src[signal, sh], full[sh]) for sh in ('pinion', 'wheel')}
               for label, src, signal in (('m', sig.spectra, 'dte'), ('p', model, 'dte'),
                                          ('am', sig.spectra, 'accel'), ('ap', model, 'accel'))}
    orders = _order_rows(spectra['m'], spectra['p'], g, split.energy_total, 'm')
    accel_split = an.split_energy_by_order(tsa['residual']['accel', 'pinion'], tsa['residual']['accel', 'wheel'],
                                           g.z1, g.z2)
    accel_orders = _order_rows(spectra['am'], spectra['ap'], g, accel_split.energy_total, 'm_s2')
    by_pinion_tooth = an.split_by_tooth(tsa['residual']['dte', 'pinion'], g.z1)
    by_wheel_tooth = an.split_by_tooth(tsa['residual']['dte', 'wheel'], g.z2)
    split_json = {'by_order': split.fractions,
                  'families': [{'family': n, 'fraction': f} for n, f in split.families[:6]],
                  'mesh_harmonics': split.mesh_harmonics,
                  'by_pinion_tooth_m': by_pinion_tooth.tolist(), 'by_wheel_tooth_m': by_wheel_tooth.tolist(),
                  'by_pinion_sector_m': an.split_by_sector(tsa['residual']['dte', 'pinion']).tolist(),
                  'by_wheel_sector_m': an.split_by_sector(tsa['residual']['dte', 'wheel']).tolist()}
    words = ['%s: DTE RMS error %.3g m (%.0f %% of the measured %.3g m; floor %.2g m)' % (
        seg.label, err, 100 * err / meas_rms if meas_rms else float('nan'), meas_rms, floor)]
    if err <= 2.0 * max(floor, 1e-300):
        words.append('the residual is at the measurement floor')
    else:
        words.append(an.describe_order_split(split))
        words += [w for w in (_standout(by_pinion_tooth, 'pinion tooth'), _standout(by_wheel_tooth, 'wheel tooth'))
                  if w]
    if dte_mean_known:
        rest = rest_dte_m(comparison.model, comparison.spans['full'][0])
        max_model = detail['signature'].max_dte_m - rest
        metrics['max_dte_model_m'] = max_model
        metrics['max_dte_error_pct'] = 100.0 * (max_model - max_meas) / abs(max_meas) if max_meas else None
        metrics['dte_mean_model_m'] = detail['signature'].dte_mean_m - rest
        metrics['dte_mean_error_m'] = metrics['dte_mean_measured_m'] - metrics['dte_mean_model_m']
        words.append('max DTE %.4g m measured vs %.4g m model (%+.1f %%)' % (
            max_meas, max_model, metrics['max_dte_error_pct']))
    else:
        metrics.update(max_dte_model_m=None, max_dte_error_pct=None, dte_mean_model_m=None, dte_mean_error_m=None)
        words.append('the encoders were zeroed under load: the DTE\'s mean (so Table 5\'s maximum DTE) and the '
                     'mesh phase are not measured; only the DTE\'s fluctuation is compared (mesh phase fitted: '
                     '%.4f rad)' % evaluation.mesh_phase_rad)
    words.append('loss torque %.3f N m measured vs %.3f N m model (+- %.3f)' % (
        loss_meas, evaluation.loss_torque_nm[index], t.torque_sd_nm))
    lock = angle_lock_warning(lock_rad, g.z1)
    if lock:
        words.append(lock)
    model_tsa = {k: v for k, v in tsa['model'].items()}
    return ConditionResult(seg, metrics, orders, accel_orders, split_json, '; '.join(words),
                           tsa['measured'], model_tsa)


@dataclass
class CompareResult:
    """Comparison of a model with a measurement, per operating condition."""

    conditions: list
    effects: tuple
    warnings: list
    summary: list
    chain_source: str = ''
    mesh_phase_rad: float = 0.0

    @property
    def dte_rms_error_m(self):
        """RMS over the conditions of their DTE RMS errors [m]."""
        e = [c.metrics['dte_rms_error_m'] for c in self.conditions]
        return float(np.sqrt(np.mean(np.square(e)))) if e else float('nan')

    @property
    def accel_rms_error_m_s2(self):
        """RMS of the conditions' acceleration RMS errors, over those that compare the acceleration
        [m/s^2]; None when the accelerometer clips in every condition."""
        e = [c.metrics['accel_rms_error_m_s2'] for c in self.conditions if c.metrics['accel_rms_error_m_s2'] is not None]
        return float(np.sqrt(np.mean(np.square(e)))) if e else None

    @property
    def max_dte_error_pct(self):
        """Largest |max-DTE error| over the conditions [%], None when the DTE mean is not known."""
        e = [abs(c.metrics['max_dte_error_pct']) for c in self.conditions if c.metrics['max_dte_error_pct'] is not None]
        return float(max(e)) if e else None

    def to_json(self):
        """JSON-ready dict (keys documented in docs/analysis.md)."""
        return {
            'effects': list(self.effects), 'chain': self.chain_source, 'mesh_phase_rad': self.mesh_phase_rad,
            'conditions': [c.to_json() for c in self.conditions],
            'by_operating_point': [{'pinion_speed_rpm': c.metrics['pinion_speed_rpm'],
                                    'input_torque_nm': c.metrics['input_torque_nm'],
                                    'dte_rms_error_m': c.metrics['dte_rms_error_m'],
                                    'max_dte_error_pct': c.metrics['max_dte_error_pct'],
                                    'accel_rms_error_m_s2': c.metrics['accel_rms_error_m_s2']}
                                   for c in self.conditions],
            'dte_rms_error_m': self.dte_rms_error_m, 'accel_rms_error_m_s2': self.accel_rms_error_m_s2,
            'summary': list(self.summary), 'warnings': list(self.warnings)}


def _operating_point_summary(conditions):
    """The error by operating point, and how it scales with load at one speed."""
    if len(conditions) < 2:
        return []
    rows = sorted(conditions, key=lambda c: (round(c.segment.pinion_speed_rpm, -1), c.segment.input_torque_nm))
    words = ['DTE RMS error by operating point: ' + ', '.join(
        '%s: %.3g m' % (c.segment.label, c.metrics['dte_rms_error_m']) for c in rows)]
    lo, hi = rows[0], rows[-1]
    same_speed = abs(hi.segment.pinion_speed_rpm - lo.segment.pinion_speed_rpm) < 0.05 * lo.segment.pinion_speed_rpm
    if same_speed and hi.segment.input_torque_nm > 1.2 * lo.segment.input_torque_nm \
            and lo.metrics['dte_rms_error_m'] > 0:
        words.append('from %.2f to %.2f N m (x%.2f load) the DTE RMS error changes x%.2f' % (
            lo.segment.input_torque_nm, hi.segment.input_torque_nm,
            hi.segment.input_torque_nm / lo.segment.input_torque_nm,
            hi.metrics['dte_rms_error_m'] / lo.metrics['dte_rms_error_m']))
    return words


def compare(measurement, model, chain, segments=None, comparison=None):
    """Compare ``model`` with ``measurement`` on each operating condition.

    Parameters
    ----------
    measurement : gear_model.analysis.measurement.Measurement
    model : GearPairModel
    chain : gear_model.bench.chain.MeasurementChain
    segments : list of Segment, optional
        Default: ``measurement.segments``.
    comparison : Comparison, optional
        Reuse one (e.g. for a history of models on one bag).

    Returns
    -------
    CompareResult
    """
    segments = measurement.segments if segments is None else segments
    if not segments:
        raise ParameterError('segments', [], 'at least one steady operating condition of >= 3 wheel '
                             'revolutions; record longer at constant speed and load')
    comparison = comparison or comparison_for(measurement, model, chain, segments)
    evaluation, details = comparison.evaluate(model)
    conditions = [_condition(comparison, evaluation, i, details[i], measurement.dte_mean_known)
                  for i in range(len(comparison.spans['full']))]
    locks = [d['angle_error_rms_rad'] for d in details]
    words = [c.summary for c in conditions] + _operating_point_summary(conditions)
    warnings = list(measurement.warnings) + list(comparison.warnings)
    warnings += [angle_lock_warning(lock, comparison.geometry.z1) for lock in locks if lock > ANGLE_LOCK_LIMIT_RAD]
    return CompareResult(conditions, model.effect_names, warnings, words, chain.source, evaluation.mesh_phase_rad)


def compare_history(measurement, model, chain, steps, segments=None):
    """Compare the bare model, then with each effect of ``steps`` added in turn.

    The comparison (floors, tolerance weights) is the bare model's for every step,
    so the errors are comparable.

    Parameters
    ----------
    steps : list of (str, dict)
        ``(effect_name, parameters)`` added one after the other.

    Returns
    -------
    list of (str, CompareResult)
        ``('model', ...)``, ``('+effect1', ...)``, ...
    """
    comparison = comparison_for(measurement, model, chain, segments)
    out = [('model', compare(measurement, model, chain, segments, comparison))]
    for name, params in steps:
        model = model.with_effect(name, **params)
        out.append(('+' + name, compare(measurement, model, chain, segments, comparison)))
    return out

"""Calibrate the model and its measurement chain on a healthy run.

The fifth step, before any diagnosis. The paper leaves the bench's shaft
radii, inertias and backlash unstated, and an accelerometer's path or a
torque meter's zero are known only roughly: these ASSUMED values
(config/gear_pair.yaml, config/bench.yaml, docs/assumptions.md) are fitted
to a run of the healthy pair, each with a Gaussian prior over its documented
range (:data:`PARAMETERS`), jointly, on the comparison of
:mod:`gear_model.analysis.residual` (the mesh phase of the encoders' zero profiled).

1. **Screening.** Each parameter's sensitivity at the prior centre (one
   replay each): a parameter whose data information is too small to shrink
   its prior (``SCREEN_SD_RATIO``) is *not identifiable by this bag* and
   stays at its prior centre; the report names the run that would identify
   it (:attr:`CalibrationParameter.identified_by`).
2. **Fit.** Bounded least squares of the others on the fit windows
   (:func:`gear_model.analysis.fitting.refine`).
3. **Report.** On the whole bag: each estimate with its 1-sigma uncertainty
   (Gauss-Newton with the priors), the correlations, the residual against
   its floor per order family and the model's remaining relative error
   (``tolerance``, used by the diagnosis), and whether the run looks healthy.

The calibrated model file holds the fitted values (``overrides``), the
fitted chain (``sensors``) and a ``calibration`` section (docs/diagnosis.md).
"""
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from gear_model.analysis.fitting import IDENTIFIED_SD_RATIO, CachedResidual, FreeParameter, refine
from gear_model.physics.parameters import ParameterError
from gear_model.analysis.residual import (BLOCKS, TORQUE_BALANCE, TORQUE_KEYS, Comparison, discrepancy_floor,
                                          family_chi2)
from gear_model.bench.chain import read_model_sensors
from gear_model.bench.sensors import AccelerometerModel

__all__ = ['CalibrationParameter', 'PARAMETERS', 'Calibration', 'calibrate', 'apply_values', 'settings_of',
           'NUISANCE', 'CHAIN_FORMS', 'chain_form_parameters', 'open_chain_forms',
           'DEFAULT_TOLERANCE', 'MIN_TOLERANCE', 'SCREEN_SD_RATIO']

#: The model's relative uncertainty before any calibration: DTE, and acceleration (the mount's
#: mode anywhere in 1.5-10 kHz changes the path's gain at 4 fm by up to ~30 %).
#: The input torque: what a rigid-shaft model predicts of it above the drive's loop bandwidth is the
#: low-passed drive torque only (gear_model.analysis.replay), so before a calibration has measured what the
#: bench's drive and meter leave there (its discrepancy floor) the measured torque is its own tolerance.
DEFAULT_TOLERANCE = {'dte': 0.03, 'accel': 0.3, 'torque': 1.0}
#: ... and while a calibration fits the chain (the path is then a parameter, not an uncertainty).
CALIBRATION_TOLERANCE = {'dte': 0.03, 'accel': 0.03, 'torque': 1.0}
#: The input torque's relative tolerance after a calibration (which measures the discrepancy floor):
#: the meter's dynamic response at the mesh harmonics is not calibrated by a healthy run with a rigid
#: input shaft (its bandwidth is known to a factor ~2: 30 % in amplitude and phase there).
TORQUE_TOLERANCE = 0.3
#: Smallest relative uncertainty a calibration claims.
MIN_TOLERANCE = 0.02
#: Screening: a parameter whose prior sd the bag would shrink by less than this factor is not fitted.
SCREEN_SD_RATIO = 0.9
#: The accelerometer path gain: linear, profiled by the comparison rather than fitted.
GAIN_KEY = 'accelerometer.loa_path_gain'


@dataclass(frozen=True)
class CalibrationParameter:
    """One ASSUMED value a calibration may fit.

    Attributes
    ----------
    key : str
        Dotted model-file path (``gear_pair.wheel.shaft_radius_m``), ``pom_modulus_scale``
        (scales both POM modulus coefficients), or a chain key
        (``accelerometer.loa_path_gain``).
    unit : str
    prior_sd : float
        Prior standard deviation: of ``log(value)`` if ``log_scale``, else of the value.
    log_scale : bool
    bounds : tuple
        Search range: factors of the prior centre (log scale) or offsets from it (linear).
    identified_by : str
        The run that informs it when a bag cannot.
    """

    key: str
    unit: str
    prior_sd: float
    log_scale: bool
    bounds: tuple
    identified_by: str

    @property
    def on_chain(self):
        return self.key.split('.')[0] in ('accelerometer', 'torque_meters', 'encoders')


_STIFFNESS = 'a run at another temperature (another load or speed: Eq. 1 moves E(T), not the gear body)'
#: The ASSUMED values, their priors (two sigma = the documented range, docs/assumptions.md).
PARAMETERS = (
    CalibrationParameter('pom_modulus_scale', '-', 0.10, True, (0.6, 1.6), _STIFFNESS),
    CalibrationParameter('gear_pair.wheel.shaft_radius_m', 'm', 0.15, True, (0.5, 1.6), _STIFFNESS),
    CalibrationParameter('gear_pair.pinion.shaft_radius_m', 'm', 0.15, True, (0.5, 1.6),
                         'none on this bench: the steel pinion body is ~70x stiffer than the POM wheel\'s, '
                         'so its bore hardly changes the mesh stiffness (take it from the drawing)'),
    CalibrationParameter('gear_pair.pinion.moment_of_inertia_kg_m2', 'kg m^2', 0.15, True, (0.5, 2.0),
                         'a speed step or a run-up (the drive torque against the shafts\' acceleration '
                         'weighs I1 + I2 (z1/z2)^2, the mesh weighs I1 I2 / (I2 rb1^2 + I1 rb2^2))'),
    CalibrationParameter('gear_pair.wheel.moment_of_inertia_kg_m2', 'kg m^2', 0.15, True, (0.5, 2.0),
                         'a speed step or a run-up (as the pinion inertia)'),
    CalibrationParameter('gear_pair.damping_ratio', '-', 0.25, True, (0.3, 3.0),
                         'a run at a speed whose mesh harmonics reach the mesh resonance (~1.3-1.7 kHz)'),
    CalibrationParameter('gear_pair.design_backlash_m', 'm', 0.35, True, (0.25, 4.0),
                         'a run with flank reversal (a coast-down with the drive off, or a speed reversal): '
                         'steady drive-flank contact never reaches the back flank'),
    CalibrationParameter('accelerometer.loa_path_gain', '-', 1.15, True, (0.02, 50.0),
                         'any run with mesh harmonics well above the floor'),
    CalibrationParameter('accelerometer.loa_resonance_hz', 'Hz', 0.5, True, (0.4, 4.0),
                         'a run at a higher speed (mesh harmonics closer to the mount mode) or an impact test'),
    CalibrationParameter('accelerometer.loa_damping_ratio', '-', 0.7, True, (0.1, 5.0),
                         'an impact test of the mount (a run excites it only through the mesh harmonics)'),
    CalibrationParameter('torque_meters.input_offset_n_m', 'N m', 0.1, False, (-0.6, 0.6),
                         'a second load (offset and span of the input meter are then told apart)'),
    CalibrationParameter('torque_meters.output_offset_n_m', 'N m', 0.1, False, (-0.6, 0.6),
                         'a second load (offset and span of the output meter are then told apart)'),
    CalibrationParameter('torque_meters.input_gain', '-', 0.01, False, (-0.08, 0.08),
                         'a second load, or a static calibration with a lever and weights'),
    CalibrationParameter('torque_meters.output_gain', '-', 0.01, False, (-0.08, 0.08),
                         'a second load, or a static calibration with a lever and weights'),
)
_MODULUS_KEYS = ('materials.pom.modulus_at_0c_pa', 'materials.pom.modulus_slope_pa_per_k')
#: Parameters a diagnosis fits with every hypothesis (they change between runs of one bench).
NUISANCE = ('pom_modulus_scale', 'gear_pair.damping_ratio')
#: Smallest prior sd (of the log) of a nuisance: ~4 K of flank temperature moves E(T) 3 %.
NUISANCE_MIN_SD = 0.03
#: A diagnosis' nuisance prior is the calibration's posterior sd times this (a run on another day:
#: another flank temperature, another lubrication state of the POM), at least NUISANCE_MIN_SD.
NUISANCE_WIDENING = 2.0
#: The measurement chain's *forms*: choices, not values (what the accelerometer responds to).
CHAIN_FORMS = {'accelerometer.response': tuple(AccelerometerModel.RESPONSES),
               'accelerometer.sampling': AccelerometerModel.SAMPLINGS}
#: Chi-square a form must win by before a calibration calls it determined (as a verdict's delta BIC).
FORM_EVIDENCE = 10.0
#: Points of the sweep of the accelerometer mount's mode over its range (log spaced; x2 damping values).
MODE_SWEEP_POINTS = 17
#: A family the calibration leaves above this multiple of its noise floor is named as possibly a fault.
STRONG_DISCREPANCY = 10.0
#: Why the accelerometer's path is not calibrated when it clipped in every condition of the bag.
ACCEL_SATURATED = ('a run where the accelerometer does not clip (it is saturated in every condition of this bag: '
                   'record with a lower sensitivity or a wider ADC range)')
#: Accelerometer gain prior of an uncalibrated chain (relative sd: effectively free).
UNCALIBRATED_ACCEL_GAIN_SD = 10.0
#: Allowance for remounting the accelerometer between runs (relative sd of the path gain).
REMOUNT_GAIN_SD = 0.05


def settings_of(model):
    """Tolerance, accelerometer gain sd, torque covariance and nuisance priors of a model.

    From its ``calibration`` section, else the documented defaults (an
    uncalibrated model: the accelerometer gain is free, the torque meters
    carry their prior uncertainty).
    """
    cal = model.calibration or {}
    tolerance = dict(DEFAULT_TOLERANCE)
    tolerance.update(cal.get('tolerance') or {})
    gain_sd = cal.get('accel_gain_sd')
    gain_sd = UNCALIBRATED_ACCEL_GAIN_SD if gain_sd is None else math.hypot(gain_sd, REMOUNT_GAIN_SD)
    cov = cal.get('torque_meter_covariance')
    torque_cov = None if cov is None else np.asarray(cov['matrix'], dtype=float)
    nuisance_sd = {}
    for key in NUISANCE:
        entry = (cal.get('parameters') or {}).get(key) or {}
        sd = entry.get('uncertainty')
        documented = next(p.prior_sd for p in PARAMETERS if p.key == key)
        if sd is None or not entry.get('value'):
            nuisance_sd[key] = documented
        else:
            nuisance_sd[key] = max(NUISANCE_MIN_SD, NUISANCE_WIDENING * sd / abs(entry['value']))
    return {'calibrated': bool(cal), 'tolerance': tolerance, 'accel_gain_sd': gain_sd,
            'torque_covariance': torque_cov, 'nuisance_sd': nuisance_sd,
            'discrepancy': discrepancy_from_section(cal.get('discrepancy')),
            'open_forms': open_chain_forms(model)}


def open_chain_forms(model):
    """The chain forms (:data:`CHAIN_FORMS`) a diagnosis must try: those a calibration left undetermined,
    or, without a calibration, those the model file's ``sensors`` section does not set."""
    cal = model.calibration or {}
    if 'forms' in cal:
        return tuple(k for k, v in (cal['forms'] or {}).items() if k in CHAIN_FORMS and not v.get('determined'))
    sensors = read_model_sensors(model.sensors) or {}
    return tuple(k for k in CHAIN_FORMS if k.split('.')[1] not in (sensors.get(k.split('.')[0]) or {}))


def discrepancy_section(table):
    """A :func:`gear_model.analysis.residual.discrepancy_floor` as model-file rows (families with a floor only)."""
    units = {'dte': 'm^2', 'accel': '(m/s^2)^2', 'torque': '(N m)^2'}
    return [{'signal': signal, 'shaft': shaft, 'family': int(f), 'variance': float(row['variance']),
             'spread': float(row['spread']), 'unit': units[signal]}
            for (signal, shaft), rows in table.items() for f, row in sorted(rows.items()) if row['variance'] > 0.0]


def discrepancy_from_section(rows):
    """``{(signal, shaft): {family: variance}}`` of a model file's ``calibration.discrepancy`` rows
    (ParameterError naming the row that is not one)."""
    out = {}
    for i, row in enumerate(rows or ()):
        try:
            block = (str(row['signal']), str(row['shaft']))
            family, variance = int(row['family']), float(row['variance'])
        except (KeyError, TypeError, ValueError):
            raise ParameterError('calibration.discrepancy[%d]' % i, row, '{signal, shaft, family, variance, spread, '
                                 'unit} as gear-bench calibrate writes it') from None
        if (block not in BLOCKS and block != TORQUE_BALANCE) or family < 0 or not variance >= 0.0:
            raise ParameterError('calibration.discrepancy[%d]' % i, row, 'signal dte|accel|torque, shaft pinion|wheel '
                                 '(or signal torque, shaft balance: the loss torque), family >= 0, variance >= 0')
        out.setdefault(block, {})[family] = variance
    return out



def _model_value(model, key):
    node = model.params.to_dict()
    for part in key.split('.'):
        node = node[part]
    return float(node)


def current_value(model, chain, parameter, reference=None):
    """The value of a calibration parameter in ``model``/``chain`` (pom_modulus_scale: vs ``reference``)."""
    if parameter.key == 'pom_modulus_scale':
        base = reference if reference is not None else model
        return _model_value(model, _MODULUS_KEYS[0]) / _model_value(base, _MODULUS_KEYS[0])
    if parameter.on_chain:
        return float(chain.value(parameter.key))
    return _model_value(model, parameter.key)


def apply_values(model, chain, values, reference=None):
    """``(model, chain)`` with calibration values ``{key: value}`` set.

    ``pom_modulus_scale`` scales the POM modulus coefficients of ``reference``
    (default ``model``).
    """
    overrides, chain_values = {}, {}
    base = reference if reference is not None else model
    for key, value in values.items():
        if key == 'pom_modulus_scale':
            for k in _MODULUS_KEYS:
                overrides[k] = _model_value(base, k) * float(value)
        elif key in CHAIN_FORMS:
            chain_values[key] = CHAIN_FORMS[key][int(value)]
        elif key.split('.')[0] in ('accelerometer', 'torque_meters', 'encoders'):
            chain_values[key] = float(value)
        else:
            overrides[key] = float(value)
    if overrides:
        model = model.with_overrides(overrides)
    if chain_values:
        chain = chain.with_values(chain_values)
    return model, chain


def free_parameters(model, chain, parameters, prior_sd=None):
    """FreeParameter of each calibration parameter, prior centred on the current value.

    ``prior_sd`` {key: sd} overrides the documented priors (a previous calibration's posterior).
    """
    free = []
    for p in parameters:
        centre = current_value(model, chain, p)
        sd = (prior_sd or {}).get(p.key, p.prior_sd)
        if p.log_scale:
            lo, hi = centre * p.bounds[0], centre * p.bounds[1]
        else:
            lo, hi = centre + p.bounds[0], centre + p.bounds[1]
        if p.key == 'accelerometer.loa_resonance_hz':
            hi = min(hi, 0.39 * 50_000.0)
        free.append(FreeParameter(p.key, p.unit, lo, hi, log_scale=p.log_scale, prior_centre=centre, prior_sd=sd))
    return tuple(free)


def chain_form_parameters(chain, keys):
    """A ``'form'`` FreeParameter for each chain form in ``keys`` (:data:`CHAIN_FORMS`), starting at the
    chain's current choice."""
    out = []
    for key in keys:
        choices = CHAIN_FORMS[key]
        out.append(FreeParameter(key, '-', 0, len(choices) - 1, kind='form', profiled=True,
                                 prior_centre=choices.index(chain.value(key))))
    return tuple(out)


def residual_function(comparison, model, chain, span, failure_scale=10.0):
    """``values -> whitened residual`` of ``model``/``chain`` with calibration values applied.

    Values the model refuses (e.g. a real contact ratio >= 2) get ``failure_scale`` x the
    base residual.
    """
    base = comparison.evaluate(model, chain, span)[0].vector

    def residual_of_values(values):
        try:
            m, c = apply_values(model, chain, values)
            r = comparison.evaluate(m, c, span)[0].vector
        except (ParameterError, FloatingPointError):
            return failure_scale * base
        return r if np.all(np.isfinite(r)) else failure_scale * base

    return residual_of_values


@dataclass
class Calibration:
    """Outcome of :func:`calibrate`.

    Attributes
    ----------
    model, chain : GearPairModel, MeasurementChain
        Calibrated.
    estimates : list of dict
        Per parameter: ``key, unit, prior, value, uncertainty, identified, fitted, identified_by``.
    correlation : dict
        (key, key) -> correlation of the fitted parameters.
    before, after : Evaluation
        The whole bag before and after.
    families : list of dict
        Residual per order family after calibration (:func:`gear_model.analysis.residual.family_chi2`).
    tolerance : dict
        The calibrated model's remaining relative error {'dte', 'accel'}.
    torque_covariance : ndarray
        4 x 4 posterior covariance of the torque-meter parameters.
    accel_gain_sd : float
        Relative 1-sigma of the accelerometer path gain.
    healthy : bool
        No order family above its floor after calibration (:func:`gear_model.analysis.residual.family_chi2`).
    summary : list of str
    n_replays : int
    """

    model: object
    chain: object
    estimates: list
    correlation: dict
    before: object
    after: object
    families: list
    tolerance: dict
    torque_covariance: np.ndarray
    accel_gain_sd: float
    healthy: bool
    summary: list
    conditions: list = field(default_factory=list)
    n_replays: int = 0
    discrepancy: dict = field(default_factory=dict)
    forms: dict = field(default_factory=dict)

    def calibrated_model(self):
        """The calibrated model carrying its chain (``sensors``) and this record (``calibration``)."""
        return self.model.with_sensors(self.chain.to_dict(), self.section())

    def section(self):
        """The model file's ``calibration`` section (plain YAML types)."""
        return {
            'conditions': [{'pinion_speed_rpm': round(c.pinion_speed_rpm, 3),
                            'input_torque_nm': round(c.input_torque_nm, 4)} for c in self.conditions],
            'parameters': {e['key']: {k: _plain(e[k]) for k in ('value', 'uncertainty', 'prior', 'unit', 'identified',
                                                                  'fitted')} for e in self.estimates},
            'tolerance': {k: float(v) for k, v in self.tolerance.items()},
            'torque_meter_covariance': {'keys': list(TORQUE_KEYS),
                                        'matrix': [[float(v) for v in row] for row in self.torque_covariance]},
            'accel_gain_sd': float(self.accel_gain_sd),
            'residual_to_floor_before': round(self.before.ratio, 4),
            'residual_to_floor_after': round(self.after.ratio, 4),
            'healthy': bool(self.healthy),
            'discrepancy': discrepancy_section(self.discrepancy),
            'forms': {k: dict(v) for k, v in self.forms.items()},
        }

    def to_json(self):
        """JSON-ready dict (keys of docs/diagnosis.md)."""
        return {
            'estimates': [{k: _plain(v) for k, v in e.items()} for e in self.estimates],
            'correlation': [{'a': a, 'b': b, 'correlation': round(v, 4)} for (a, b), v in self.correlation.items()
                            if a < b and abs(v) >= 0.5],
            'residual_to_floor_before': self.before.ratio, 'residual_to_floor_after': self.after.ratio,
            'families_above_floor': [f for f in self.families if f['above_floor']],
            'tolerance': self.tolerance, 'accel_gain_sd': self.accel_gain_sd, 'healthy': self.healthy,
            'mesh_phase_rad': self.after.mesh_phase_rad, 'summary': self.summary, 'n_replays': self.n_replays,
            'discrepancy': discrepancy_section(self.discrepancy), 'forms': self.forms,
        }


def _plain(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def calibrate(measurement, model, chain, parameters=PARAMETERS, max_nfev=20, window_wheel_revolutions=6):
    """Fit the ASSUMED bench values and the chain to a healthy run (module docstring).

    Parameters
    ----------
    measurement : gear_model.analysis.measurement.Measurement
    model : GearPairModel
        The model to calibrate (its values are the prior centres).
    chain : gear_model.bench.chain.MeasurementChain
    parameters : sequence of CalibrationParameter
    max_nfev : int
        Least-squares iterations.
    window_wheel_revolutions : int
        Fit windows per condition.

    Returns
    -------
    Calibration
    """
    # the torque balance of a healthy run defines the meters: its floor is the meters' noise only;
    # the accelerometer's path gain is linear: profiled in closed form at every evaluation
    comparison = Comparison(measurement, model, chain, CALIBRATION_TOLERANCE, accel_gain_sd=UNCALIBRATED_ACCEL_GAIN_SD,
                            torque_covariance=np.zeros((4, 4)), window_wheel_revolutions=window_wheel_revolutions)
    before = comparison.evaluate(model, chain)[0]
    free = free_parameters(model, chain, [p for p in parameters if p.key != GAIN_KEY])
    fitted, screened = _screen(comparison, model, chain, free)
    # fitted under each choice of a chain form the bag can tell apart: the bench's is the better fit
    form_chains = dict(_form_chains(comparison, model, chain))
    fits = {choices: _fit(comparison, model, form_chain, fitted, max_nfev) for choices, form_chain in form_chains.items()}
    best = min(fits, key=lambda c: fits[c].cost + fits[c].prior_cost)
    final, chain = fits[best], form_chains[best]
    forms = _form_record(fits, best)
    values = dict(final.values)
    values.update({p.name: p.prior_centre for p in screened})
    cal_model, cal_chain = apply_values(model, chain, values)
    profiled = comparison.evaluate(cal_model, cal_chain)[0]
    gain = cal_chain.value(GAIN_KEY) * profiled.accel_gain_scale
    gain_sd = cal_chain.value(GAIN_KEY) * profiled.accel_gain_scale_sd
    cal_chain = cal_chain.with_values({GAIN_KEY: gain})
    # judged on floors of the calibrated model's own motion (the encoders' counting error depends on it)
    judged = Comparison(measurement, cal_model, cal_chain, CALIBRATION_TOLERANCE, accel_gain_sd=0.0,
                        torque_covariance=np.zeros((4, 4)), window_wheel_revolutions=window_wheel_revolutions)
    after = judged.evaluate(cal_model, cal_chain)[0]
    estimates = [{'key': GAIN_KEY, 'unit': '-', 'prior': chain.value(GAIN_KEY), 'prior_sd': _prior_sd(GAIN_KEY),
                  'value': float(gain), 'uncertainty': float(gain_sd), 'fitted': True,
                  'identified': bool(gain_sd / gain < IDENTIFIED_SD_RATIO * _prior_sd(GAIN_KEY)),
                  'sd_ratio': float(gain_sd / gain / _prior_sd(GAIN_KEY)),
                  'identified_by': _identified_by(GAIN_KEY)}]
    for p, param in zip(free, [q for q in parameters if q.key != GAIN_KEY]):
        is_fitted = p in fitted
        estimates.append({
            'key': p.name, 'unit': p.unit, 'prior': p.prior_centre, 'prior_sd': p.prior_sd,
            'value': float(values[p.name]),
            'uncertainty': final.uncertainty.get(p.name) if is_fitted else None,
            'fitted': is_fitted,
            'identified': bool(is_fitted and final.identified(p.name)),
            'sd_ratio': final.sd_ratio.get(p.name) if is_fitted else 1.0,
            'identified_by': param.identified_by})
    tolerance = _tolerance(judged, after)
    families = family_chi2(after, judged)
    healthy = not any(f['above_floor'] for f in families)
    # what the calibrated model still leaves (its tolerance applied) is the bench's discrepancy floor
    weighed = judged.with_floor(tolerance=tolerance)
    discrepancy = discrepancy_floor(weighed.evaluate(cal_model, cal_chain)[0], weighed)
    cov = _torque_covariance(final, fitted, free)
    cal = Calibration(model=cal_model, chain=cal_chain, estimates=estimates, correlation=final.correlation,
                      before=before, after=after, families=families, tolerance=tolerance, torque_covariance=cov,
                      accel_gain_sd=float(gain_sd / gain), healthy=healthy, summary=[], conditions=list(comparison.spans['full']),
                      n_replays=comparison.n_replays + judged.n_replays, discrepancy=discrepancy, forms=forms)
    if not any(t.accel_used for t in comparison.residuals['full'].targets):
        for e in estimates:
            if e['key'].startswith('accelerometer.'):
                e['identified_by'] = ACCEL_SATURATED
    cal.summary = _summary(cal, measurement) + list(comparison.warnings)
    return cal


def _fit(comparison, model, chain, fitted, max_nfev):
    """The calibration fit under one chain: least squares on the fit windows (the mount mode swept
    first), then a Gauss-Newton step on the whole bag (the estimate, its uncertainty, correlations)."""
    residual = CachedResidual(residual_function(comparison, model, chain, 'window'), fitted)
    window_fit = refine(residual, _mode_start(residual, fitted), max_nfev=max_nfev)
    # the mount mode swept again with the bench values fitted: from the prior centres a mode near the
    # mesh harmonics can be missed (measured: 2.2 kHz fitted for a drawn 1.7 kHz, Q 8)
    again = _mode_start(residual, fitted, window_fit.values)
    if residual.total_cost(again) < window_fit.cost + window_fit.prior_cost - FORM_EVIDENCE:
        window_fit = refine(residual, again, max_nfev=max_nfev)
    full = CachedResidual(residual_function(comparison, model, chain, 'full'), fitted)
    return refine(full, window_fit.values, max_nfev=2)


def _form_chains(comparison, model, chain):
    """``[(choices, chain)]``: the chain under every combination of the chain forms
    (:data:`CHAIN_FORMS`) that changes the comparison of ``model``, else only ``chain`` (``choices`` a
    tuple of ``(key, choice)``)."""
    base = tuple((key, chain.value(key)) for key in CHAIN_FORMS)
    options = []
    for key, choices in CHAIN_FORMS.items():
        chi2 = [comparison.evaluate(model, chain.with_values({key: c}))[0].chi2 for c in choices]
        options.append(choices if max(chi2) - min(chi2) > 1e-9 * max(chi2) else (chain.value(key),))
    out = []
    for combo in itertools.product(*options):
        values = dict(zip(CHAIN_FORMS, combo))
        out.append((tuple(values.items()), chain.with_values(values) if tuple(values.items()) != base else chain))
    return out


def _form_record(fits, best):
    """``{key: {'value', 'determined', 'why'}}`` of each chain form from the fits under each choice.

    A form is determined when the best fit beats the best fit with any other choice of it by
    ``FORM_EVIDENCE`` of chi-square; else it is open and the diagnosis tries every choice.
    """
    cost = {c: f.cost + f.prior_cost for c, f in fits.items()}
    out = {}
    for i, (key, value) in enumerate(best):
        rivals = [v for c, v in cost.items() if c[i][1] != value]
        if not rivals:
            out[key] = {'value': value, 'determined': False,
                        'why': 'not identifiable from this run (its choices give the same comparison): %s'
                               % _FORM_IDENTIFIED_BY[key]}
            continue
        margin = min(rivals) - cost[best]
        if margin >= FORM_EVIDENCE:
            out[key] = {'value': value, 'determined': True,
                        'why': 'the calibration fits this run with chi-square %.0f lower than with any other '
                               'choice' % margin}
        else:
            out[key] = {'value': value, 'determined': False,
                        'why': 'not identifiable from this run (the choices fit within a chi-square of %.1f): %s'
                               % (margin, _FORM_IDENTIFIED_BY[key])}
    return out


_FORM_IDENTIFIED_BY = {
    'accelerometer.response': 'the choices differ only where the pair has a transmission error (a runout, a '
                              'profile error, the static TE); the diagnosis tries both and the first bag with a '
                              'transmission error the diagnosis names determines it',
    'accelerometer.sampling': 'the choices differ where the acceleration has content near the DAQ rate to '
                              'fold (a crack\'s sharp stiffness change, an impact); the diagnosis tries both'}


def _screen(comparison, model, chain, free):
    """Split ``free`` into (fitted, not identifiable) by each one's information at the prior centre."""
    base = comparison.evaluate(model, chain, 'window')[0].vector
    fitted, screened = [], []
    for p in free:
        step = 0.5 * p.prior_sd
        value = p.prior_centre * math.exp(step) if p.log_scale else p.prior_centre + step
        try:
            m, c = apply_values(model, chain, {p.name: value})
            r = comparison.evaluate(m, c, 'window')[0].vector
        except (ParameterError, FloatingPointError):
            screened.append(p)
            continue
        # derivative of the whitened residual per prior sd; posterior/prior sd if fitted alone
        derivative = (r - base) / 0.5
        ratio = 1.0 / math.sqrt(1.0 + float(derivative @ derivative))
        (fitted if ratio < SCREEN_SD_RATIO else screened).append(p)
    return tuple(fitted), tuple(screened)


def _tolerance(comparison, evaluation):
    """The calibrated model's remaining relative error per signal, from the strong orders.

    Over the orders where the model predicts at least 10x the noise, the
    excess of the residual power over the noise relative to the model's power
    (at least ``MIN_TOLERANCE``).
    """
    out = {}
    for signal in ('dte', 'accel'):
        excess, power = 0.0, 0.0
        for i, t in enumerate(comparison.residuals['full'].targets):
            for shaft in ('pinion', 'wheel'):
                p = np.abs(evaluation.aligned[i][signal, shaft]) ** 2
                strong = p > 100.0 * t.noise[signal, shaft]
                r = np.abs(evaluation.residual[i][signal, shaft]) ** 2
                excess += float(np.sum(np.clip(r - t.noise[signal, shaft], 0.0, None)[strong]))
                power += float(np.sum(p[strong]))
        out[signal] = max(MIN_TOLERANCE, math.sqrt(excess / power) if power > 0 else MIN_TOLERANCE)
    out['torque'] = TORQUE_TOLERANCE
    return out


def _torque_covariance(fit, fitted, free):
    """4 x 4 posterior covariance of the torque-meter parameters (priors for the unfitted)."""
    names = [p.name for p in fitted]
    by_name = {p.name: p for p in free}
    cov = np.zeros((4, 4))
    for i, a in enumerate(TORQUE_KEYS):
        for j, b in enumerate(TORQUE_KEYS):
            if a in names and b in names:
                # a meter parameter on its search bound has no Gauss-Newton sd: its prior's
                sa, sb = (by_name[x].prior_sd if fit.uncertainty[x] is None else fit.uncertainty[x] for x in (a, b))
                cov[i, j] = fit.correlation.get((a, b), 0.0 if i != j else 1.0) * sa * sb
            elif i == j:
                cov[i, j] = by_name[a].prior_sd ** 2 if a in by_name else 0.0
    return cov


def _prior_sd(key):
    return next(p.prior_sd for p in PARAMETERS if p.key == key)


def _identified_by(key):
    return next(p.identified_by for p in PARAMETERS if p.key == key)


def _mode_start(residual, fitted, values=None):
    """``values`` (default: the prior centres) with the accelerometer mount's mode swept (no replay: the
    path is applied to the replayed spectra), so that a fit does not start, or end, in a wrong valley."""
    start = dict(values) if values is not None else {p.name: p.prior_centre for p in fitted}
    mode = next((p for p in fitted if p.name == 'accelerometer.loa_resonance_hz'), None)
    if mode is None:
        return start
    trials = []
    for f in np.geomspace(max(mode.lower, 1000.0), mode.upper, MODE_SWEEP_POINTS):
        for zeta in (0.03, 0.1) if any(p.name == 'accelerometer.loa_damping_ratio' for p in fitted) else (None,):
            trial = dict(start, **{mode.name: float(f)})
            if zeta is not None:
                trial['accelerometer.loa_damping_ratio'] = zeta
            trials.append((residual.total_cost(trial), trial))
    return min(trials + [(residual.total_cost(start), start)], key=lambda t: t[0])[1]


def _summary(cal, measurement):
    """What the calibration found, in words."""
    words = ['residual / floor %.2f before, %.2f after calibration on %d condition(s) (%s)' % (
        cal.before.ratio, cal.after.ratio, len(cal.conditions),
        ', '.join(s.label for s in cal.conditions))]
    fitted = [e for e in cal.estimates if e['identified']]
    weak = [e for e in cal.estimates if not e['identified']]
    for e in fitted:
        words.append('%s = %.4g +- %.2g %s (prior %.4g)' % (e['key'], e['value'], e['uncertainty'], e['unit'],
                                                           e['prior']))
    for e in weak:
        if e['fitted'] and e['uncertainty'] is None:
            words.append('%s = %.4g %s (prior %.4g): on the search bound of its prior; identified by %s' % (
                e['key'], e['value'], e['unit'], e['prior'], e['identified_by']))
        elif e['fitted']:
            words.append('%s = %.4g +- %.2g %s (prior %.4g): weakly identified (sd %.0f %% of the prior\'s); '
                         'identified by %s' % (e['key'], e['value'], e['uncertainty'], e['unit'], e['prior'],
                                               100 * e['sd_ratio'], e['identified_by']))
        else:
            words.append('%s: not identifiable from this bag, kept at %.4g %s; identified by %s' % (
                e['key'], e['value'], e['unit'], e['identified_by']))
    strong = sorted(((a, b, v) for (a, b), v in cal.correlation.items() if a < b and abs(v) >= 0.8),
                    key=lambda t: -abs(t[2]))
    for a, b, v in strong[:4]:
        words.append('%s and %s are correlated (%.2f): this bag determines a combination of them' % (a, b, v))
    if len({round(s.input_torque_nm) for s in cal.conditions}) < 2:
        words.append('one load only: a torque meter\'s offset and span, and a static (profile) error and a '
                     'stiffness error, cannot be told apart; calibrate on two loads')
    above = [f for f in cal.families if f['above_floor']]
    if above:
        strong = [f for f in above if f['chi2'] > STRONG_DISCREPANCY * f['dof']]
        words.append('after calibration the residual is above the noise floor at %s: no bench value fits it, '
                     'so it is this model\'s error of form on this bench, kept as the bench\'s discrepancy '
                     'floor (a diagnosis judges later runs against it, not as a fault)' % ', '.join(
                         '%s (z %.1f)' % (f['family'], f['z_score']) for f in above[:4]))
        if strong:
            words.append('%s left %.0fx the noise floor or more: if this run is not healthy, a fault in it '
                         'becomes the reference (diagnose it with the uncalibrated model, or calibrate on '
                         'another run)' % (', '.join(f['family'] for f in strong[:4]), STRONG_DISCREPANCY))
    else:
        words.append('after calibration the residual is at the floor in every order family')
    for key, form in cal.forms.items():
        words.append('%s = %s: %s' % (key, form['value'], form['why']) if form['determined'] else
                     '%s: %s' % (key, form['why']))
    if not measurement.dte_mean_known:
        words.append('the encoders were zeroed under load: the mesh phase (%.4f rad) was fitted and the DTE '
                     'mean is not known' % cal.after.mesh_phase_rad)
    return words

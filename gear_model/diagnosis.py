"""Which physical effect is the model missing? Hypotheses fitted with the nuisances, ranked by evidence.

The last step, relative to a calibrated model (:mod:`gear_model.calibration`;
an uncalibrated model gets the documented priors and tolerances, and is
told to calibrate when that is what the bag shows).

1. **Comparison.** The bag against the model through its measurement chain
   (:class:`gear_model.residual.Comparison`: mesh phase of the encoders'
   zero and accelerometer gain profiled, floors measured, the model's
   tolerance from its calibration).
2. **Null.** The model with its *nuisance* parameters fitted: what changes
   between two runs of one bench (POM modulus with temperature, mesh damping;
   :data:`NUISANCE`, priors from the calibration).
3. **Hypotheses.** Every catalogue effect the model lacks, all its parameters
   free on their declared search range, fitted jointly with the nuisances (a
   coarse sweep of all, then least squares for the ``REFINED_HYPOTHESES``
   best); and ``recalibration``, the model's bench values refitted on their
   documented priors (the bag says "calibrate", not "effect").
4. **Evidence.** On the whole bag, ``delta_bic = chi2_null - chi2_H - k ln N``
   (Schwarz's criterion: each of the hypothesis' ``k`` parameters must
   remove ``ln N`` ~ 7-8 of chi-square), so profile_error's six parameters
   earn their keep or lose.
5. **Verdict.** The best hypothesis with ``delta_bic >= EVIDENCE_THRESHOLD``
   that lowers neither compare's DTE nor its acceleration error is the
   ``missing_effect`` (or ``calibration_error`` for ``recalibration``);
   without one, ``no_missing_effect`` when every order family is at its
   floor, else ``unexplained`` with where the residual lies.

The diagnosis sees only what a real bench records (a Measurement).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from gear_model import effects, residual_map
from gear_model.calibration import NUISANCE, PARAMETERS, apply_values, free_parameters, settings_of
from gear_model.fitting import CachedResidual, FreeParameter, refine, sweep
from gear_model.geometry import GearGeometry
from gear_model.parameters import ParameterError
from gear_model.residual import Comparison, family_chi2

__all__ = ['Hypothesis', 'Candidate', 'Diagnosis', 'diagnose', 'effect_hypotheses', 'recalibration_hypothesis',
           'EVIDENCE_THRESHOLD', 'REFINED_HYPOTHESES', 'NUISANCE', 'FIT_WHEEL_REVOLUTIONS']

#: delta BIC a hypothesis needs to be a verdict ("very strong" on Kass & Raftery's scale).
EVIDENCE_THRESHOLD = 10.0
#: Hypotheses refined by least squares after the coarse sweep (the best by swept cost).
REFINED_HYPOTHESES = 3
#: Bench values a recalibration refits (the identifiable ones of gear_model.calibration).
RECALIBRATED = ('pom_modulus_scale', 'gear_pair.wheel.shaft_radius_m', 'gear_pair.pinion.moment_of_inertia_kg_m2',
                'gear_pair.wheel.moment_of_inertia_kg_m2', 'gear_pair.damping_ratio')
#: Wheel revolutions per condition used by the fits (ranking and errors use the whole bag).
FIT_WHEEL_REVOLUTIONS = 6
#: Least-squares evaluations of a hypothesis' refinement on the fit windows.
REFINE_EVALUATIONS = 8
#: A candidate "raises" compare's DTE or acceleration error when it grows by more than this share
#: plus ``FLOOR_SLACK`` x the error's floor (a change within half the noise floor is not measurable).
ERROR_SLACK = 0.01
FLOOR_SLACK = 0.5


@dataclass(frozen=True)
class Hypothesis:
    """A candidate explanation: an effect to add, or the bench values to refit.

    Attributes
    ----------
    kind : str
        ``'effect'`` or ``'calibration'``.
    name : str
        Effect name, or ``'recalibration'``.
    free : tuple of FreeParameter
        Its own parameters (the nuisances are added by the diagnosis).
    build : callable
        ``build(model, values) -> model`` with the hypothesis' values applied.
    signature : str
        The measurement signature it predicts, in words.
    load_scaling : str or None
        How its signature scales with load (effects only).
    """

    kind: str
    name: str
    free: tuple
    build: object
    signature: str = ''
    load_scaling: str = None


@dataclass(frozen=True)
class Candidate:
    """A fitted hypothesis on the whole bag (JSON keys of docs/diagnosis.md)."""

    kind: str
    name: str
    parameters: dict
    uncertainty: dict
    nuisance: dict
    nuisance_uncertainty: dict
    error_before: dict
    error_after: dict
    explained_fraction: float
    delta_bic: float
    n_parameters: int
    evidence: str
    eligible: bool
    n_replays: int = 0
    model: object = None

    @property
    def refined(self):
        return self.error_after is not None

    def to_json(self):
        """JSON-ready dict (keys of docs/diagnosis.md)."""
        return {
            'kind': self.kind, 'effect': self.name,
            'parameters': _json_floats(self.parameters), 'uncertainty': _json_floats(self.uncertainty),
            'nuisance': _json_floats(self.nuisance),
            'nuisance_uncertainty': _json_floats(self.nuisance_uncertainty),
            'error_before': _json_floats(self.error_before),
            'error_after': None if self.error_after is None else _json_floats(self.error_after),
            'refined': self.refined, 'explained_fraction': round(float(self.explained_fraction), 4),
            'delta_bic': round(float(self.delta_bic), 2), 'n_parameters': self.n_parameters,
            'eligible': self.eligible, 'evidence': self.evidence, 'n_replays': self.n_replays,
        }


@dataclass(frozen=True)
class Diagnosis:
    """Outcome of :func:`diagnose`."""

    conditions: tuple
    candidates: tuple
    verdict: dict
    residual_to_floor_ratio: float
    families: tuple
    words: str
    warnings: tuple = ()
    n_simulations: int = 0
    mesh_phase_rad: float = 0.0
    settings: dict = None

    @property
    def best(self):
        """The top-ranked candidate, or None."""
        return self.candidates[0] if self.candidates else None

    def to_json(self):
        """JSON-ready dict (keys of docs/diagnosis.md)."""
        return {
            'conditions': list(self.conditions),
            'residual_to_floor_ratio': round(float(self.residual_to_floor_ratio), 4),
            'families_above_floor': [f for f in self.families if f['above_floor']],
            'candidates': [dict(rank=i + 1, **c.to_json()) for i, c in enumerate(self.candidates)],
            'verdict': self.verdict, 'words': self.words, 'warnings': list(self.warnings),
            'mesh_phase_rad': self.mesh_phase_rad, 'settings': self.settings,
            'n_simulations': self.n_simulations,
        }


def _json_floats(d):
    out = {}
    for key, value in d.items():
        if value is None or isinstance(value, str):
            out[key] = value
        elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            out[key] = int(value)
        else:
            out[key] = float(value)
    return out


# --------------------------------------------------------------------------
# Hypotheses
# --------------------------------------------------------------------------

def _search_range(name, decl, geometry):
    """(low, high) searched for one effect parameter: its declared ``search`` range, else
    its valid range (a wheel tooth index: 0..z2-1)."""
    if decl.integer and 'wheel_tooth' in name:
        return 0, geometry.z2 - 1
    return decl.search or (decl.low, decl.high)


def _vector_length(effect_cls):
    """Elements fitted for a list parameter: one per mesh order of the signature."""
    return max(len([o for o in effect_cls.signature_orders if o[0] == 'mesh_order']), 1)


def _free_parameters(effect_cls, geometry):
    """FreeParameter of every parameter of an effect class, on its search range.

    A list parameter (``max_length > 0``) becomes one scalar per element, ``<name>[<i>]``.
    """
    free = []
    for name, decl in effect_cls.parameters.items():
        lo, hi = _search_range(name, decl, geometry)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
            continue
        if decl.integer:
            kind = 'integer'
        elif decl.unit == 'rad' and 'phase' in name:
            kind, lo, hi = 'phase', -math.pi, math.pi
        else:
            kind = 'continuous'
        log_scale = kind == 'continuous' and lo > 0 and hi / lo > 20
        names = [f'{name}[{i}]' for i in range(_vector_length(effect_cls))] if decl.max_length else [name]
        for n in names:
            free.append(FreeParameter(name=n, unit=decl.unit, lower=float(lo), upper=float(hi), kind=kind,
                                      log_scale=log_scale))
    return tuple(free)


def _effect_arguments(values):
    """Flat fitted values -> effect keyword arguments (``a[0], a[1]`` -> ``a=(.., ..)``)."""
    kwargs, vectors = {}, {}
    for key, value in values.items():
        if key.endswith(']'):
            base, index = key[:-1].split('[')
            vectors.setdefault(base, {})[int(index)] = float(value)
        else:
            kwargs[key] = value
    for base, items in vectors.items():
        kwargs[base] = tuple(items[i] for i in sorted(items))
    return kwargs


def _refit_parameters(model, geometry):
    """Free parameters of the effects already added beyond the paper's, named ``<effect>.<parameter>``.

    Swept at the model's value only: a later round re-fits them jointly with
    the new candidate, so an effect fitted while another was still missing is
    corrected. Integer parameters (a tooth index) stay fixed.
    """
    free = []
    for eff in model.effects:
        if eff.paper:
            continue
        current = eff.params
        for p in _free_parameters(type(eff), geometry):
            if p.kind == 'integer':
                continue
            base, _, index = p.name.partition('[')
            value = current[base]
            if index:
                i = int(index[:-1])
                if not isinstance(value, (list, tuple)) or i >= len(value):
                    continue
                value = value[i]
            free.append(replace(p, name='%s.%s' % (eff.name, p.name), guesses=(float(value),)))
    return tuple(free)


def _split_by_effect(values):
    """Fitted values -> (own values, {other effect: values}) (``effect.parameter`` keys are others')."""
    own, others = {}, {}
    for key, value in values.items():
        effect, dot, param = key.partition('.')
        if dot and effect in effects.registered():
            others.setdefault(effect, {})[param] = value
        else:
            own[key] = value
    return own, others


def effect_hypotheses(model):
    """One hypothesis per catalogue effect that ``model`` does not have (module docstring)."""
    geometry = GearGeometry.from_parameters(model.params)
    refit = _refit_parameters(model, geometry)
    hypotheses = []
    for name, cls in effects.registered().items():
        if name in model.effect_names:
            continue
        free = _free_parameters(cls, geometry)
        if not free:
            continue

        def build(base, values, name=name):
            own, others = _split_by_effect(values)
            for other, params in others.items():
                merged = dict(base.effect(other).params)
                merged.update(_effect_arguments(params))
                base = base.with_effect(other, **merged)
            return base.with_effect(name, **_effect_arguments(own))

        hypotheses.append(Hypothesis('effect', name, free + refit, build, cls.signature, cls.load_scaling))
    return hypotheses


def recalibration_hypothesis(model, chain):
    """The bench values refitted on their documented priors (verdict ``calibration_error``)."""
    params = [p for p in PARAMETERS if p.key in RECALIBRATED and p.key not in NUISANCE]
    free = free_parameters(model, chain, params)

    def build(base, values):
        return apply_values(base, chain, values, reference=model)[0]

    return Hypothesis('calibration', 'recalibration', free, build,
                      'the bench values (gear-body stiffness, inertias) differ from the calibrated ones: '
                      'the mesh harmonics change in amplitude and shape at every load')


# --------------------------------------------------------------------------
# The diagnosis
# --------------------------------------------------------------------------

class _Problem:
    """The comparison plus the nuisances: residual functions of hypotheses."""

    def __init__(self, measurement, model, chain, settings, fit_wheel_revolutions):
        self.model = model
        self.chain = chain
        self.comparison = Comparison(measurement, model, chain, settings['tolerance'], settings['accel_gain_sd'],
                                     settings['torque_covariance'], fit_wheel_revolutions)
        nuisance = [p for p in PARAMETERS if p.key in NUISANCE]
        self.nuisance = free_parameters(model, chain, nuisance, prior_sd=settings['nuisance_sd'])

    def build(self, hypothesis, values):
        """The model of a hypothesis with its values and the nuisances applied."""
        own = {k: v for k, v in values.items() if k not in NUISANCE}
        nuisance = {k: v for k, v in values.items() if k in NUISANCE}
        model = hypothesis.build(self.model, own) if hypothesis is not None else self.model
        return apply_values(model, self.chain, nuisance, reference=self.model)[0]

    def residual(self, hypothesis, span, fixed_nuisance=None):
        """CachedResidual of a hypothesis (None: the null) with the nuisances, on a span.

        ``fixed_nuisance`` {key: value} holds the nuisances instead of fitting them.
        """
        own = hypothesis.free if hypothesis is not None else ()
        free = own if fixed_nuisance is not None else own + self.nuisance
        base = self.comparison.evaluate(self.model, span=span)[0].vector

        def residual_of_values(values):
            values = dict(fixed_nuisance or {}, **values)
            try:
                r = self.comparison.evaluate(self.build(hypothesis, values), span=span)[0].vector
            except (ParameterError, FloatingPointError, ValueError):
                return 10.0 * base
            return r if np.all(np.isfinite(r)) else 10.0 * base

        return CachedResidual(residual_of_values, free)

    def fit(self, hypothesis, start):
        """Refine a hypothesis on the windows, its own parameters first (nuisances held at their
        prior centres), then jointly with the nuisances, then a step on the whole bag.

        The null (``hypothesis`` None) is fitted with a robust loss: when the model lacks an
        effect that leaves a residual many times the floor at a few orders, least squares
        would drag the nuisances far from their priors to shave that residual. For the same
        reason a hypothesis' own parameters are fitted first, the nuisances held.
        """
        n = 0
        loss = 'cauchy' if hypothesis is None else 'linear'
        if hypothesis is not None:
            held = {p.name: p.prior_centre for p in self.nuisance}
            own = self.residual(hypothesis, 'window', fixed_nuisance=held)
            start = dict(refine(own, dict(start, **held), max_nfev=REFINE_EVALUATIONS).values, **held)
            n += own.n_evaluations
        window = self.residual(hypothesis, 'window')
        fit_w = refine(window, start, max_nfev=REFINE_EVALUATIONS, loss=loss)
        full = self.residual(hypothesis, 'full')
        fit = refine(full, fit_w.values, max_nfev=2, loss=loss)
        return fit, n + window.n_evaluations + full.n_evaluations


def _errors(evaluation, n):
    """compare's figures of an evaluation: DTE and acceleration RMS errors, RMS over the conditions."""
    return {'dte_rms_m': float(np.sqrt(np.mean([evaluation.rms_error('dte', i) ** 2 for i in range(n)]))),
            'accel_rms_m_s2': float(np.sqrt(np.mean([evaluation.rms_error('accel', i) ** 2 for i in range(n)])))}


def _floors(comparison):
    """The noise floors of compare's two errors, RMS over the conditions."""
    out = {}
    for key, signal in (('dte_rms_m', 'dte'), ('accel_rms_m_s2', 'accel')):
        per = [0.5 * sum(float(np.sum(t.noise[signal, s])) for s in ('pinion', 'wheel'))
               for t in comparison.targets['full']]
        out[key] = math.sqrt(float(np.mean(per)))
    return out


def _raises_no_error(before, after, floors):
    """True when neither of compare's errors grows measurably (ERROR_SLACK, FLOOR_SLACK)."""
    return all(after[k] <= before[k] * (1 + ERROR_SLACK) + FLOOR_SLACK * floors[k] for k in before)


def diagnose(measurement, model, chain, hypotheses=None, fit_wheel_revolutions=FIT_WHEEL_REVOLUTIONS):
    """Find the physical effect (or the calibration) the model is missing (module docstring).

    Parameters
    ----------
    measurement : gear_model.measurement.Measurement
        What the bench recorded (never ground truth).
    model : GearPairModel
        The model (calibrated: its ``calibration`` section sets the tolerances and priors).
    chain : gear_model.chain.MeasurementChain
    hypotheses : sequence of Hypothesis, optional
        Default: :func:`effect_hypotheses` and :func:`recalibration_hypothesis`.
    fit_wheel_revolutions : int

    Returns
    -------
    Diagnosis
    """
    if isinstance(fit_wheel_revolutions, bool) or not isinstance(fit_wheel_revolutions, int) \
            or fit_wheel_revolutions < 2:
        raise ParameterError('fit_wheel_revolutions', fit_wheel_revolutions,
                             'an integer >= 2 (wheel revolutions per fit window, default %d)'
                             % FIT_WHEEL_REVOLUTIONS)
    settings = settings_of(model)
    problem = _Problem(measurement, model, chain, settings, fit_wheel_revolutions)
    comparison = problem.comparison
    n_cond = len(comparison.spans['full'])
    base_eval = comparison.evaluate(model)[0]
    before = _errors(base_eval, n_cond)
    floors = _floors(comparison)
    # the null: nuisances only
    null_fit, _ = problem.fit(None, {p.name: p.prior_centre for p in problem.nuisance})
    null_values = {p.name: null_fit.values[p.name] for p in problem.nuisance}
    null_eval = comparison.evaluate(problem.build(None, null_values))[0]
    null_cost = null_fit.cost + null_fit.prior_cost
    n_data = null_fit.n_data
    # the sweeps hold the nuisances at their prior centres (the calibration): the null's fitted
    # values may have been dragged by the effect the model lacks
    centres = {p.name: p.prior_centre for p in problem.nuisance}
    window_null_cost = problem.residual(None, 'window').total_cost(centres)
    if hypotheses is None:
        hypotheses = effect_hypotheses(model) + [recalibration_hypothesis(model, chain)]
    teeth = _suspect_wheel_teeth(null_eval, comparison)
    swept = []
    for hypothesis in hypotheses:
        hypothesis = _with_tooth_guesses(hypothesis, teeth)
        residual = problem.residual(hypothesis, 'window', fixed_nuisance=centres)
        values = dict(sweep(residual), **centres)
        swept.append((residual.total_cost(values), hypothesis, values, residual.n_evaluations))
    swept.sort(key=lambda item: item[0])
    candidates = []
    for rank, (cost, hypothesis, values, n_sweep) in enumerate(swept):
        k = len([p for p in hypothesis.free])
        if rank < REFINED_HYPOTHESES:
            fit, n_fit = problem.fit(hypothesis, values)
            fitted = problem.build(hypothesis, fit.values)
            after_eval = comparison.evaluate(fitted)[0]
            total = fit.cost + fit.prior_cost
            delta_bic = null_cost - total - k * math.log(n_data)
            explained = _explained(null_eval.chi2, after_eval.chi2, null_eval.dof)
            after = _errors(after_eval, n_cond)
            eligible = _raises_no_error(before, after, floors)
            values, uncertainty, n_rep = fit.values, fit.uncertainty, n_sweep + n_fit
            mesh_phase = after_eval.mesh_phase_rad
        else:
            n_window = comparison.evaluate(model, span='window')[0].dof
            delta_bic = window_null_cost - cost - k * math.log(n_window)
            explained = _explained(window_null_cost, cost, n_window)
            after, eligible, uncertainty, n_rep = None, False, {p.name: None for p in hypothesis.free}, n_sweep
            fitted = problem.build(hypothesis, values)
            mesh_phase = null_eval.mesh_phase_rad
        own = {p.name: values[p.name] for p in hypothesis.free}
        nuisance = {p.name: values.get(p.name, null_values[p.name]) for p in problem.nuisance}
        nuisance['mesh_phase_rad'] = mesh_phase     # the candidate's own: an effect at the mesh orders moves it
        nuisance_sd = {p.name: uncertainty.get(p.name) for p in problem.nuisance}
        candidates.append(Candidate(
            kind=hypothesis.kind, name=hypothesis.name, parameters=_reported(hypothesis, own),
            uncertainty={p.name: uncertainty.get(p.name) for p in hypothesis.free}, nuisance=nuisance,
            nuisance_uncertainty=nuisance_sd,
            error_before=before, error_after=after, explained_fraction=explained, delta_bic=delta_bic,
            n_parameters=k, evidence='', eligible=eligible, n_replays=n_rep, model=fitted))
    candidates.sort(key=lambda c: (not c.refined, -c.delta_bic))
    candidates = [replace(c, evidence=_evidence(c, hypotheses, comparison, null_eval)) for c in candidates]
    families = family_chi2(null_eval, comparison)
    verdict = _verdict(candidates, families, settings)
    if verdict['kind'] == 'unexplained':
        verdict = _pointers(verdict, residual_map.locate(null_eval, comparison, families), candidates)
    conditions = tuple(_condition_row(comparison, base_eval, null_eval, i) for i in range(n_cond))
    words = _words(comparison, null_eval, families, verdict, measurement)
    return Diagnosis(conditions=conditions, candidates=tuple(candidates), verdict=verdict,
                     residual_to_floor_ratio=null_eval.ratio, families=tuple(families), words=words,
                     warnings=tuple(measurement.warnings) + tuple(comparison.warnings),
                     n_simulations=comparison.n_replays,
                     mesh_phase_rad=_verdict_mesh_phase(candidates, verdict, null_eval),
                     settings={'calibrated': settings['calibrated'], 'tolerance': settings['tolerance'],
                               'accel_gain_sd': settings['accel_gain_sd'], 'chain': chain.source})


def _verdict_mesh_phase(candidates, verdict, null_eval):
    """The mesh phase of the verdict's candidate (its phases and teeth are relative to it), else the null's."""
    chosen = next((c for c in candidates if c.name == verdict.get('effect')), None)
    return chosen.nuisance['mesh_phase_rad'] if chosen is not None else null_eval.mesh_phase_rad


def _reported(hypothesis, own):
    """Parameters as reported: integers as int."""
    out = {}
    for p in hypothesis.free:
        v = own[p.name]
        out[p.name] = int(v) if p.kind == 'integer' else float(v)
    return out


def _explained(chi2_before, chi2_after, dof):
    """Share of the chi-square above its floor (= dof) that a hypothesis removes."""
    excess = chi2_before - dof
    if excess <= 0.0:
        return 0.0
    return float(min(max((chi2_before - chi2_after) / excess, -10.0), 1.0))


def _suspect_wheel_teeth(evaluation, comparison, n_teeth=2):
    """Wheel teeth to try for a local defect: where the DTE residual deviates most.

    Tooth ``j`` meshes from wheel angle ``j 2 pi / z2`` for about a contact
    ratio of tooth pitches, so both ``j`` and ``j - 1`` are tried for each of
    the ``n_teeth`` largest windows.
    """
    z2 = comparison.geometry.z2
    top = np.argsort(residual_map.wheel_tooth_energy(evaluation, comparison))[::-1][:n_teeth]
    return tuple(sorted({int(j) % z2 for t in top for j in (t, t - 1)}))


def _with_tooth_guesses(hypothesis, teeth):
    """The hypothesis with its wheel-tooth index swept over the suspect teeth only."""
    free = tuple(replace(p, guesses=teeth) if p.kind == 'integer' and 'wheel_tooth' in p.name else p
                 for p in hypothesis.free)
    return replace(hypothesis, free=free)


def _verdict(candidates, families, settings):
    """Decision from the evidence of the refined candidates and the residual's families."""
    eligible = [c for c in candidates if c.refined and c.eligible and c.delta_bic >= EVIDENCE_THRESHOLD]
    if eligible:
        best = max(eligible, key=lambda c: c.delta_bic)
        if best.kind == 'calibration':
            return {'kind': 'calibration_error', 'effect': best.name,
                    'text': 'calibration error: the bench values do not fit this run (delta BIC %.0f, no effect '
                            'does better); %s' % (best.delta_bic, 'calibrate on a healthy run of this bench '
                                                  '(gear-bench calibrate) and diagnose again' if not
                                                  settings['calibrated'] else 'the bench changed since its '
                                                  'calibration: recalibrate on a healthy run')}
        return {'kind': 'missing_effect', 'effect': best.name,
                'text': 'missing effect: %s (delta BIC %.0f for %d parameter(s); DTE RMS error %.3g -> %.3g m)' % (
                    best.name, best.delta_bic, best.n_parameters, best.error_before['dte_rms_m'],
                    best.error_after['dte_rms_m'])}
    above = [f for f in families if f['above_floor']]
    if not above:
        return {'kind': 'no_missing_effect', 'effect': None,
                'text': 'no missing effect found: no hypothesis earns its parameters and every order family '
                        'of the residual is at its floor'}
    return {'kind': 'unexplained', 'effect': None,
            'text': 'the residual is above its floor at %s, but no catalogue effect or recalibration explains '
                    'it with delta BIC >= %.0f' % (', '.join('%s (z %.1f)' % (f['family'], f['z_score'])
                                                             for f in above[:4]), EVIDENCE_THRESHOLD)}


def _jsonable(value):
    """numpy scalars -> Python numbers, recursively through dicts and lists."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _pointers(verdict, location, candidates):
    """The ``unexplained`` verdict with where the residual lies and what leaves such a trace."""
    tried = {c.name: 'tried: delta BIC %.0f, %.0f %% explained' % (c.delta_bic, 100 * c.explained_fraction)
             for c in candidates if c.kind == 'effect'}
    pointers = residual_map.hints(location, effects.registered(), tried)
    where = residual_map.describe(location)
    text = verdict['text']
    if where:
        text += '. Where: ' + '; '.join(where)
    if pointers:
        text += '. What leaves such a trace: ' + '; '.join(pointers)
    return dict(verdict, text=text, where=_jsonable(location), hints=pointers)


def _condition_row(comparison, base_eval, null_eval, i):
    seg = comparison.spans['full'][i]
    t = comparison.targets['full'][i]
    sig = t.measured
    noise_dte = math.sqrt(0.5 * sum(float(np.sum(t.noise['dte', s])) for s in ('pinion', 'wheel')))
    noise_acc = math.sqrt(0.5 * sum(float(np.sum(t.noise['accel', s])) for s in ('pinion', 'wheel')))
    return {'pinion_speed_rpm': seg.pinion_speed_rpm, 'input_torque_nm': seg.input_torque_nm,
            'start_s': seg.start_s, 'duration_s': seg.stop_s - seg.start_s,
            'n_pinion_revolutions': sig.n_revolutions('pinion'), 'n_wheel_revolutions': sig.n_revolutions('wheel'),
            'dte_rms_error_m': base_eval.rms_error('dte', i), 'dte_floor_m': noise_dte,
            'accel_rms_error_m_s2': base_eval.rms_error('accel', i), 'accel_floor_m_s2': noise_acc,
            'residual_to_floor_ratio': math.sqrt(null_eval.chi2_of(i) / null_eval.dof_of(i))}


def _format_value(name, value, sd):
    if value is None:
        return '%s = n/a' % name
    if sd is None:
        return '%s = %g' % (name, value)
    return '%s = %.4g +- %.2g' % (name, value, sd)


def _load_words(comparison, candidate, hypotheses):
    """How the evidence depends on load: the load scaling check, or the one-load caveat."""
    loads = sorted({round(s.input_torque_nm, 1) for s in comparison.spans['full']})
    hyp = next(h for h in hypotheses if h.name == candidate.name)
    if len(loads) < 2 or loads[-1] < 1.2 * loads[0]:
        if candidate.name in ('profile_error', 'recalibration') or hyp.load_scaling in ('none', 'linear'):
            return ('one load only: a load-independent (static, e.g. profile) error and a load-proportional '
                    '(stiffness) error at the mesh harmonics cannot be told apart; record a second load')
        return ''
    if candidate.model is None or hyp.load_scaling not in ('none', 'linear'):
        return ''
    return 'fitted jointly at %s N m: the model carries its load scaling (%r) through both loads' % (
        ' and '.join('%g' % v for v in loads), hyp.load_scaling)


def _evidence(candidate, hypotheses, comparison, null_eval):
    """The evidence for a candidate, in words."""
    c = candidate
    fitted = ', '.join(_format_value(k, v, c.uncertainty.get(k)) for k, v in c.parameters.items())
    if not c.refined:
        words = ['swept only (not among the best after the coarse sweep): %s' % fitted,
                 'delta BIC %.1f on the fit windows for %d parameter(s)' % (c.delta_bic, c.n_parameters)]
    else:
        words = ['fitted %s' % fitted,
                 'delta BIC %.1f for %d parameter(s) (%.0f %% of the residual above the floor removed); DTE RMS '
                 'error %.3g -> %.3g m, acceleration %.3g -> %.3g m/s^2' % (
                     c.delta_bic, c.n_parameters, 100 * c.explained_fraction, c.error_before['dte_rms_m'],
                     c.error_after['dte_rms_m'], c.error_before['accel_rms_m_s2'], c.error_after['accel_rms_m_s2'])]
        if not c.eligible:
            words.append('NOT a verdict: it raises compare\'s DTE or acceleration error on the whole bag')
    hyp = next(h for h in hypotheses if h.name == c.name)
    words.append('signature: %s%s' % (hyp.signature, '' if hyp.load_scaling is None else
                                      ' (load scaling: %s)' % hyp.load_scaling))
    load = _load_words(comparison, c, hypotheses)
    if load:
        words.append(load)
    return '; '.join(words)


def _words(comparison, null_eval, families, verdict, measurement):
    """Where the residual is (families), the floor, and the verdict."""
    lines = []
    for i, seg in enumerate(comparison.spans['full']):
        lines.append('%s: DTE RMS error %.3g m, acceleration %.3g m/s^2 (model with its nuisances fitted); '
                     'residual / floor %.2f' % (seg.label, null_eval.rms_error('dte', i),
                                                null_eval.rms_error('accel', i),
                                                math.sqrt(null_eval.chi2_of(i) / null_eval.dof_of(i))))
    above = [f for f in families if f['above_floor']]
    if above:
        lines.append('order families above the floor: ' + ', '.join(
            '%s (z %.1f)' % (f['family'], f['z_score']) for f in above[:6]))
    lines.append('mesh phase of the encoders\' zero: %.4f rad%s' % (
        null_eval.mesh_phase_rad, '' if measurement.dte_mean_known else
        ' (zeroed under load: the DTE mean is not known)'))
    lines.append(verdict['text'])
    return '\n'.join(lines)

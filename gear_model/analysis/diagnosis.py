"""Which physical effect is the model missing? Hypotheses fitted with the nuisances, ranked by evidence.

The last step, relative to a calibrated model (:mod:`gear_model.analysis.calibration`;
an uncalibrated model gets the documented priors and tolerances, and is
told to calibrate when that is what the bag shows).

1. **Comparison.** The bag against the model through its measurement chain
   (:class:`gear_model.analysis.residual.Comparison`: mesh phase of the encoders'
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
import multiprocessing
import os
import threading
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from gear_model import effects
from gear_model.analysis import residual_map
from gear_model.analysis.calibration import (CHAIN_FORMS, NUISANCE, PARAMETERS, apply_values, chain_form_parameters,
                                             free_parameters, settings_of)
from gear_model.analysis.fitting import CachedResidual, FreeParameter, choose_forms, refine, sweep
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError
from gear_model.analysis.residual import Comparison, family_chi2

__all__ = ['Hypothesis', 'Candidate', 'Diagnosis', 'diagnose', 'effect_hypotheses', 'recalibration_hypothesis',
           'signature_families', 'EVIDENCE_THRESHOLD', 'REFINED_HYPOTHESES', 'NUISANCE', 'FIT_WHEEL_REVOLUTIONS',
           'MATCH_SHARE', 'MOST_EXPLAINED', 'NUISANCE_LIMIT_SD']

#: delta BIC a hypothesis needs to be a verdict ("very strong" on Kass & Raftery's scale).
EVIDENCE_THRESHOLD = 10.0
#: Hypotheses refined by least squares after the coarse sweep (the best by swept cost).
REFINED_HYPOTHESES = 3
#: Bench values a recalibration refits (the identifiable ones of gear_model.analysis.calibration).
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
#: A hypothesis whose signature families hold this share of the null's excess is always refined,
#: from START_TURNS starts (its phases turned around the circle).
MATCH_SHARE = 0.5
START_TURNS = 4
#: A verdict explains at least this share of the excess in its signature families (in the sensor
#: that sees each order best); below FULLY_EXPLAINED the verdict states the remainder.
MOST_EXPLAINED = 0.5
FULLY_EXPLAINED = 0.9
#: A candidate that moves a nuisance further than this (prior sd) from the calibration is no verdict;
#: the fits search the nuisances within NUISANCE_BOUND_SD.
NUISANCE_LIMIT_SD = 3.0
NUISANCE_BOUND_SD = 5.0
#: Most processes a diagnosis runs its hypotheses on by default (this machine kind has 2 cores).
MAX_WORKERS = 2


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
    effect_cls : type or None
        The Effect subclass (effects only): its signature orders.
    """

    kind: str
    name: str
    free: tuple
    build: object
    signature: str = ''
    load_scaling: str = None
    effect_cls: object = None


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
    judged: dict = None

    @property
    def refined(self):
        return self.error_after is not None

    def to_json(self):
        """JSON-ready dict (keys of docs/diagnosis.md)."""
        j = self.judged or {}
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
            'signature_families': j.get('signature_families', []),
            'signature_share': round(float(j.get('signature_share', 0.0)), 4),
            'signature_explained_fraction': (round(float(j['signature_explained']), 4)
                                             if 'signature_explained' in j else None),
            'nuisance_shift_sd': _json_floats(j.get('nuisance_shift_sd') or {}),
            'forms': dict(j.get('forms') or {}),
        }


@dataclass(frozen=True)
class Diagnosis:
    """Outcome of :func:`diagnose`."""

    conditions: tuple
    candidates: tuple
    verdict: dict
    residual_to_floor_ratio: float
    families: tuple
    summary: str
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
            'verdict': self.verdict, 'summary': self.summary, 'warnings': list(self.warnings),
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
        if decl.form:
            kind = 'form'
        elif decl.integer:
            kind = 'integer'
        elif decl.unit == 'rad' and 'phase' in name:
            kind, lo, hi = 'phase', -math.pi, math.pi
        else:
            kind = 'continuous'
        log_scale = kind == 'continuous' and lo > 0 and hi / lo > 20
        names = [f'{name}[{i}]' for i in range(_vector_length(effect_cls))] if decl.max_length else [name]
        prior = {} if decl.prior is None else {'prior_centre': float(decl.prior[0]),
                                               'prior_sd': float(decl.prior[1]) if log_scale else
                                               float(decl.prior[0] * decl.prior[1])}
        for n in names:
            free.append(FreeParameter(name=n, unit=decl.unit, lower=float(lo), upper=float(hi), kind=kind,
                                      log_scale=log_scale, **prior))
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
            if p.kind in ('integer', 'form'):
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

        hypotheses.append(Hypothesis('effect', name, free + refit, build, cls.signature, cls.load_scaling, cls))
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
    """The comparison plus the nuisances and the open chain forms: residual functions of hypotheses."""

    def __init__(self, measurement, model, chain, settings, fit_wheel_revolutions):
        self.model = model
        self.settings = settings
        self.chain = chain
        self.comparison = Comparison(measurement, model, chain, settings['tolerance'], settings['accel_gain_sd'],
                                     settings['torque_covariance'], fit_wheel_revolutions,
                                     discrepancy=settings['discrepancy'])
        nuisance = [p for p in PARAMETERS if p.key in NUISANCE]
        self.nuisance = tuple(_within_prior(p) for p in free_parameters(model, chain, nuisance,
                                                                         prior_sd=settings['nuisance_sd']))
        self.forms = chain_form_parameters(chain, settings['open_forms'])

    def build(self, hypothesis, values):
        """``(model, chain)`` of a hypothesis with its values, the nuisances and the chain forms applied."""
        shared = {k: v for k, v in values.items() if k in NUISANCE or k in CHAIN_FORMS}
        own = {k: v for k, v in values.items() if k not in shared}
        model = hypothesis.build(self.model, own) if hypothesis is not None else self.model
        return apply_values(model, self.chain, shared, reference=self.model)

    def evaluate(self, hypothesis, values, span='full'):
        """The Evaluation of a hypothesis (None: the null) with ``values`` on a span."""
        return self.comparison.evaluate(*self.build(hypothesis, values), span=span)[0]

    def residual(self, hypothesis, span, fixed_nuisance=None):
        """CachedResidual of a hypothesis (None: the null) with the nuisances and chain forms, on a span.

        ``fixed_nuisance`` {key: value} holds the nuisances instead of fitting them.
        """
        own = hypothesis.free if hypothesis is not None else ()
        free = own + self.forms + (() if fixed_nuisance is not None else self.nuisance)
        base = self.comparison.evaluate(self.model, span=span)[0].vector

        def residual_of_values(values):
            values = dict(fixed_nuisance or {}, **values)
            try:
                r = self.evaluate(hypothesis, values, span).vector
            except (ParameterError, FloatingPointError, ValueError):
                return 10.0 * base
            return r if np.all(np.isfinite(r)) else 10.0 * base

        return CachedResidual(residual_of_values, free)

    def centres(self):
        """The nuisances at their prior centres (the calibration) and the chain's forms."""
        return dict({p.name: p.prior_centre for p in self.nuisance}, **{p.name: p.prior_centre for p in self.forms})

    def fit(self, hypothesis, starts):
        """Refine a hypothesis on the windows from each of ``starts``, its own parameters first (nuisances
        held at their prior centres), then from the best jointly with the nuisances, then a step on the
        whole bag; the forms are chosen before each step.

        The null (``hypothesis`` None) is fitted with a robust loss: when the model lacks an
        effect that leaves a residual many times the floor at a few orders, least squares
        would drag the nuisances far from their priors to shave that residual. For the same
        reason a hypothesis' own parameters are fitted first, the nuisances held.
        """
        n = 0
        loss = 'cauchy' if hypothesis is None else 'linear'
        held = self.held()
        start = dict(starts[0])
        if hypothesis is not None:
            own = self.residual(hypothesis, 'window', fixed_nuisance=held)
            fits = [refine(own, choose_forms(own, dict(s, **held)), max_nfev=REFINE_EVALUATIONS) for s in starts]
            start = dict(min(fits, key=lambda f: f.cost + f.prior_cost).values, **held)
            n += own.n_evaluations
        window = self.residual(hypothesis, 'window')
        fit_w = refine(window, choose_forms(window, start), max_nfev=REFINE_EVALUATIONS, loss=loss)
        full = self.residual(hypothesis, 'full')
        fit = refine(full, choose_forms(full, fit_w.values), max_nfev=2, loss=loss)
        return fit, n + window.n_evaluations + full.n_evaluations, start

    def held(self):
        """The nuisances at their prior centres (the calibration's values)."""
        return {p.name: p.prior_centre for p in self.nuisance}

    def fit_held(self, hypothesis, start):
        """A Gauss-Newton step on the whole bag from ``start`` (the windows' fit of the hypothesis' own
        parameters, :meth:`fit`) with the nuisances held at the calibration: ``(fit, replays)``."""
        held = self.held()
        full = self.residual(hypothesis, 'full', fixed_nuisance=held)
        own = {k: v for k, v in start.items() if k not in held}
        fit = refine(full, choose_forms(full, own), max_nfev=2)
        return replace(fit, values=dict(fit.values, **held)), full.n_evaluations


def _within_prior(parameter):
    """A nuisance searched within ``NUISANCE_BOUND_SD`` of its prior (never over a free range)."""
    c, sd = parameter.prior_centre, parameter.prior_sd
    lo, hi = c * math.exp(-NUISANCE_BOUND_SD * sd), c * math.exp(NUISANCE_BOUND_SD * sd)
    return replace(parameter, lower=max(parameter.lower, lo), upper=min(parameter.upper, hi))


#: compare's two errors: key -> the signal it is of.
_ERROR_SIGNALS = (('dte_rms_m', 'dte'), ('accel_rms_m_s2', 'accel'))


def _compared(targets, signal):
    """Indices of the conditions whose ``signal`` is compared (not a saturated accelerometer's)."""
    return [i for i, t in enumerate(targets) if signal != 'accel' or t.accel_used]


def _errors(evaluation, targets):
    """compare's figures of an evaluation: DTE and acceleration RMS errors, RMS over the conditions that
    compare the signal (no acceleration error when the accelerometer clips in every condition)."""
    out = {}
    for key, signal in _ERROR_SIGNALS:
        used = _compared(targets, signal)
        if used:
            out[key] = float(np.sqrt(np.mean([evaluation.rms_error(signal, i) ** 2 for i in used])))
    return out


def _floors(comparison):
    """The noise floors of compare's two errors, RMS over the same conditions as :func:`_errors`."""
    targets = comparison.targets['full']
    out = {}
    for key, signal in _ERROR_SIGNALS:
        used = _compared(targets, signal)
        if used:
            out[key] = math.sqrt(float(np.mean([0.5 * sum(float(np.sum(targets[i].noise[signal, s]))
                                                          for s in ('pinion', 'wheel')) for i in used])))
    return out


def _raised(before, after, floors):
    """compare's errors that grow measurably (by more than ERROR_SLACK plus FLOOR_SLACK x the floor)."""
    return [k for k in before if after[k] > before[k] * (1 + ERROR_SLACK) + FLOOR_SLACK * floors[k]]


def signature_families(effect_cls):
    """Labels of the order families (:func:`gear_model.analysis.residual.family_chi2`) an effect's signature lies in.

    ``('pinion_order', n)`` and ``('mesh_sideband', 'pinion', n)`` -> ``'pinion order n'`` (the family
    of the order and its sidebands), likewise for the wheel; ``('mesh_order', k)`` and a resonance
    (it amplifies the mesh harmonics near it) -> ``'mesh harmonics'``; ``('torque', 'loss')`` ->
    ``'torque balance'``.
    """
    out = []
    for entry in effect_cls.signature_orders:
        kind = entry[0]
        if kind in ('pinion_order', 'wheel_order'):
            label = '%s order %d' % (kind.split('_')[0], entry[1])
        elif kind == 'mesh_sideband':
            label = '%s order %d' % (entry[1], entry[2])
        elif kind == 'mesh_order':
            label = 'mesh harmonics' if entry[1] >= 1 else None
        elif kind == 'resonance':
            label = 'mesh harmonics'
        elif kind == 'torque' and entry[1] == 'loss':
            label = 'torque balance'
        else:
            label = None
        if label is not None and label not in out:
            out.append(label)
    return tuple(out)


def _excess(families, labels=None):
    """Sum of the chi-square above the degrees of freedom over families (``labels`` only, if given)."""
    return sum(max(f['chi2'] - f['dof'], 0.0) for f in families if labels is None or f['family'] in labels)


@dataclass(frozen=True)
class _Null:
    """The model with its nuisances fitted (and its chain forms chosen)."""

    values: dict
    evaluation: object
    cost: float
    n_data: int
    families: tuple

    @property
    def excess(self):
        return _excess(self.families)


def _fit_null(problem):
    fit = problem.fit(None, [problem.centres()])[0]
    values = {p.name: fit.values[p.name] for p in problem.nuisance + problem.forms}
    evaluation = problem.evaluate(None, values)
    return _Null(values=values, evaluation=evaluation, cost=fit.cost + fit.prior_cost, n_data=fit.n_data,
                 families=tuple(family_chi2(evaluation, problem.comparison)))


def _signature_share(hypothesis, null):
    """Share of the null's excess chi-square in the hypothesis' signature families."""
    labels = signature_families(hypothesis.effect_cls) if hypothesis.effect_cls is not None else ('mesh harmonics',)
    return _excess(null.families, labels) / null.excess if null.excess > 0 else 0.0


def _starts(hypothesis, values, n_turns):
    """Starting points of a refinement: the swept values, and every phase turned around the circle."""
    phases = [p for p in hypothesis.free if p.kind == 'phase']
    starts = [dict(values)]
    for k in range(1, n_turns if phases else 1):
        turned = dict(values)
        for p in phases:
            turned[p.name] = p.lower + (values[p.name] - p.lower + 2 * math.pi * k / n_turns) % (2 * math.pi)
        starts.append(turned)
    return starts


def diagnose(measurement, model, chain, hypotheses=None, fit_wheel_revolutions=FIT_WHEEL_REVOLUTIONS, workers=None):
    """Find the physical effect (or the calibration) the model is missing (module docstring).

    Parameters
    ----------
    measurement : gear_model.analysis.measurement.Measurement
        What the bench recorded (never ground truth).
    model : GearPairModel
        The model (calibrated: its ``calibration`` section sets the tolerances, priors and the
        bench's discrepancy floor).
    chain : gear_model.bench.chain.MeasurementChain
    hypotheses : sequence of Hypothesis, optional
        Default: :func:`effect_hypotheses` and :func:`recalibration_hypothesis`.
    fit_wheel_revolutions : int
    workers : int, optional
        Processes the sweeps and refinements run on (:func:`_workers`; the result does not depend on it).

    Returns
    -------
    Diagnosis
    """
    _check_fit_window(fit_wheel_revolutions)
    settings = settings_of(model)
    problem = _Problem(measurement, model, chain, settings, fit_wheel_revolutions)
    comparison = problem.comparison
    base_eval = comparison.evaluate(model)[0]
    null = _fit_null(problem)
    if hypotheses is None:
        hypotheses = effect_hypotheses(model) + [recalibration_hypothesis(model, chain)]
    candidates, replays = _candidates(problem, hypotheses, null, _errors(base_eval, comparison.targets['full']),
                                      _workers(workers))
    verdict = _verdict_of(candidates, null, comparison, settings)
    return _diagnosis(measurement, problem, base_eval, null, candidates, verdict, comparison.n_replays + replays)


def _check_fit_window(fit_wheel_revolutions):
    if isinstance(fit_wheel_revolutions, bool) or not isinstance(fit_wheel_revolutions, int) \
            or fit_wheel_revolutions < 2:
        raise ParameterError('fit_wheel_revolutions', fit_wheel_revolutions,
                             'an integer >= 2 (wheel revolutions per fit window, default %d)'
                             % FIT_WHEEL_REVOLUTIONS)


def _candidates(problem, hypotheses, null, before, workers):
    """Every hypothesis swept, the promising ones refined (in ``workers`` processes), each with its
    evidence: ``(candidates, replays run in the workers)``, refined first, by delta BIC."""
    comparison = problem.comparison
    swept, replays = _sweep(problem, hypotheses, null, workers)
    refined = _chosen_for_refinement(swept, null)
    judge = _Judge(problem, null, before, _floors(comparison))
    chosen = [item for item in swept if item[1].name in refined]
    results, forked = _in_workers(_refine_task, dict(judge=judge, chosen=chosen), len(chosen), workers)
    candidates = [c for c, _ in results] + [judge.swept(h, values, cost, n_sweep)
                                             for cost, h, values, n_sweep in swept if h.name not in refined]
    replays += sum(n for _, n in results) if forked else 0
    candidates.sort(key=lambda c: (not c.refined, -c.delta_bic))
    return [replace(c, evidence=_evidence(c, hypotheses, comparison)) for c in candidates], replays


def _verdict_of(candidates, null, comparison, settings):
    """The verdict, with pointers to where the residual sits when no candidate explains it."""
    verdict = _verdict(candidates, list(null.families), settings)
    if verdict['kind'] == 'unexplained':
        verdict = _pointers(verdict, residual_map.locate(null.evaluation, comparison, list(null.families)),
                            candidates)
    return verdict


def _diagnosis(measurement, problem, base_eval, null, candidates, verdict, n_simulations):
    """The :class:`Diagnosis` of the steps' results."""
    comparison, settings = problem.comparison, problem.settings
    families = list(null.families)
    conditions = tuple(_condition_row(comparison, base_eval, null.evaluation, i)
                       for i in range(len(comparison.spans['full'])))
    return Diagnosis(conditions=conditions, candidates=tuple(candidates), verdict=verdict,
                     residual_to_floor_ratio=null.evaluation.ratio, families=tuple(families),
                     summary=_summary(comparison, null.evaluation, families, verdict, measurement),
                     warnings=tuple(measurement.warnings) + tuple(comparison.warnings),
                     n_simulations=n_simulations,
                     mesh_phase_rad=_verdict_mesh_phase(candidates, verdict, null.evaluation),
                     settings={'calibrated': settings['calibrated'], 'tolerance': settings['tolerance'],
                               'accel_gain_sd': settings['accel_gain_sd'], 'chain': problem.chain.source,
                               'open_forms': list(settings['open_forms']),
                               'discrepancy_floor': bool(settings['discrepancy'])})


def _sweep(problem, hypotheses, null, workers):
    """Coarse sweep of every hypothesis on the fit windows, the nuisances at their prior centres (the
    null's fitted values may have been dragged by the effect the model lacks): ``([(cost, hypothesis,
    values, evaluations)], replays)``, cheapest first."""
    teeth = _suspect_wheel_teeth(null.evaluation, problem.comparison)
    hypotheses = [_with_tooth_guesses(h, teeth) for h in hypotheses]
    results, forked = _in_workers(_sweep_task, dict(problem=problem, hypotheses=hypotheses), len(hypotheses),
                                  workers)
    swept = sorted(((cost, h, values, n) for h, (cost, values, n, _) in zip(hypotheses, results)),
                   key=lambda item: item[0])
    return swept, sum(r[3] for r in results) if forked else 0


def _sweep_task(index):
    """Sweep of one hypothesis (in a worker): ``(cost, values, evaluations, replays)``."""
    problem, hypothesis = _TASK['problem'], _TASK['hypotheses'][index]
    centres = problem.centres()
    start = problem.comparison.n_replays
    residual = problem.residual(hypothesis, 'window', fixed_nuisance={p.name: p.prior_centre
                                                                       for p in problem.nuisance})
    values = dict(centres, **sweep(residual, centres))
    return residual.total_cost(values), values, residual.n_evaluations, problem.comparison.n_replays - start


def _refine_task(index):
    """Refinement of one chosen hypothesis (in a worker): ``(Candidate, replays)``."""
    judge = _TASK['judge']
    _, hypothesis, values, n_sweep = _TASK['chosen'][index]
    start = judge.problem.comparison.n_replays
    candidate = judge.refined(hypothesis, values, n_sweep)
    return candidate, judge.problem.comparison.n_replays - start


#: What a worker of :func:`_in_workers` reads (set before the pool forks, so nothing is pickled to it).
_TASK = {}


def _workers(requested=None):
    """Processes for the sweeps and refinements: ``requested``, else ``$GEAR_BENCH_WORKERS``, else the
    cores (at most ``MAX_WORKERS``)."""
    if requested is None:
        requested = os.environ.get('GEAR_BENCH_WORKERS') or min(MAX_WORKERS, os.cpu_count() or 1)
    try:
        n = int(requested)
    except (TypeError, ValueError):
        raise ParameterError('workers', requested, 'an integer >= 1 (GEAR_BENCH_WORKERS or workers=)') from None
    if n < 1:
        raise ParameterError('workers', requested, 'an integer >= 1 (GEAR_BENCH_WORKERS or workers=)')
    return n


def _in_workers(task, state, n_items, workers):
    """``([task(i) for i in range(n_items)], forked)``, on ``workers`` forked processes where that is safe.

    The hypotheses of a diagnosis are independent: each worker forks with ``state`` (the comparison,
    the hypotheses) in its memory and returns plain results. Serial with one worker, one item, in a
    daemonic process (a dask worker: a campaign runs bags in parallel instead) or when other threads
    run (a fork copies their locks, not the threads).
    """
    _TASK.clear()
    _TASK.update(state)
    try:
        if workers <= 1 or n_items < 2 or multiprocessing.current_process().daemon \
                or threading.active_count() > 1:
            return [task(i) for i in range(n_items)], False
        with ProcessPoolExecutor(max_workers=min(workers, n_items),
                                 mp_context=multiprocessing.get_context('fork')) as pool:
            return list(pool.map(task, range(n_items))), True
    finally:
        _TASK.clear()


def _matches(hypothesis, null):
    """True when the hypothesis' signature families hold ``MATCH_SHARE`` of the null's excess and one of
    them is above its floor (an effect there must not be missed however the sweep started)."""
    labels = _labels(hypothesis)
    return (hypothesis.kind == 'effect' and _signature_share(hypothesis, null) >= MATCH_SHARE
            and any(f['above_floor'] for f in null.families if f['family'] in labels))


def _chosen_for_refinement(swept, null):
    """Names of the hypotheses refined: the ``REFINED_HYPOTHESES`` cheapest after the sweep, and every
    one that matches the null's excess (:func:`_matches`)."""
    names = {h.name for _, h, _, _ in swept[:REFINED_HYPOTHESES]}
    names.update(h.name for _, h, _, _ in swept if _matches(h, null))
    return names


class _Judge:
    """Turns swept or refined hypotheses into Candidates, with the evidence the verdict weighs."""

    def __init__(self, problem, null, before, floors):
        self.problem, self.null, self.before, self.floors = problem, null, before, floors
        comparison = problem.comparison
        self.window_null_cost = problem.residual(None, 'window').total_cost(problem.centres())
        self.n_window = comparison.evaluate(problem.model, span='window')[0].dof

    def refined(self, hypothesis, values, n_sweep):
        """The refined Candidate of a hypothesis. When the joint fit drags a nuisance beyond
        ``NUISANCE_LIMIT_SD`` (a bench value re-tuned to absorb what the effect's form leaves), the fit
        with the nuisances held at the calibration is judged too, and is the candidate when it may
        be the verdict (it says so: ``judged['held_nuisances']``, the joint fit's shifts)."""
        problem = self.problem
        turns = START_TURNS if _matches(hypothesis, self.null) else 1
        fit, n_fit, start = problem.fit(hypothesis, _starts(hypothesis, values, turns))
        joint = self._candidate(hypothesis, fit, n_sweep + n_fit)
        shifts = joint.judged['nuisance_shift_sd']
        if joint.eligible or max(shifts.values(), default=0.0) <= NUISANCE_LIMIT_SD:
            return joint
        fit_h, n_held = problem.fit_held(hypothesis, start)
        held = self._candidate(hypothesis, fit_h, joint.n_replays + n_held, held_nuisances=shifts)
        return held if held.eligible else joint

    def _candidate(self, hypothesis, fit, n_replays, held_nuisances=None):
        """A refined hypothesis' Candidate from its fit on the whole bag, judged against the null."""
        problem, null = self.problem, self.null
        share = _signature_share(hypothesis, null)
        model, chain = problem.build(hypothesis, fit.values)
        after_eval = problem.comparison.evaluate(model, chain)[0]
        k = _n_parameters(hypothesis)
        delta_bic = null.cost - (fit.cost + fit.prior_cost) - k * math.log(null.n_data)
        after = _errors(after_eval, problem.comparison.targets['full'])
        families = family_chi2(after_eval, problem.comparison)
        labels = _labels(hypothesis)
        signature_null, signature_after = _excess(null.families, labels), _excess(families, labels)
        shifts = {p.name: abs(p.prior_residual(fit.values[p.name])) for p in problem.nuisance}
        judged = {
            'signature_families': list(labels),
            'signature_share': share,
            'signature_explained': (1.0 - signature_after / signature_null) if signature_null > 0 else 0.0,
            'signature_above_floor': any(f['above_floor'] for f in null.families if f['family'] in labels),
            'nuisance_shift_sd': shifts,
            'raised': _raised(self.before, after, self.floors),
            'remainder': self._remainder(model, chain, families, labels),
            'forms': {p.name: _form_value(p, fit.values[p.name]) for p in hypothesis.free + problem.forms
                      if p.kind == 'form'},
            'held_nuisances': held_nuisances,
        }
        own = {p.name: fit.values[p.name] for p in hypothesis.free}
        nuisance = {p.name: fit.values[p.name] for p in problem.nuisance}
        nuisance['mesh_phase_rad'] = after_eval.mesh_phase_rad  # the candidate's own: an effect at mesh orders moves it
        fitted = _with_chain(model, chain, judged['forms'])
        return Candidate(
            kind=hypothesis.kind, name=hypothesis.name, parameters=_reported(hypothesis, own),
            uncertainty=_with_bench_forms(_with_form_floor(fit.uncertainty, fit.values, hypothesis.free,
                                                           problem.settings['tolerance']['dte']),
                                          hypothesis, model, problem.comparison.spans['full'][0]),
            nuisance=nuisance,
            nuisance_uncertainty={p.name: fit.uncertainty.get(p.name) for p in problem.nuisance},
            error_before=self.before, error_after=after,
            explained_fraction=_explained(null.evaluation.chi2, after_eval.chi2, null.evaluation.dof),
            delta_bic=delta_bic, n_parameters=k, evidence='', eligible=_eligible(delta_bic, judged),
            n_replays=n_replays, model=fitted, judged=judged)

    def _remainder(self, model, chain, families, labels):
        """The candidate's remainder (:func:`_remainder`); the families it leaves untouched are judged with
        the counting floor on its own motion (:meth:`Comparison.counted_on`), which its effect changes."""
        remainder = _remainder(families, self.null.families, labels)
        if all(f['own'] for f in remainder):
            return remainder
        comparison = self.problem.comparison.counted_on(model, chain)
        counted = {f['family']: f for f in family_chi2(comparison.evaluate(model, chain)[0], comparison)}
        return [f for f in remainder if f['own']] + [dict(counted[f['family']], own=False) for f in remainder
                                                      if not f['own'] and counted[f['family']]['above_floor']]

    def swept(self, hypothesis, values, cost, n_sweep):
        problem = self.problem
        k = _n_parameters(hypothesis)
        own = {p.name: values[p.name] for p in hypothesis.free}
        return Candidate(
            kind=hypothesis.kind, name=hypothesis.name, parameters=_reported(hypothesis, own),
            uncertainty={p.name: None for p in hypothesis.free},
            nuisance=dict({p.name: values[p.name] for p in problem.nuisance},
                          mesh_phase_rad=self.null.evaluation.mesh_phase_rad),
            nuisance_uncertainty={p.name: None for p in problem.nuisance},
            error_before=self.before, error_after=None,
            explained_fraction=_explained(self.window_null_cost, cost, self.n_window),
            delta_bic=self.window_null_cost - cost - k * math.log(self.n_window), n_parameters=k, evidence='',
            eligible=False, n_replays=n_sweep, model=problem.build(hypothesis, values)[0],
            judged={'signature_families': list(_labels(hypothesis)),
                    'signature_share': _signature_share(hypothesis, self.null)})


#: A family above the floor after a candidate belongs to the candidate's remainder (its form differs) when it
#: is in its signature or the candidate removed at least this share of its excess; else it is another effect's.
OWN_REMAINDER_SHARE = 0.5


def _remainder(families, null_families, labels, most=4):
    """Families still above the floor after a candidate, each marked ``own`` (the candidate's remainder: in its
    signature, or mostly removed by it) or not (untouched by it: another effect's)."""
    before = {f['family']: max(f['chi2'] - f['dof'], 0.0) for f in null_families}
    out = []
    for f in (f for f in families if f['above_floor']):
        removed = 1.0 - max(f['chi2'] - f['dof'], 0.0) / before[f['family']] if before.get(f['family']) else 0.0
        out.append(dict(f, own=f['family'] in labels or removed >= OWN_REMAINDER_SHARE))
    return out[:most]


def _labels(hypothesis):
    return signature_families(hypothesis.effect_cls) if hypothesis.effect_cls is not None else ('mesh harmonics',)


def _n_parameters(hypothesis):
    """Fitted parameters of a hypothesis (a form is a choice, not a fitted value)."""
    return len([p for p in hypothesis.free if p.kind != 'form'])


def _form_value(parameter, value):
    """A form as reported: a chain form by its name, an effect's by its index."""
    return CHAIN_FORMS[parameter.name][int(value)] if parameter.name in CHAIN_FORMS else int(value)


def _with_chain(model, chain, forms):
    """The fitted model carrying its chain, the chain forms it chose marked determined in its calibration."""
    chosen = {k: v for k, v in forms.items() if k in CHAIN_FORMS}
    if not chosen:
        return model
    calibration = dict(model.calibration or {})
    calibration['forms'] = dict(calibration.get('forms') or {}, **{
        k: {'value': v, 'determined': True, 'why': 'chosen by the diagnosis that fitted this model'}
        for k, v in chosen.items()})
    return model.with_sensors(chain.to_dict(), calibration)


def _with_form_floor(uncertainty, values, free, tolerance):
    """The fit's 1-sigma of each parameter with the model's relative tolerance as its floor.

    The Gauss-Newton sd counts the noise only; the model's predictions are
    known to ``tolerance`` (relative: the calibration's remaining error of
    the DTE, at least 2 %), so a magnitude is known no better than that share
    of itself and a phase no better than ``tolerance`` rad. Measured on
    drawn benches at 300 and 750 rpm (2026-12-24): wheel runout e 0.8 % and a
    tooth's stiffness loss 1.3 % off the truth were reported with sd of
    0.2 %, 4-7 sd away. An index or a form keeps no sd; a parameter on its
    search bound keeps None.
    """
    out = {}
    for p in free:
        sd = uncertainty.get(p.name)
        if sd is not None and p.kind not in ('integer', 'form'):
            sd = max(sd, tolerance if p.kind == 'phase' else tolerance * abs(values[p.name]))
        out[p.name] = sd
    return out


def _with_bench_forms(uncertainty, hypothesis, model, segment):
    """The sd with the effect's :meth:`~gear_model.effects.base.Effect.form_uncertainty` added in
    quadrature: what forms of the bench the DAQ cannot tell apart leave open (e.g. where the speed
    loop closes, for a shaft mode's damping)."""
    if hypothesis.kind != 'effect':
        return uncertainty
    spec = model.build_spec(segment.input_torque_nm, segment.pinion_speed_rpm)
    out = dict(uncertainty)
    for name, form_sd in model.effect(hypothesis.name).form_uncertainty(spec).items():
        if out.get(name) is not None:
            out[name] = math.hypot(out[name], form_sd)
    return out


def _eligible(delta_bic, judged):
    """May this refined candidate be the verdict (docs/diagnosis.md, "Verdict")?"""
    return bool(delta_bic >= EVIDENCE_THRESHOLD and judged['signature_above_floor']
                and judged['signature_explained'] >= MOST_EXPLAINED
                and max(judged['nuisance_shift_sd'].values(), default=0.0) <= NUISANCE_LIMIT_SD)


def _explained(chi2_before, chi2_after, dof):
    """Share of the chi-square above its floor (= dof) that a hypothesis removes."""
    excess = chi2_before - dof
    if excess <= 0.0:
        return 0.0
    return float(min(max((chi2_before - chi2_after) / excess, -10.0), 1.0))


def _verdict_mesh_phase(candidates, verdict, null_eval):
    """The mesh phase of the verdict's candidate (its phases and teeth are relative to it), else the null's."""
    chosen = next((c for c in candidates if c.name == verdict.get('effect')), None)
    return chosen.nuisance['mesh_phase_rad'] if chosen is not None else null_eval.mesh_phase_rad


def _reported(hypothesis, own):
    """Parameters as reported: integers as int."""
    out = {}
    for p in hypothesis.free:
        v = own[p.name]
        out[p.name] = int(v) if p.kind in ('integer', 'form') else float(v)
    return out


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
    """Decision from the evidence of the refined candidates and the residual's families.

    The verdict is the eligible candidate (:func:`_eligible`: delta BIC, its signature above the
    floor and mostly explained in the sensor that sees each of its orders best, the nuisances
    within ``NUISANCE_LIMIT_SD`` of their priors) with the largest delta BIC. What it leaves is
    stated: the share of its signature's excess it explains, the families still above the floor,
    and compare's errors it raises (the bench's form of the effect differs from the model's).
    """
    eligible = [c for c in candidates if c.refined and c.eligible]
    if eligible:
        best = max(eligible, key=lambda c: c.delta_bic)
        remainder = _remainder_summary(best)
        if best.kind == 'calibration':
            return {'kind': 'calibration_error', 'effect': best.name,
                    'explained_fraction': best.judged['signature_explained'], 'remainder': remainder,
                    'text': 'calibration error: the bench values do not fit this run (delta BIC %.0f, no effect '
                            'does better); %s' % (best.delta_bic, 'calibrate on a healthy run of this bench '
                                                  '(gear-bench calibrate) and diagnose again' if not
                                                  settings['calibrated'] else 'the bench changed since its '
                                                  'calibration: recalibrate on a healthy run')}
        return {'kind': 'missing_effect', 'effect': best.name,
                'explained_fraction': best.judged['signature_explained'], 'remainder': remainder,
                'text': 'missing effect: %s (delta BIC %.0f for %d parameter(s); DTE RMS error %.3g -> %.3g m)%s' % (
                    best.name, best.delta_bic, best.n_parameters, best.error_before['dte_rms_m'],
                    best.error_after['dte_rms_m'], '; ' + '; '.join(remainder) if remainder else '')}
    above = [f for f in families if f['above_floor']]
    if not above:
        return {'kind': 'no_missing_effect', 'effect': None,
                'text': 'no missing effect found: no hypothesis earns its parameters and every order family '
                        'of the residual is at its floor'}
    return {'kind': 'unexplained', 'effect': None,
            'text': 'the residual is above its floor at %s, but no single catalogue effect or recalibration '
                    'mostly explains it' % ', '.join('%s (z %.1f)' % (f['family'], f['z_score']) for f in above[:4])}


_ERROR_NAMES = {'dte_rms_m': ('DTE', 'm'), 'accel_rms_m_s2': ('acceleration', 'm/s^2')}


def _remainder_summary(candidate):
    """What the verdict's candidate leaves: its share of its signature, the rest, the errors it raises."""
    judged = candidate.judged
    labels = judged['signature_families']
    words = []
    explained = judged['signature_explained']
    own_rest = [f for f in judged['remainder'] if f['own']]
    other = [f for f in judged['remainder'] if not f['own']]
    form = False
    if explained < FULLY_EXPLAINED or own_rest:
        words.append('it explains %.0f %% of the excess in its signature (%s); %s' % (
            100 * explained, ', '.join(labels), 'what it leaves stays at %s' % ', '.join(
                '%s (z %.1f)' % (f['family'], f['z_score']) for f in own_rest) if own_rest else
            'the rest is below the floor'))
        form = True
    for key in judged['raised']:
        name, unit = _ERROR_NAMES[key]
        words.append('it raises compare\'s %s error %.3g -> %.3g %s' % (
            name, candidate.error_before[key], candidate.error_after[key], unit))
        form = True
    if form:
        words.append('the bench\'s form of this effect differs from the model\'s (docs/effects.md, "Forms")')
    if other:
        words.append('also above the floor, untouched by it: %s (another effect: add this one (--write) and '
                     'diagnose again)' % ', '.join('%s (z %.1f)' % (f['family'], f['z_score']) for f in other))
    return words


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
            'accel_rms_error_m_s2': base_eval.rms_error('accel', i) if t.accel_used else None,
            'accel_floor_m_s2': noise_acc,
            'residual_to_floor_ratio': math.sqrt(null_eval.chi2_of(i) / null_eval.dof_of(i))}


def _format_value(name, value, sd):
    if value is None:
        return '%s = n/a' % name
    if sd is None:
        return '%s = %g' % (name, value)
    return '%s = %.4g +- %.2g' % (name, value, sd)


def _load_summary(comparison, candidate, hypotheses):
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


def _evidence(candidate, hypotheses, comparison):
    """The evidence for a candidate, in words."""
    c = candidate
    fitted = ', '.join(_format_value(k, v, c.uncertainty.get(k)) for k, v in c.parameters.items())
    if not c.refined:
        words = ['swept only (not among the best after the coarse sweep): %s' % fitted,
                 'delta BIC %.1f on the fit windows for %d parameter(s)' % (c.delta_bic, c.n_parameters)]
    else:
        words = ['fitted %s' % fitted,
                 'delta BIC %.1f for %d parameter(s) (%.0f %% of the residual above the floor removed); DTE RMS '
                 'error %.3g -> %.3g m, %s' % (
                     c.delta_bic, c.n_parameters, 100 * c.explained_fraction, c.error_before['dte_rms_m'],
                     c.error_after['dte_rms_m'], 'acceleration %.3g -> %.3g m/s^2' % (
                         c.error_before['accel_rms_m_s2'], c.error_after['accel_rms_m_s2'])
                     if 'accel_rms_m_s2' in c.error_before else 'acceleration not compared (saturated)')]
        j = c.judged
        words.append('%.0f %% of its signature\'s excess explained (%s, %.0f %% of the whole excess)' % (
            100 * j['signature_explained'], ', '.join(j['signature_families']), 100 * j['signature_share']))
        if j['forms']:
            words.append('forms: ' + ', '.join('%s = %s' % kv for kv in j['forms'].items()))
        if j.get('held_nuisances'):
            words.append('fitted with the nuisances held at the calibration: the joint fit dragged %s' % ', '.join(
                '%s %.1f sd' % kv for kv in j['held_nuisances'].items() if kv[1] > NUISANCE_LIMIT_SD))
        if not c.eligible:
            words.append('NOT a verdict: ' + _why_not(c))
    hyp = next(h for h in hypotheses if h.name == c.name)
    words.append('signature: %s%s' % (hyp.signature, '' if hyp.load_scaling is None else
                                      ' (load scaling: %s)' % hyp.load_scaling))
    load = _load_summary(comparison, c, hypotheses)
    if load:
        words.append(load)
    return '; '.join(words)


def _why_not(candidate):
    """Why a refined candidate is not eligible, in words (:func:`_eligible`)."""
    j = candidate.judged
    reasons = []
    if candidate.delta_bic < EVIDENCE_THRESHOLD:
        reasons.append('delta BIC below %.0f' % EVIDENCE_THRESHOLD)
    if not j['signature_above_floor']:
        reasons.append('its signature families are at their floor')
    elif j['signature_explained'] < MOST_EXPLAINED:
        reasons.append('it explains only %.0f %% of its signature\'s excess' % (100 * j['signature_explained']))
    if j['raised'] and j['signature_explained'] < MOST_EXPLAINED:
        # measured on bench D: a pinion runout fitted to a bag with a wheel runout leaks into the wheel
        # TSA at orders 1-2 and shaves 1 % of its huge residual, where the floor is 30x lower than at
        # pinion order 1: delta BIC > 0, and compare's DTE error up 34 %
        reasons.append('it raises compare\'s %s error, shaving a residual outside its signature' % ' and '.join(
            _ERROR_NAMES[k][0] for k in j['raised']))
    dragged = ['%s %.1f sd' % (k, v) for k, v in j['nuisance_shift_sd'].items() if v > NUISANCE_LIMIT_SD]
    if dragged:
        reasons.append('it drags the nuisances beyond %.0f sd of their priors (%s)' % (NUISANCE_LIMIT_SD,
                                                                                     ', '.join(dragged)))
    return '; '.join(reasons)


def _summary(comparison, null_eval, families, verdict, measurement):
    """Where the residual is (families), the floor, and the verdict."""
    lines = []
    for i, (seg, target) in enumerate(zip(comparison.spans['full'], comparison.targets['full'])):
        accel = 'acceleration %.3g m/s^2' % null_eval.rms_error('accel', i) if target.accel_used else \
            'acceleration not compared (saturated)'
        lines.append('%s: DTE RMS error %.3g m, %s (model with its nuisances fitted); residual / floor %.2f' % (
            seg.label, null_eval.rms_error('dte', i), accel, math.sqrt(null_eval.chi2_of(i) / null_eval.dof_of(i))))
    above = [f for f in families if f['above_floor']]
    if above:
        lines.append('order families above the floor: ' + ', '.join(
            '%s (z %.1f)' % (f['family'], f['z_score']) for f in above[:6]))
    lines.append('mesh phase of the encoders\' zero: %.4f rad%s' % (
        null_eval.mesh_phase_rad, '' if measurement.dte_mean_known else
        ' (zeroed under load: the DTE mean is not known)'))
    lines.append(verdict['text'])
    return '\n'.join(lines)

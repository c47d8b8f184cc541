"""Fitting parameters to a whitened residual: coarse sweep, bounded least squares, priors.

The fourth step, shared by calibration and diagnosis. A fit problem is a
function ``values -> whitened residual vector`` (one model replay per call,
:class:`CachedResidual` never replays the same values twice) and a tuple of
:class:`FreeParameter`. Each parameter has a search range and, optionally,
a Gaussian prior (an ASSUMED bench value's documented range, or a previous
calibration's estimate); the prior adds ``(T(v) - T(centre)) / sd`` to the
residual (``T`` = log for log-scale parameters), so that a value the data
cannot inform stays at its prior and says so (:meth:`Fit.identified`).

:func:`sweep` tries a few values of each parameter in turn; :func:`refine`
runs ``scipy.optimize.least_squares`` (trust region reflective) in
normalised coordinates and returns the Gauss-Newton covariance, scaled by
the reduced chi-square when that exceeds 1 (a residual above its floor
means the floor under-states the misfit).
"""
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ['FreeParameter', 'Fit', 'CachedResidual', 'sweep', 'choose_forms', 'refine', 'fit', 'IDENTIFIED_SD_RATIO']

#: A parameter with a prior counts as identified when the data shrink its sd below this share of the prior's.
IDENTIFIED_SD_RATIO = 0.5


@dataclass(frozen=True)
class FreeParameter:
    """One fitted parameter.

    Attributes
    ----------
    name : str
        With its unit suffix (``eccentricity_m``).
    unit : str
    lower, upper : float
        Search range (physical units).
    kind : str
        ``'continuous'``, ``'phase'`` (periodic, 2 pi), ``'integer'`` (an index, e.g. a
        tooth) or ``'form'`` (which of an effect's forms, an index: the sweep runs for
        each choice, the least squares holds it).
    log_scale : bool
        Fit ``log(value)`` (ranges spanning a factor or decades).
    guesses : tuple
        Values the coarse sweep tries instead of its default grid.
    prior_centre : float or None
        Centre of a Gaussian prior (physical units).
    prior_sd : float or None
        Its standard deviation, of ``log(value)`` for log-scale parameters.
    profiled : bool
        A form chosen at every point the sweep tries (its choices change only how a
        replay is compared, e.g. a chain form: no replay), not swept as a product.
    """

    name: str
    unit: str
    lower: float
    upper: float
    kind: str = 'continuous'
    log_scale: bool = False
    guesses: tuple = ()
    prior_centre: float = None
    prior_sd: float = None
    profiled: bool = False

    def _t(self, value):
        return math.log(value) if self.log_scale else float(value)

    def grid(self):
        """Starting values of the coarse sweep, physical units: integers over their values (at most
        64), phases over 6, others over 5 levels (5 per decade on a log axis over a decade)."""
        if self.guesses:
            return np.asarray(self.guesses, dtype=float)
        if self.kind in ('integer', 'form'):
            values = np.arange(math.ceil(self.lower), math.floor(self.upper) + 1)
            if values.size > 64:
                values = np.unique(np.linspace(values[0], values[-1], 64).round())
            return values.astype(float)
        if self.kind == 'phase':
            return np.linspace(self.lower, self.lower + 2 * np.pi, 6, endpoint=False)
        # 5 levels, 5 per decade on a log axis spanning decades (a resonance must not fall between two)
        levels = 5 if not self.log_scale else max(5, int(math.ceil(5.0 * math.log10(self.upper / self.lower))))
        return np.array([self.from_unit(f) for f in (np.arange(levels) + 0.5) / levels])

    def to_unit(self, value):
        """Physical value -> normalised fit coordinate (0..1 over the range)."""
        return (self._t(value) - self._t(self.lower)) / (self._t(self.upper) - self._t(self.lower))

    def from_unit(self, u):
        """Normalised fit coordinate -> physical value."""
        t = self._t(self.lower) + u * (self._t(self.upper) - self._t(self.lower))
        return math.exp(t) if self.log_scale else t

    def prior_residual(self, value):
        """``(T(value) - T(centre)) / sd``, or None without a prior."""
        if self.prior_sd is None:
            return None
        return (self._t(value) - self._t(self.prior_centre)) / self.prior_sd

    def start(self):
        """Where a fit starts without a guess: the prior centre, else mid-range (a phase at its lower end)."""
        if self.prior_centre is not None:
            return float(self.prior_centre)
        if self.kind == 'phase':
            return self.lower
        value = self.from_unit(0.5)
        return int(round(value)) if self.kind in ('integer', 'form') else value


@dataclass(frozen=True)
class Fit:
    """A fitted parameter set.

    Attributes
    ----------
    values : dict
        name -> fitted value (physical units).
    uncertainty : dict
        name -> 1-sigma (physical units), None where not estimated (integers).
    correlation : dict
        (name, name) -> correlation coefficient of the smooth parameters.
    cost : float
        ``sum(r**2)`` of the data residual at the fit (prior terms excluded).
    prior_cost : float
        ``sum`` of the squared prior terms.
    n_data : int
        Length of the data residual.
    n_evaluations : int
        Residual evaluations (model replays) used.
    sd_ratio : dict
        name -> posterior sd / prior sd (parameters with a prior).
    """

    values: dict
    uncertainty: dict
    correlation: dict
    cost: float
    prior_cost: float
    n_data: int
    n_evaluations: int
    sd_ratio: dict

    def identified(self, name):
        """False when the data leave a prior-bound parameter near its prior (sd ratio >= 0.5)."""
        ratio = self.sd_ratio.get(name)
        return ratio is None or ratio < IDENTIFIED_SD_RATIO


class CachedResidual:
    """A residual function with memory: ``{name: value} -> (data cost, data vector)``.

    Counts the evaluations; the same values are never evaluated twice.
    """

    def __init__(self, residual_of_values, free):
        self.residual_of_values = residual_of_values
        self.free = tuple(free)
        self.n_evaluations = 0
        self._cache = {}

    def __call__(self, values):
        key = tuple(round(float(values[p.name]), 12) for p in self.free)
        if key not in self._cache:
            r = np.asarray(self.residual_of_values(values), dtype=float)
            self.n_evaluations += 1
            self._cache[key] = (float(r @ r), r)
        return self._cache[key]

    def total_cost(self, values):
        """Data cost plus the priors' cost."""
        prior = [p.prior_residual(values[p.name]) for p in self.free]
        return self(values)[0] + sum(x * x for x in prior if x is not None)


def sweep(residual, start=None):
    """Coarse coordinate sweep: integers over their values, phases over 6, others over 5 levels.

    Each parameter's best value is kept before the next one is swept
    (integers first, then phases, then the rest). With form parameters the
    sweep runs once for every combination of their choices and keeps the
    cheapest: which form fits can only be judged at amplitudes swept for it;
    a ``profiled`` form is chosen at every point tried instead.

    Parameters
    ----------
    residual : CachedResidual
    start : dict, optional
        Starting values (default :meth:`FreeParameter.start`).

    Returns
    -------
    dict
    """
    values = dict(start or {})
    for p in residual.free:
        values.setdefault(p.name, p.start())
        if p.kind in ('integer', 'form'):
            values[p.name] = int(round(values[p.name]))
    forms = [p for p in residual.free if p.kind == 'form' and not p.profiled]
    trials = []
    for choice in itertools.product(*[p.grid() for p in forms]):
        trial = _sweep_values(residual, dict(values, **{p.name: int(g) for p, g in zip(forms, choice)}))
        trials.append((residual.total_cost(trial), trial))
    return min(trials, key=lambda t: t[0])[1]


def _sweep_values(residual, values):
    """One coordinate sweep of the parameters that are not forms, from ``values``."""
    profiled = [p for p in residual.free if p.kind == 'form' and p.profiled]
    values = _with_profiled(residual, values, profiled)
    for kind in ('integer', 'phase', 'continuous'):
        for p in (q for q in residual.free if q.kind == kind):
            trials = []
            for g in p.grid():
                trial = _with_profiled(residual, dict(values, **{p.name: int(g) if kind == 'integer' else float(g)}),
                                       profiled)
                trials.append((residual.total_cost(trial), trial))
            values = min(trials, key=lambda t: t[0])[1]
    return values


def _with_profiled(residual, values, profiled):
    """``values`` with each profiled form at its best choice."""
    for p in profiled:
        values = min((dict(values, **{p.name: int(g)}) for g in p.grid()), key=residual.total_cost)
    return values


def choose_forms(residual, values):
    """``values`` with each form parameter of ``residual`` set to its best choice (the others held).

    A form is a discrete choice the least squares cannot move: it is chosen
    before each refinement, at values that already fit (no replay where the
    form only changes how the replay is compared, e.g. a chain form).
    """
    values = dict(values)
    for p in (q for q in residual.free if q.kind == 'form'):
        trials = [dict(values, **{p.name: int(g)}) for g in p.grid()]
        values = min(trials, key=residual.total_cost)
    return values


def refine(residual, values, max_nfev=20, diff_step=0.005, loss='linear'):
    """Bounded least squares from ``values`` on the smooth parameters (integers and forms fixed).

    Parameters
    ----------
    residual : CachedResidual
    values : dict
        Starting values.
    max_nfev : int
        Residual evaluations of ``least_squares`` (each costs 1 + n_parameters replays
        for the finite-difference Jacobian).
    diff_step : float
        Finite-difference step, as a share of each parameter's range.
    loss : str
        ``least_squares`` loss: ``'linear'`` (least squares), or ``'cauchy'`` (robust: a few
        residuals far above the rest - an effect the model lacks - do not drive the fit;
        ``f_scale`` 3, i.e. 3 sigma). The reported cost is the plain chi-square either way.

    Returns
    -------
    Fit
    """
    values = dict(values)
    smooth = [p for p in residual.free if p.kind not in ('integer', 'form')]
    if not smooth:
        cost, r = residual(values)
        return Fit(values, {p.name: None for p in residual.free}, {}, cost, 0.0, r.size,
                   residual.n_evaluations, {})

    def to_values(u):
        vals = dict(values)
        for p, ui in zip(smooth, u):
            vals[p.name] = p.lower + (ui - 1.0) * 2 * np.pi if p.kind == 'phase' else p.from_unit(ui)
        return vals

    def stacked(u):
        vals = to_values(u)
        prior = [p.prior_residual(vals[p.name]) for p in smooth]
        return np.concatenate([residual(vals)[1], [x for x in prior if x is not None]])

    # a phase's coordinate is 1 + turns from its lower end: never 0, where the relative
    # finite-difference step of least_squares would vanish
    u0 = np.array([1.0 + (values[p.name] - p.lower) / (2 * np.pi) if p.kind == 'phase'
                   else float(np.clip(p.to_unit(values[p.name]), 0.0, 1.0)) for p in smooth])
    lower = np.array([-np.inf if p.kind == 'phase' else 0.0 for p in smooth])
    upper = np.array([np.inf if p.kind == 'phase' else 1.0 for p in smooth])
    sol = least_squares(stacked, u0, bounds=(lower, upper), diff_step=diff_step, x_scale=1.0,
                        ftol=1e-4, xtol=1e-4, max_nfev=max_nfev, method='trf', loss=loss, f_scale=3.0)
    values = to_values(sol.x)
    for p in smooth:
        if p.kind == 'phase':
            values[p.name] = p.lower + float(np.mod(values[p.name] - p.lower, 2 * np.pi))
    cost, r = residual(values)
    prior_cost = float(np.sum(sol.fun[r.size:] ** 2))
    k = len(smooth)
    scale = max(1.0, cost / max(r.size - k, 1))
    cov_u = _covariance(sol.jac, sol.active_mask != 0) * scale
    sd_u = np.sqrt(np.clip(np.diag(cov_u), 0.0, None))
    uncertainty = {p.name: None for p in residual.free}
    sd_ratio, correlation = {}, {}
    for i, p in enumerate(smooth):
        if not np.isfinite(sd_u[i]):
            # on its search bound: the data push it beyond; no Gauss-Newton sd (None), not identified
            if p.prior_sd is not None:
                sd_ratio[p.name] = 1.0
            continue
        if p.kind == 'phase':
            uncertainty[p.name] = sd_u[i] * 2 * np.pi
            continue
        span = (p._t(p.upper) - p._t(p.lower))
        sd_t = sd_u[i] * span                       # sd of T(value)
        uncertainty[p.name] = values[p.name] * sd_t if p.log_scale else sd_t
        if p.prior_sd is not None:
            sd_ratio[p.name] = float(sd_t / p.prior_sd)
    for i, p in enumerate(smooth):
        for j, q in enumerate(smooth):
            denom = sd_u[i] * sd_u[j]
            correlation[p.name, q.name] = float(cov_u[i, j] / denom) if denom > 0 and np.isfinite(denom) else 0.0
    return Fit(values, uncertainty, correlation, cost, prior_cost, r.size, residual.n_evaluations, sd_ratio)


def _covariance(jac, at_bound):
    """Gauss-Newton covariance ``(J^T J)^-1`` of the parameters off their bounds (the rows of the
    priors included); a parameter on a bound, or one the data do not inform, gets an infinite
    variance and no correlation."""
    k = jac.shape[1]
    cov = np.full((k, k), np.nan)
    cov[np.diag_indices(k)] = np.inf
    free = np.flatnonzero(~np.asarray(at_bound, dtype=bool))
    if free.size:
        try:
            sub = np.linalg.inv(jac[:, free].T @ jac[:, free])
        except np.linalg.LinAlgError:
            return cov
        cov[np.ix_(free, free)] = sub
    return cov


def fit(residual_of_values, free, start=None, max_nfev=20, diff_step=0.005):
    """:func:`sweep` then :func:`refine` one parameter set.

    Parameters
    ----------
    residual_of_values : callable
        ``{name: value} -> whitened residual vector`` (prior terms are added here).
    free : sequence of FreeParameter
    start : dict, optional

    Returns
    -------
    Fit
    """
    residual = CachedResidual(residual_of_values, free)
    return refine(residual, sweep(residual, start), max_nfev, diff_step)

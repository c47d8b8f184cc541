"""Model vs measurement in the order domain: the whitened residual, per-bag nuisance profiled.

The third step of a comparison. For each condition, the measured signature
``X`` (:mod:`gear_model.analysis.signature`) and the model's ``P`` (a replay's
signature) give one complex residual per order::

    r_n = X_n - exp(i phi_n) P_n                    DTE
    r_n = X_n - a exp(i phi_n) H(f_n) P_n           acceleration

``H`` is the measurement chain's accelerometer path (gain, mount mode),
``phi_n = n s`` for pinion orders and ``phi_m = m (s z1/z2 + Delta)`` for
wheel orders, with ``Delta = (mean measured DTE - mean model DTE) / rb2``
(the replay holds the pinion on the encoder angle; the wheel follows through
the mesh, so its frame is off by the DTE's offset).

Two nuisances every bag has are profiled out at each evaluation (the caller
never fits them), on the mesh harmonics (pinion orders ``k z1``) alone, so
that an effect at shaft orders, whose phases are its own parameters, cannot
pull them:

* ``s``, the **mesh phase** of the encoders' zero: where the teeth were
  when the encoders were zeroed is not known (a recording started under
  load, another bench's zero), so the model's mesh pattern may sit anywhere
  within one pinion tooth pitch of the measured one; one ``s`` per bag, on
  ``[-pi/z1, pi/z1)`` (a grid, then a bounded scalar search).
* ``a``, the accelerometer path gain relative to the chain's, with a
  Gaussian prior ``(1, accel_gain_sd)``: closed form for each ``s``
  (``accel_gain_sd = 0`` keeps the chain's gain).

Each complex residual is divided by its standard deviation
``sigma_n^2 = noise_n + (tau |P0_n|)^2 + D_f`` (measured noise,
:func:`gear_model.analysis.signature.noise_floor`; the model's tolerance ``tau``
relative to the *base* model's DTE ``P0``, or to the measured acceleration
(whose path gain is known only after a calibration); and the bench's
*discrepancy floor* ``D_f`` of the order's family: what the calibrated model
left on a healthy run of this bench, an error of form that no value fits,
:func:`discrepancy_floor`), fixed for a problem so that every candidate is
weighed alike; real and imaginary parts become two entries of the residual
vector. A torque-balance entry per condition adds
``(L_measured - L_model) / sigma_T``, ``L`` the input torque minus the output
torque referred to the input (friction loss), ``sigma_T^2`` the torque meters'
variance plus the bench's discrepancy of the loss (:data:`TORQUE_BALANCE`). When the model is right,
``sum(r^2)`` is a chi-square with ``dof = len(r)`` degrees of freedom.

A condition whose accelerometer clipped (samples on the DAQ's rails,
:func:`gear_model.analysis.measurement.rail_mask`) is compared on its DTE and
torque alone: a clipped peak spreads its power over every order, which no
model value explains (its acceleration entries weigh 0 and count no degrees
of freedom).
"""
import copy
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize_scalar

from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError
from gear_model.analysis.measurement import SATURATION_LIMIT, why_no_condition
from gear_model.analysis.replay import replay
from gear_model.analysis.signature import (BLOCKS, integration_floor, measured_signature, model_signature, noise_floor,
                                           quantization_floor)

__all__ = ['ConditionTarget', 'Evaluation', 'Residual', 'Comparison', 'loss_torque_sd_nm', 'PHASE_GRID_POINTS',
           'TORQUE_KEYS', 'TORQUE_PRIOR_SD', 'MIN_TORQUE_SD_NM', 'FAMILY_Z_LIMIT', 'FAMILY_RATIO_LIMIT',
           'order_terms', 'family_row', 'alias_families', 'ALIAS_MULTIPLES', 'ALIAS_ORDER_TOLERANCE',
           'order_family', 'family_chi2', 'discrepancy_floor', 'discrepancy_variances', 'DISCREPANCY_BAND_PER_TOOTH',
           'TORQUE_BALANCE']

#: The discrepancy floor's key of the torque balance (family 0: one loss per condition) [(N m)^2].
TORQUE_BALANCE = ('torque', 'balance')

#: Points of the mesh-phase grid over one pinion tooth pitch (before the scalar search).
PHASE_GRID_POINTS = 48


@dataclass(frozen=True)
class ConditionTarget:
    """What one condition (or a window of it) measured: signature, noise, torques.

    Attributes
    ----------
    segment : gear_model.analysis.measurement.Segment
        The span compared.
    measured : gear_model.analysis.signature.Signature
    noise : dict
        (signal, shaft) -> noise variance per order of ``measured`` (the larger
        of the measured noise and the encoders' counting error).
    input_torque_nm, output_torque_nm : float
        Means of the measured (raw) torque channels over the span [N m].
    torque_sd_nm : float
        Standard deviation of the loss torque from the torque meters' calibration [N m].
    accel_saturation : float
        Fraction of the condition's accelerometer samples on the DAQ's rails; above
        :data:`gear_model.analysis.measurement.SATURATION_LIMIT` its acceleration is
        not compared (``accel_used``).
    """

    segment: object
    measured: object
    noise: dict
    input_torque_nm: float
    output_torque_nm: float
    torque_sd_nm: float
    accel_saturation: float = 0.0

    @property
    def accel_used(self):
        """False when the accelerometer clipped in this condition (its spectra are left out)."""
        return self.accel_saturation <= SATURATION_LIMIT

    def loss_torque_nm(self, chain, z1, z2):
        """Measured loss: chain-corrected input torque minus output torque x z1/z2 [N m]."""
        t_in, t_out = chain.true_torques(self.input_torque_nm, self.output_torque_nm)
        return float(t_in - t_out * z1 / z2)


@dataclass(frozen=True)
class Evaluation:
    """A model's residual against the measurement, nuisances profiled.

    Attributes
    ----------
    vector : ndarray
        Whitened residual (real, imaginary parts per order; torque entries last).
    chi2 : float
        ``sum(vector**2)``.
    dof : int
        ``len(vector)``.
    chi2_blocks : dict
        ``(condition index, signal, shaft)`` and ``(condition index, 'torque', '')`` -> chi-square part.
    mesh_phase_rad : float
        Profiled mesh phase ``s`` [rad of pinion angle].
    accel_gain_scale : float
        Profiled accelerometer gain relative to the chain's [-].
    accel_gain_scale_sd : float
        Its 1-sigma (curvature of the chi-square) [-].
    aligned : tuple of dict
        Per condition, ``(signal, shaft)`` -> the model's spectrum as compared
        (phase, path and gain applied).
    residual : tuple of dict
        Per condition, ``(signal, shaft)`` -> complex residual ``X - aligned``.
    loss_torque_nm : tuple
        Model loss torque per condition [N m].
    dof_blocks : dict
        Degrees of freedom of each part of ``chi2_blocks``.
    input_torque_resolved : bool
        The model predicts the input torque at the shaft orders (a compliant input shaft,
        :attr:`gear_model.analysis.replay.Replay.input_torque_resolved`).
    """

    vector: np.ndarray
    chi2: float
    dof: int
    chi2_blocks: dict
    mesh_phase_rad: float
    accel_gain_scale: float
    accel_gain_scale_sd: float
    aligned: tuple
    residual: tuple
    loss_torque_nm: tuple
    dof_blocks: dict
    input_torque_resolved: bool = True

    @property
    def ratio(self):
        """Whitened residual RMS relative to the floor (1 = at the floor)."""
        return math.sqrt(self.chi2 / self.dof)

    def rms_error(self, signal, index):
        """Synchronous RMS of the residual of ``signal`` in condition ``index`` (both shafts)."""
        r = self.residual[index]
        return math.sqrt(0.5 * sum(float(np.sum(np.abs(r[signal, s]) ** 2)) for s in ('pinion', 'wheel')))

    def chi2_of(self, index=None, signal=None):
        """Chi-square part of one condition and/or signal ('dte', 'accel', 'torque')."""
        return float(sum(v for (i, sig, _), v in self.chi2_blocks.items()
                         if (index is None or i == index) and (signal is None or sig == signal)))

    def dof_of(self, index=None, signal=None):
        """Degrees of freedom of the same selection as :meth:`chi2_of`."""
        return int(sum(n for (i, sig, _), n in self.dof_blocks.items()
                       if (index is None or i == index) and (signal is None or sig == signal)))


class Residual:
    """Whitened residual of model signatures against a set of measured conditions.

    Parameters
    ----------
    targets : sequence of ConditionTarget
    geometry : gear_model.physics.geometry.GearGeometry
    chain : gear_model.bench.chain.MeasurementChain
        The base chain (sets the tolerance weights of the acceleration).
    sample_rate_hz : float
    base : sequence of (Signature, float)
        The base model's signature and mean DTE per condition (sets the
        tolerance weights, fixed for the problem).
    tolerance : dict
        ``{'dte': tau, 'accel': tau}``: the model's relative uncertainty.
    accel_gain_sd : float
        Prior standard deviation of the profiled accelerometer gain scale (0: not profiled).
    discrepancy : dict, optional
        The bench's discrepancy floor, ``{(signal, shaft): {family: variance per order}}``
        (:func:`discrepancy_floor`; physical units: m^2, (m/s^2)^2), and of the loss torque,
        ``{TORQUE_BALANCE: {0: variance}}`` [(N m)^2].
    """

    def __init__(self, targets, geometry, chain, sample_rate_hz, base, tolerance, accel_gain_sd, discrepancy=None):
        self.targets = tuple(targets)
        self.geometry = geometry
        self.chain = chain
        self.sample_rate_hz = float(sample_rate_hz)
        self.tolerance = dict(tolerance)
        self.accel_gain_sd = float(accel_gain_sd)
        self.discrepancy = discrepancy or {}
        z1, z2 = geometry.z1, geometry.z2
        half_pitch = math.pi / z1
        self._grid = np.linspace(-half_pitch, half_pitch, PHASE_GRID_POINTS, endpoint=False)
        self._bounds = (-half_pitch, half_pitch)
        self.weights, self._orders = [], []
        for i, (t, (sig0, _)) in enumerate(zip(self.targets, base)):
            weight = {}
            for signal, shaft in BLOCKS:
                # the tolerance scales with the base model's DTE, and with the measured acceleration and
                # torque (the base chain's path gain may be 10x off before a calibration; a rigid model
                # predicts no torque at the mesh harmonics, where a compliant input shaft puts it)
                p0 = np.abs(sig0.spectra[signal, shaft] if signal == 'dte' else t.measured.spectra[signal, shaft])
                floor = self.discrepancy_of(signal, shaft, t.measured.orders[shaft])
                if signal == 'accel' and shaft == 'pinion':
                    floor = floor + self._folded(t) * np.abs(t.measured.spectra[signal, shaft]) ** 2
                # 2 / sigma^2: the real and the imaginary part each have variance sigma^2 / 2
                weight[signal, shaft] = 2.0 / (t.noise[signal, shaft] + (self.tolerance[signal] * p0) ** 2 + floor)
                if signal == 'accel' and not t.accel_used:
                    weight[signal, shaft] = np.zeros_like(weight[signal, shaft])
            self.weights.append(weight)
            self._orders.append(t.measured.orders)
        self._z_ratio = z1 / z2

    def _folded(self, target):
        """1 at the pinion orders where a DAQ without anti-aliasing folds mesh harmonics
        (:func:`alias_families`), else 0: their acceleration is not judged (its measured power is
        added to the floor)."""
        f_p = target.measured.dte.pinion_frequency_hz
        families = alias_families(self.sample_rate_hz / f_p, self.geometry.z1)
        z = self.geometry.z1
        return np.array([1.0 if order_family(n, z) in families else 0.0 for n in target.measured.orders['pinion']])

    def discrepancy_of(self, signal, shaft, orders):
        """The discrepancy floor at ``orders`` of one block (0 where none is known)."""
        table = self.discrepancy.get((signal, shaft))
        if not table:
            return np.zeros(len(orders))
        z = self.geometry.z1 if shaft == 'pinion' else self.geometry.z2
        return np.array([table.get(order_family(n, z), 0.0) for n in orders])

    def path(self, chain, index, signal, shaft):
        """The chain's response at the orders of one block (1 for the DTE)."""
        f = self.targets[index].measured.frequencies_hz(shaft)
        if signal == 'accel':
            return chain.accel_response(f, self.sample_rate_hz)
        if signal == 'torque':
            return chain.torque_response(f, self.sample_rate_hz)
        return np.ones(f.size)

    def _phases(self, index, shaft, s, delta):
        n = self._orders[index][shaft]
        return np.exp(1j * n * (s if shaft == 'pinion' else s * self._z_ratio + delta))

    def evaluate(self, signatures, dte_means, losses, chain=None):
        """The residual of a model given its signature, mean DTE and loss torque per condition.

        Parameters
        ----------
        signatures : sequence of Signature
            The model's, one per target (same spans as the measured ones).
        dte_means : sequence of float
            The model's mean DTE per condition [m].
        losses : sequence of float
            The model's loss torque per condition [N m].
        chain : MeasurementChain, optional
            The chain to compare through (default: the base chain).

        Returns
        -------
        Evaluation
        """
        chain = chain or self.chain
        rb2 = self.geometry.rb2
        terms = []
        for i, (t, sig, mean) in enumerate(zip(self.targets, signatures, dte_means)):
            delta = (t.measured.dte_mean_m - mean) / rb2
            for signal, shaft in BLOCKS:
                x = t.measured.spectra[signal, shaft]
                p = self.path(chain, i, signal, shaft) * sig.spectra[
                    chain.accel_source if signal == 'accel' else signal, shaft]
                terms.append((i, signal, shaft, x, p, self.weights[i][signal, shaft], delta))

        # the nuisances are set by the mesh harmonics alone (pinion orders k z1): an effect at shaft
        # orders has phases of its own, and must not pull the mesh phase to fit them
        mesh = [(i, signal, shaft, x[m], p[m], w[m], delta, self._orders[i][shaft][m])
                for i, signal, shaft, x, p, w, delta in terms if shaft == 'pinion' and signal != 'torque'
                for m in [self._orders[i][shaft] % self.geometry.z1 == 0]]

        def profile(s):
            """(chi-square of the mesh harmonics at mesh phase s, profiled accel gain scale, its sd)."""
            chi_dte, a_quad, a_lin, x_energy = 0.0, 0.0, 0.0, 0.0
            for i, signal, shaft, x, p, w, delta, n in mesh:
                cross = float(np.real(np.sum(w * np.conj(x) * p * np.exp(1j * n * s))))
                pp = float(np.sum(w * np.abs(p) ** 2))
                xx = float(np.sum(w * np.abs(x) ** 2))
                if signal == 'dte':
                    chi_dte += xx + pp - 2.0 * cross
                else:
                    a_quad += pp
                    a_lin += cross
                    x_energy += xx
            if self.accel_gain_sd > 0.0:
                prior = 1.0 / self.accel_gain_sd ** 2
                a = max((a_lin + prior) / (a_quad + prior), 0.0)     # a path gain is never negative
            else:
                prior, a = 0.0, 1.0
            chi_acc = x_energy + a * a * a_quad - 2.0 * a * a_lin + prior * (a - 1.0) ** 2
            return chi_dte + chi_acc, a, 1.0 / math.sqrt(a_quad + prior) if a_quad + prior > 0 else math.inf

        values = [profile(s)[0] for s in self._grid]
        best = self._grid[int(np.argmin(values))]
        step = self._grid[1] - self._grid[0]
        found = minimize_scalar(lambda s: profile(s)[0], bounds=(best - step, best + step), method='bounded',
                                options={'xatol': 1e-5})
        s = float(found.x) if found.fun <= min(values) else float(best)
        s = (s - self._bounds[0]) % (2 * math.pi / self.geometry.z1) + self._bounds[0]
        _, a, a_sd = profile(s)
        parts, chi2_blocks, dof_blocks = [], {}, {}
        aligned = [dict() for _ in self.targets]
        residual = [dict() for _ in self.targets]
        for i, signal, shaft, x, p, w, delta in terms:
            model = p * self._phases(i, shaft, s, delta) * (a if signal == 'accel' else 1.0)
            r = x - model
            aligned[i][signal, shaft] = model
            residual[i][signal, shaft] = r
            white = r * np.sqrt(w)
            vec = np.concatenate([white.real, white.imag])
            parts.append(vec)
            chi2_blocks[i, signal, shaft] = float(vec @ vec)
            dof_blocks[i, signal, shaft] = 2 * int(np.count_nonzero(w))
        loss_floor = self.discrepancy.get(TORQUE_BALANCE, {}).get(0, 0.0)
        for i, (t, loss) in enumerate(zip(self.targets, losses)):
            r = ((t.loss_torque_nm(chain, self.geometry.z1, self.geometry.z2) - loss)
                 / math.sqrt(t.torque_sd_nm ** 2 + loss_floor))
            parts.append(np.array([r]))
            chi2_blocks[i, 'torque', ''] = r * r
            dof_blocks[i, 'torque', ''] = 1
        dof = sum(dof_blocks.values())
        if self.accel_gain_sd > 0.0:
            parts.append(np.array([(a - 1.0) / self.accel_gain_sd]))
            dof += 1
        vector = np.concatenate(parts)
        out = Evaluation(vector=vector, chi2=float(vector @ vector), dof=int(dof), chi2_blocks=chi2_blocks,
                         mesh_phase_rad=s, accel_gain_scale=float(a), accel_gain_scale_sd=float(a_sd),
                         aligned=tuple(aligned),
                         residual=tuple(residual), loss_torque_nm=tuple(float(v) for v in losses),
                         dof_blocks=dof_blocks)
        return out


#: Torque-meter parameters of the chain, in the order of a torque covariance matrix.
TORQUE_KEYS = ('torque_meters.input_offset_n_m', 'torque_meters.output_offset_n_m',
               'torque_meters.input_gain', 'torque_meters.output_gain')
#: Prior standard deviations of the torque-meter parameters when nothing is calibrated
#: (offset +-0.2 N m and span +-2 % as two sigma, docs/assumptions.md).
TORQUE_PRIOR_SD = (0.1, 0.1, 0.01, 0.01)
#: Smallest standard deviation of a measured loss torque (meter drift between runs) [N m].
MIN_TORQUE_SD_NM = 0.01


def loss_torque_sd_nm(chain, covariance, input_torque_nm, output_torque_nm, z1, z2):
    """Standard deviation of the measured loss torque from the torque meters' uncertainty [N m].

    ``L = (T_in - o_in) / g_in - (T_out - o_out) / g_out * z1 / z2``; ``covariance``
    of :data:`TORQUE_KEYS` (4 x 4), propagated to first order, with at least
    ``MIN_TORQUE_SD_NM``.
    """
    t = chain.node('torque_meters')
    ratio = z1 / z2
    gradient = np.array([-1.0 / t['input_gain'], ratio / t['output_gain'],
                         -(input_torque_nm - t['input_offset_n_m']) / t['input_gain'] ** 2,
                         (output_torque_nm - t['output_offset_n_m']) * ratio / t['output_gain'] ** 2])
    var = float(gradient @ np.asarray(covariance, dtype=float) @ gradient)
    return math.sqrt(max(var, 0.0) + MIN_TORQUE_SD_NM ** 2)


class Comparison:
    """One measurement against models: its conditions, floors and the residual of any model.

    Built once per measurement and base model: for every condition the
    measured signature on the whole condition and on a fit window (its first
    ``window_wheel_revolutions``), the measured noise, and the base model's
    replay (its prediction sets the tolerance weights; its motion, the
    encoders' counting error, :func:`gear_model.analysis.signature.quantization_floor`;
    a replay with twice the RK4 steps, the model's discretisation error,
    :func:`gear_model.analysis.signature.integration_floor`).
    :meth:`evaluate` replays a model (cached) and returns its
    :class:`Evaluation`.

    Parameters
    ----------
    measurement : gear_model.analysis.measurement.Measurement
    model : GearPairModel
        The base model.
    chain : gear_model.bench.chain.MeasurementChain
    tolerance : dict
        ``{'dte': tau, 'accel': tau}``, the model's relative uncertainty.
    accel_gain_sd : float
        Prior sd of the profiled accelerometer gain scale (0: the chain's gain).
    torque_covariance : array_like, optional
        4 x 4 covariance of :data:`TORQUE_KEYS` (default: their priors, uncorrelated).
    window_wheel_revolutions : int
        Length of the fit windows.
    discrepancy : dict, optional
        The bench's discrepancy floor (:class:`Residual`).
    """

    def __init__(self, measurement, model, chain, tolerance, accel_gain_sd, torque_covariance=None,
                 window_wheel_revolutions=6, discrepancy=None):
        if not measurement.segments:
            raise ParameterError('bag segments', 0, 'at least one steady operating condition of >= 3 wheel '
                                 'revolutions (%s)' % why_no_condition(measurement.time_s, measurement.input_speed_rpm,
                                                                       measurement.input_torque_nm))
        self.measurement = measurement
        self.model = model
        self.chain = chain
        self.geometry = g = GearGeometry.from_parameters(model.params)
        self.torque_covariance = (np.diag(np.square(TORQUE_PRIOR_SD)) if torque_covariance is None
                                  else np.asarray(torque_covariance, dtype=float))
        self.n_replays = 0
        self._cache = {}
        self.spans = {'full': [], 'window': []}
        self._floors = {'full': [], 'window': []}
        targets = {'full': [], 'window': []}
        segments, self.warnings = measurement.steady_segments(g)
        if not segments:
            raise ParameterError('bag segments', len(measurement.segments), 'a condition whose DTE mean is '
                                 'steady for >= 3 wheel revolutions (%s)' % '; '.join(self.warnings))
        for index, seg in enumerate(segments):
            saturation, rails = measurement.accel_saturation(seg)
            if saturation > SATURATION_LIMIT:
                self.warnings.append(
                    'condition %d (%s): the accelerometer is saturated, %.2f %% of its samples sit '
                    'on the DAQ rails (%s m/s^2); its acceleration is left out of the comparison (fix: a lower '
                    'accelerometer sensitivity, sensitivity_v_per_g, or a wider ADC range, adc_range_v)'
                    % (index, seg.label, 100.0 * saturation,
                       ', '.join('%+.1f' % v for v in rails)))
            window = _window_of(seg, window_wheel_revolutions, g.z1, g.z2)
            full_sig = measured_signature(measurement, measurement.segment_slice(seg), g)
            noise = noise_floor(measurement, seg, g, full_sig)
            rep = self._replay(model, chain, seg)
            refined = replay(model, measurement, seg, chain, refinement=2)
            self.n_replays += 1
            for span, part in (('full', seg), ('window', window)):
                sig = full_sig if part is seg else measured_signature(measurement, measurement.segment_slice(part), g)
                scale = full_sig.n_revolutions('pinion') / sig.n_revolutions('pinion')
                within = slice(0, np.searchsorted(rep.time_s, part.stop_s))
                floors = ({b: noise.variance[b] * scale for b in noise.variance},
                          integration_floor(rep, refined, g, within))
                sl = measurement.segment_slice(part)
                t_in, t_out = float(np.mean(measurement.input_torque_nm[sl])), float(np.mean(measurement.output_torque_nm[sl]))
                sd = loss_torque_sd_nm(chain, self.torque_covariance, t_in, t_out, g.z1, g.z2)
                targets[span].append(ConditionTarget(part, sig, self._variance(rep, seg, within, *floors), t_in,
                                                     t_out, sd, saturation))
                self.spans[span].append(part)
                self._floors[span].append((seg, within, floors))
        self.noise_method = noise.method
        self._all_targets = targets
        self.residuals = self._residuals(tolerance, accel_gain_sd, discrepancy)
        self.targets = {span: self.residuals[span].targets for span in self.residuals}

    def _variance(self, rep, segment, within, noise, numerical):
        """Variance per order of a span: the larger of the measured noise and the encoders' counting error on
        the motion of ``rep`` (a replay over ``segment``), plus the model's discretisation error."""
        m = self.measurement
        counting = quantization_floor(rep, self.geometry, m.counts_per_rev, within,
                                      measured_pinion_angle_rad=m.pinion_angle_rad[m.segment_slice(segment)])
        return {b: np.maximum(noise[b], counting[b]) + numerical[b] for b in noise}

    def counted_on(self, model, chain=None):
        """The same comparison with the encoders' counting error counted on ``model``'s motion.

        The counting floor is made on the base model's replay; a model that adds
        a transmission error (a runout) moves the shafts past other count edges,
        and the counting error of that motion lands at orders the effect does
        not touch. A candidate's *other* remainder (families it leaves that
        belong to another effect) is judged against this floor: measured on a
        12 um pinion runout at 600 rpm, wheel order 16 stayed at z 22.7 above
        the base model's floor after the runout was fitted, and is the counting
        error of the runout's motion.
        """
        chain = chain or self.chain
        other = copy.copy(self)
        other._all_targets = {}
        replays = {}
        for span, rows in self._floors.items():
            other._all_targets[span] = []
            for target, (seg, within, floors) in zip(self._all_targets[span], rows):
                if seg not in replays:
                    replays[seg] = self._replay(model, chain, seg)
                other._all_targets[span].append(replace(target, noise=self._variance(replays[seg], seg, within,
                                                                                     *floors)))
        return other.with_floor()

    def _residuals(self, tolerance, accel_gain_sd, discrepancy):
        out = {}
        for span in ('full', 'window'):
            base = [self._signature(self.model, self.chain, span, i) for i in range(len(self.spans[span]))]
            out[span] = Residual(self._all_targets[span], self.geometry, self.chain, self.measurement.sample_rate_hz,
                                 [(b[0], b[1]) for b in base], tolerance, accel_gain_sd, discrepancy)
        return out

    def with_floor(self, tolerance=None, accel_gain_sd=None, discrepancy=None):
        """The same comparison (targets, cached replays) weighed with another tolerance, accelerometer
        gain prior or discrepancy floor (None: keep this one's)."""
        full = self.residuals['full']
        other = copy.copy(self)
        other.residuals = self._residuals(full.tolerance if tolerance is None else tolerance,
                                          full.accel_gain_sd if accel_gain_sd is None else accel_gain_sd,
                                          full.discrepancy if discrepancy is None else discrepancy)
        other.targets = {span: other.residuals[span].targets for span in other.residuals}
        return other

    def _replay(self, model, chain, segment):
        self.n_replays += 1
        return replay(model, self.measurement, segment, chain)

    def _signature(self, model, chain, span, index):
        """(signature, mean DTE, loss torque, angle error) of a model on one span (cached)."""
        t = chain.node('torque_meters')
        key = (model, tuple(t[k.split('.')[1]] for k in TORQUE_KEYS), span, index)
        if key not in self._cache:
            rep = self._replay(model, chain, self.spans[span][index])
            sig = model_signature(rep, self.geometry)
            self._cache[key] = (sig, sig.dte_mean_m, rep.loss_torque_nm, rep.angle_error_rms_rad,
                                rep.input_torque_resolved)
        return self._cache[key]

    def evaluate(self, model, chain=None, span='full'):
        """``(Evaluation, details)`` of ``model`` (through ``chain``, default the base chain) on a span.

        ``span``: ``'full'`` (whole conditions) or ``'window'`` (the fit windows);
        ``details``: per condition ``{'signature': the model's Signature,
        'angle_error_rms_rad': how far the replay was off the encoder angle}``.
        Raises ParameterError (from the model) when the model cannot be built
        at a condition (e.g. a real contact ratio >= 2).
        """
        chain = chain or self.chain
        rows = [self._signature(model, chain, span, i) for i in range(len(self.spans[span]))]
        out = self.residuals[span].evaluate([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows], chain)
        out = replace(out, input_torque_resolved=all(r[4] for r in rows))
        return out, tuple({'signature': r[0], 'angle_error_rms_rad': r[3]} for r in rows)

    def clear_cache(self):
        """Forget the cached replays (keeps memory bounded in long searches)."""
        self._cache.clear()


def _window_of(segment, wheel_revolutions, z1, z2):
    """The first ``wheel_revolutions`` (+ half a revolution) of a segment, or the whole segment."""
    wheel_hz = segment.pinion_speed_rpm / 60.0 * z1 / z2
    duration_s = (wheel_revolutions + 0.5) / wheel_hz
    if duration_s >= segment.stop_s - segment.start_s:
        return segment
    return replace(segment, stop_s=segment.start_s + duration_s)


#: An order family is above its floor when its chi-square is both significant (z-score above
#: this) and large (its mean over the family's degrees of freedom above FAMILY_RATIO_LIMIT,
#: the residual RMS 1.7x its floor): a floor estimated within a factor of 2 must not raise
#: alarms, an effect the model lacks leaves many times the floor.
FAMILY_Z_LIMIT = 4.0
FAMILY_RATIO_LIMIT = 3.0


#: DAQ rate multiples m x fs near which folded mesh harmonics are guarded (alias_families), and how
#: far (in orders) m x fs / f_pinion may lie from a whole number for the fold to stay synchronous.
ALIAS_MULTIPLES = 3
ALIAS_ORDER_TOLERANCE = 0.1


def alias_families(samples_per_revolution, z):
    """Pinion order families into which mesh harmonics near ``m x fs`` fold, where they stay synchronous.

    A DAQ without an anti-alias filter folds mesh harmonic ``k`` (pinion order ``k z``)
    onto ``|k z - m N|``, ``N = fs / f_pinion`` samples per revolution. When ``m N`` is
    within ``ALIAS_ORDER_TOLERANCE`` of a whole number the folded harmonics are
    synchronous with the pinion and survive its TSA, all in the family of ``m N`` (at
    600 rpm and 50 kHz, N = 5000: families 2, 4 and 6), where they would read as
    a shaft order; otherwise they average out like noise.

    >>> sorted(alias_families(5000.0, 21))
    [2, 4, 6]
    >>> alias_families(5000.37, 21)
    set()
    """
    out = set()
    for m in range(1, ALIAS_MULTIPLES + 1):
        folded = m * samples_per_revolution
        if abs(folded - round(folded)) <= ALIAS_ORDER_TOLERANCE:
            family = order_family(int(round(folded)), z)
            if family:
                out.add(family)
    return out


def order_family(order, z):
    """Family of a shaft order: 0 for the mesh harmonics ``k z``, else ``|n - k z|`` (shaft order
    ``m`` and its sidebands ``k fm +- m``)."""
    return int(abs(order - round(order / z) * z))


def order_terms(evaluation, comparison, span='full'):
    """The residual of every condition, shaft and order, each judged by the sensor that sees it best.

    At one order the DTE and the acceleration measure one motion (the
    acceleration is ``-omega^2`` the DTE, through the path ``a H``); each order
    counts the signal with the smaller noise referred to the DTE
    (``sigma_accel / (|a H| omega^2)`` against ``sigma_dte``): the encoders below
    ~200 Hz, the accelerometer above, where the encoders' counting error is
    larger than any motion the accelerometer does not see.

    Returns
    -------
    list of dict
        One per (condition, shaft): ``index``, ``shaft``, ``orders`` (shaft orders),
        ``chi2`` {'dte', 'accel', 'best'} per order (2 degrees of freedom each),
        ``best_is_accel`` (bool per order), ``power_dte_m2`` (|residual|^2 referred to
        the DTE, by the best sensor) and ``noise_dte_m2`` (its expectation for noise alone).
    """
    rows = []
    residual = comparison.residuals[span]
    for i, t in enumerate(residual.targets):
        for shaft in ('pinion', 'wheel'):
            orders = np.asarray(t.measured.orders[shaft])
            omega = 2.0 * math.pi * t.measured.frequencies_hz(shaft)
            path = np.abs(residual.path(comparison.chain, i, 'accel', shaft)) * max(evaluation.accel_gain_scale,
                                                                                  1e-12)
            chi = {s: np.abs(evaluation.residual[i][s, shaft]) ** 2 * residual.weights[i][s, shaft]
                   for s in ('dte', 'accel', 'torque')}
            dte_var = 2.0 / residual.weights[i]['dte', shaft]
            accel_var = _variance(residual.weights[i]['accel', shaft]) / (path * omega ** 2) ** 2
            best_is_accel = accel_var < dte_var
            chi['best'] = np.where(best_is_accel, chi['accel'], chi['dte'])
            var = np.where(best_is_accel, accel_var, dte_var)
            rows.append({'index': i, 'shaft': shaft, 'orders': orders, 'chi2': chi, 'best_is_accel': best_is_accel,
                         'power_dte_m2': chi['best'] * var / 2.0, 'noise_dte_m2': var})
    return rows


def _variance(weight):
    """``2 / weight``, infinite where a block is not compared (weight 0: a saturated accelerometer)."""
    return np.divide(2.0, weight, out=np.full(np.shape(weight), np.inf), where=np.asarray(weight) > 0.0)


def family_chi2(evaluation, comparison, span='full'):
    """Chi-square of the residual per order family, over all conditions, in the sensor where it stands out.

    Each family is summed four ways: each order judged by the sensor that sees
    it best (:func:`order_terms`, DTE or acceleration), the DTE alone, the
    acceleration alone and the input torque alone; the family's row is the one
    with the largest z-score. A model with a rigid input shaft predicts no
    input torque at the shaft orders (the replay's low-passed drive torque):
    what the meter shows there is the drive's reaction to the gears' motion,
    which the DTE and the acceleration judge, and its torque alone judges the
    mesh harmonics only, where an input-shaft resonance
    (``input_shaft_compliance``) leaves its trace. Measured: after a 12 um
    pinion runout was added to such a model at its fitted values, the input
    torque's pinion order 1 (sidebands of the mesh harmonics, the drive's
    speed loop answering the pinion's vibration) stayed at chi2 226 on 36. The best-sensor sum is the
    most sensitive to a motion both sensors see; the single sensors keep an
    effect that one sensor does not see (a transmission error to an
    accelerometer that responds to the mesh deflection, chain form
    ``mesh_deflection``) from being averaged away.

    Returns
    -------
    list of dict
        ``{'family': label, 'chi2', 'dof', 'z_score', 'above_floor', 'sensor'}`` (``z = (chi2 - dof) /
        sqrt(2 dof)``; ``above_floor``: ``FAMILY_Z_LIMIT``, ``FAMILY_RATIO_LIMIT``; ``sensor``: ``'best'``,
        ``'dte'``, ``'accel'``, ``'torque'`` or, for the torque balance, ``'torque meters'``), largest ``z`` first; labels ``'mesh harmonics'``,
        ``'pinion order n'``, ``'wheel order n'``, ``'torque balance'``.
    """
    g = comparison.geometry
    rows = {}
    for term in order_terms(evaluation, comparison, span):
        z = g.z1 if term['shaft'] == 'pinion' else g.z2
        for j, order in enumerate(term['orders']):
            f = order_family(order, z)
            label = 'mesh harmonics' if f == 0 else '%s order %d' % (term['shaft'], f)
            row = rows.setdefault(label, {'best': 0.0, 'dte': 0.0, 'accel': 0.0, 'torque': 0.0, 'dof': 0})
            for sensor in _SENSORS:
                row[sensor] += float(term['chi2'][sensor][j])
            row['dof'] += 2
    out = []
    for label, row in rows.items():
        judges = _SENSORS if evaluation.input_torque_resolved or label == 'mesh harmonics' else _MOTION_SENSORS
        sensor = max(judges, key=lambda s: row[s])
        out.append(dict(family_row(label, row[sensor], row['dof']), sensor=sensor))
    n = len(comparison.residuals[span].targets)
    torque = sum(evaluation.chi2_blocks[i, 'torque', ''] for i in range(n))
    out.append(dict(family_row('torque balance', torque, n), sensor='torque meters'))
    return sorted(out, key=lambda r: -r['z_score'])


#: The ways a family is summed (family_chi2): best sensor per order, then each sensor alone.
_SENSORS = ('best', 'dte', 'accel', 'torque')
#: The sums that judge a family of a model with a rigid input shaft outside the mesh harmonics.
_MOTION_SENSORS = ('best', 'dte', 'accel')


def _z(chi2, dof):
    return (chi2 - dof) / math.sqrt(2.0 * dof)


def family_row(label, chi2, dof):
    """``{'family', 'chi2', 'dof', 'z_score', 'above_floor'}`` of a chi-square over ``dof`` degrees of freedom."""
    return {'family': label, 'chi2': chi2, 'dof': dof, 'z_score': _z(chi2, dof),
            'above_floor': bool(_z(chi2, dof) > FAMILY_Z_LIMIT and chi2 > FAMILY_RATIO_LIMIT * dof)}


#: Half-width of the bands (in orders, per tooth of the shaft: z / 4) over which the broad part
#: of a discrepancy floor is smoothed.
DISCREPANCY_BAND_PER_TOOTH = 0.25


def discrepancy_floor(evaluation, comparison, span='full'):
    """The bench's discrepancy floor: what a calibrated model still leaves on a healthy run.

    No value fits it: it is the model's error of *form* on this bench (the
    bench's encoders, its accelerometer mount, a stiffness shape that is not
    the paper's), and condition monitoring judges later runs against it (a
    healthy reference). For each block (signal, shaft) and order family ``f``,
    the excess of the residual power over its variance, ``|r|^2 - sigma^2``,
    is averaged over the family's orders in every condition; the floor is the
    larger of the worst condition's family mean and the block's broad excess
    (the mean over the conditions smoothed over bands of
    ``DISCREPANCY_BAND_PER_TOOTH`` x z orders, then averaged over the
    family), never below 0. The mesh harmonics (family 0 of the pinion) take
    their family mean only (the tolerance already scales with them).

    Parameters
    ----------
    evaluation : Evaluation
        The calibrated model on the healthy run.
    comparison : Comparison
        Its comparison (noise, tolerance, orders).

    The torque balance (:data:`TORQUE_BALANCE`) gets the worst condition's
    excess of the squared loss-torque residual over its variance (a loss the
    model's form does not have, e.g. the bench's bearings at this speed).

    Returns
    -------
    dict
        ``{(signal, shaft): {family: {'variance': v, 'spread': s}}}`` per order, in the
        signal's unit squared; ``spread`` is the sd of the family's excess over the
        conditions, at least its statistical sd ``sigma^2 / sqrt(n orders x conditions)``.
    """
    residual = comparison.residuals[span]
    g = comparison.geometry
    out = {}
    for signal, shaft in BLOCKS:
        z = g.z1 if shaft == 'pinion' else g.z2
        orders = np.asarray(residual.targets[0].measured.orders[shaft])
        families = np.array([order_family(n, z) for n in orders])
        used = [i for i, t in enumerate(residual.targets) if signal != 'accel' or t.accel_used]
        if not used:
            continue
        excess, variance = [], []
        for i in used:
            var = 2.0 / residual.weights[i][signal, shaft]
            excess.append(np.abs(evaluation.residual[i][signal, shaft]) ** 2 - var)
            variance.append(var)
        excess, variance = np.array(excess), np.array(variance)
        broad = _band_smoothed(excess.mean(axis=0), orders, families, max(1, int(DISCREPANCY_BAND_PER_TOOTH * z)))
        table = {}
        for f in np.unique(families):
            sel = families == f
            per_condition = excess[:, sel].mean(axis=1)
            level = per_condition.max() if f == 0 else max(per_condition.max(), broad[sel].mean())
            statistical = float(variance[:, sel].mean()) / math.sqrt(sel.sum() * excess.shape[0])
            spread = max(float(np.std(per_condition, ddof=1)) if per_condition.size > 1 else 0.0, statistical)
            table[int(f)] = {'variance': max(float(level), 0.0), 'spread': spread}
        out[signal, shaft] = table
    loss_floor = residual.discrepancy.get(TORQUE_BALANCE, {}).get(0, 0.0)
    excess = [evaluation.chi2_blocks[i, 'torque', ''] * (t.torque_sd_nm ** 2 + loss_floor) - t.torque_sd_nm ** 2
              for i, t in enumerate(residual.targets)]
    out[TORQUE_BALANCE] = {0: {'variance': max(max(excess), 0.0),
                               'spread': float(np.std(excess, ddof=1)) if len(excess) > 1 else 0.0}}
    return out


def _band_smoothed(values, orders, families, half_width):
    """Mean of ``values`` over +-``half_width`` orders around each order, the mesh harmonics left out."""
    use = families != 0
    out = np.zeros(values.size)
    for j, n in enumerate(orders):
        sel = use & (np.abs(orders - n) <= half_width)
        out[j] = values[sel].mean() if sel.any() else 0.0
    return out


def discrepancy_variances(table):
    """``{(signal, shaft): {family: variance}}`` of a :func:`discrepancy_floor` (what the weights add)."""
    return {block: {f: row['variance'] for f, row in rows.items()} for block, rows in table.items()}

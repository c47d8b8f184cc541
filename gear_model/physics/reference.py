"""Reference solution of the same equations with scipy ``solve_ivp`` (verification only).

:func:`reference_simulate` integrates Eq. 25 (docs in :mod:`gear_model.physics.dynamics`)
with an adaptive Runge-Kutta method (DOP853 by default, ``rtol=1e-9``) and an
independent, plain-Python right-hand side written from the PlantSpec (it shares
no code with the numba kernel, so it checks the kernel's equations as well as
its integration error).

Kinks and jumps: k(theta1) has jumps (pairs entering without off-line meshing)
and kinks (ramps), the dead zone (Eq. 29) and the friction reversal are
discontinuous in the force's derivative or value. The adaptive error control
rejects steps across them and shrinks h there; ``max_step`` = one output sample
keeps it from stepping over a short feature (a ramp, a contact loss) without
seeing it, and every output sample is a step end (``t_eval`` at the samples,
inputs held over each sample as in the kernel). Event location is not used: the
discontinuities are in theta1, known only through the solution, and with
rtol 1e-9 the error-controlled step rejection resolves them to below 1e-12 s.
Only constant inputs (the :func:`gear_model.physics.dynamics.simulate` steady-rolling
case) are supported.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from numba import njit

from gear_model.physics.dynamics import (BRAKE_SPEED_SCALE_RAD_S, CHANNELS,
                                         DEFAULT_SPEED_LOOP_BANDWIDTH_HZ, FRICTION_REGULARISATION_M_S, SimulationResult,
                                         _TRIG_NCOL, _TRIG_START, _deriv, _te_angles, kernel_build, pack_spec,
                                         static_rolling_state)

__all__ = ['reference_simulate', 'ReferenceRHS', 'CompiledRHS']


@njit(cache=True)
def _compiled_rhs(t, y, P, kp, ftab, te, drive, load, wref, thref0, loop, tooth_window, friction):
    trig = np.empty((te.shape[0], _TRIG_NCOL))
    _te_angles(y[0], y[1], y[2], y[3], 0.0, te, trig, True)
    a1, b1, c1, d1, _, _, _, _, _, _ = _deriv(y[0], y[1], y[2], y[3], y[4], y[5], t, P, kp, ftab, te, trig,
                                              _TRIG_START, 0.0, 0.0, drive, load, wref, thref0, 0.0, loop, tooth_window,
                                              friction)
    out = np.empty(6)
    out[0] = y[2]
    out[1] = y[3]
    out[2] = a1
    out[3] = b1
    out[4] = c1
    out[5] = d1
    return out


class CompiledRHS:
    """The numba kernel's own right-hand side as a solve_ivp function.

    Not independent of the kernel (it *is* the kernel's ``_deriv``): used by the
    benchmark to time solve_ivp without Python-level RHS overhead.
    """

    def __init__(self, spec, drive_torque_nm, load_torque_nm, speed_reference_rad_s,
                 reference_angle0_rad, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ):
        self.packed = pack_spec(spec, speed_loop_bandwidth_hz)
        self.args = (drive_torque_nm, load_torque_nm,
                     0.0 if speed_reference_rad_s is None else speed_reference_rad_s,
                     reference_angle0_rad, speed_reference_rad_s is not None) + kernel_build(self.packed[0])

    def __call__(self, t, y):
        P, kp, ftab, te = self.packed
        return _compiled_rhs(t, y, P, kp, ftab, te, *self.args)


class ReferenceRHS:
    """Plain-Python right-hand side of Eq. 25 for one PlantSpec and constant inputs.

    Parameters
    ----------
    spec : PlantSpec
    drive_torque_nm, load_torque_nm : float
        Feed-forward drive torque and brake load [N m].
    speed_reference_rad_s : float or None
        Virtual speed loop reference (None: torque drive only).
    reference_angle0_rad : float
        Reference angle of the loop at t = 0.
    speed_loop_bandwidth_hz : float
    """

    def __init__(self, spec, drive_torque_nm, load_torque_nm, speed_reference_rad_s,
                 reference_angle0_rad, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ):
        g = spec.geometry
        self.spec = spec
        self.rb1, self.rb2 = g.rb1, g.rb2
        self.z1, self.z2 = g.z1, g.z2
        self.pitch = 2.0 * math.pi / g.z1
        self.i1, self.i2 = spec.pinion_inertia_kg_m2, spec.wheel_inertia_kg_m2
        self.grid = np.asarray(spec.pair_angle_rad)
        self.table = np.asarray(spec.pair_stiffness_n_m)
        self.cm = spec.mesh_damping_n_s_m
        self.h = spec.half_backlash_m
        self.mu = spec.friction_coefficient
        self.n1a = g.start_of_contact_m          # |N1 A|
        self.loa = g.line_of_action_m            # |N1 N2|
        self.drive, self.load = drive_torque_nm, load_torque_nm
        self.wref, self.th_ref0 = speed_reference_rad_s, reference_angle0_rad
        omega_c = 2.0 * math.pi * speed_loop_bandwidth_hz
        i_eq = self.i1 + self.i2 * (g.z1 / g.z2) ** 2 + spec.motor_inertia_kg_m2
        self.kp, self.ki = 2.0 * omega_c * i_eq, omega_c ** 2 * i_eq

    def pairs(self, th1):
        """[(stiffness [N/m], |N1 C| [m])] of the tooth pairs in contact at theta1."""
        s = self.spec
        out = []
        newest = math.floor((th1 - s.start_offset_rad) / self.pitch)
        for j in (newest, newest - 1, newest - 2):
            phi = th1 - s.start_offset_rad - j * self.pitch
            if 0.0 <= phi < s.engagement_rad:
                k = float(np.interp(phi, self.grid, self.table))
                k *= s.pinion_tooth_factor[j % self.z1] * s.wheel_tooth_factor[j % self.z2]
                out.append((k, self.n1a + self.rb1 * (phi + s.start_offset_rad)))
        return out

    def transmission_error(self, th1, th2, w1, w2, flank):
        """(e, de/dt) on the driving or back flank [m, m/s]."""
        e = de = 0.0
        for t in self.spec.transmission_error:
            ang, w = (th1, w1) if t.angle == 'pinion' else (th2, w2)
            a, p = ((t.amplitude_drive_m, t.phase_drive_rad) if flank == 'drive'
                    else (t.amplitude_back_m, t.phase_back_rad))
            e += a * math.sin(t.multiplier * ang + p)
            de += a * t.multiplier * w * math.cos(t.multiplier * ang + p)
        return e, de

    def evaluate(self, t, y):
        """(dy/dt, diagnostics dict) at time t and state y (6,)."""
        th1, th2, w1, w2, thm, wm = y
        shift = float(self.spec.contact_shift_m(th1, th2))       # runout moves the contact
        pairs = self.pairs(th1 - shift / self.rb1)
        k = sum(kj for kj, _ in pairs)
        dte, ddte = self.rb1 * th1 - self.rb2 * th2, self.rb1 * w1 - self.rb2 * w2
        ed, edd = self.transmission_error(th1, th2, w1, w2, 'drive')
        eb, ebd = self.transmission_error(th1, th2, w1, w2, 'back')
        force, state = 0.0, 0.0
        if dte - ed > self.h:                        # Eq. 29, driving flank
            force, state = max(k * (dte - ed - self.h) + self.cm * (ddte - edd), 0.0), 1.0
        elif dte - eb < -self.h:                     # back flank
            force, state = min(k * (dte - eb + self.h) + self.cm * (ddte - ebd), 0.0), -1.0
        tf1 = tf2 = 0.0
        if self.mu > 0.0 and state > 0.0 and k > 0.0:
            for kj, n1c in pairs:                    # He, Gunda & Singh 2007
                fj = force * kj / k
                vs = w1 * n1c - w2 * (self.loa - n1c)
                sgn = math.tanh(vs / FRICTION_REGULARISATION_M_S)     # the kernel's regularised sgn
                tf1 -= self.mu * fj * sgn * n1c
                tf2 += self.mu * fj * sgn * (self.loa - n1c)
        tout = self.load * math.tanh(w2 / BRAKE_SPEED_SCALE_RAD_S)
        motor = self.spec.motor_inertia_kg_m2 > 0.0
        th_c, w_c = (thm, wm) if motor else (th1, w1)
        tdrive = self.drive
        if self.wref is not None:
            tdrive += self.kp * (self.wref - w_c) + self.ki * (self.th_ref0 + self.wref * t - th_c)
        if motor:
            tin = (self.spec.shaft_stiffness_n_m_per_rad * (thm - th1)
                   + self.spec.shaft_damping_n_m_s_per_rad * (wm - w1))
            dwm = (tdrive - tin) / self.spec.motor_inertia_kg_m2
        else:
            tin = tdrive
        dw1 = (tin - self.rb1 * force + tf1) / self.i1
        dw2 = (self.rb2 * force + tf2 - tout) / self.i2
        if not motor:
            wm, dwm = w1, dw1
        return (np.array([w1, w2, dw1, dw2, wm, dwm]),
                {'force': force, 'k': k, 'state': state, 'tin': tin, 'tout': tout})

    def __call__(self, t, y):
        return self.evaluate(t, y)[0]


def _te_acceleration(spec, y, dy, state):
    """d^2e/dt^2 [m/s^2] of the flank in contact (the driving flank when separated) at state ``y``."""
    total = 0.0
    for term in spec.transmission_error:
        ang, w, alpha = (y[0], y[2], dy[2]) if term.angle == 'pinion' else (y[1], y[3], dy[3])
        amp, phase = ((term.amplitude_back_m, term.phase_back_rad) if state < 0.0
                      else (term.amplitude_drive_m, term.phase_drive_rad))
        x = term.multiplier * ang + phase
        total += amp * term.multiplier * (alpha * math.cos(x) - term.multiplier * w * w * math.sin(x))
    return total


def reference_simulate(model, duration_s, pinion_speed_rpm, input_torque_nm, sample_rate_hz=50_000,
                       rtol=1e-9, atol=None, method='DOP853',
                       speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ,
                       initial_pinion_angle_rad=0.0, max_step=None, compiled_rhs=False):
    """The :func:`gear_model.physics.dynamics.simulate` steady-rolling case with ``solve_ivp``.

    Same initial state, inputs and output channels as ``simulate``.

    Parameters
    ----------
    rtol : float
        Relative tolerance (1e-9 for the reference).
    atol : array_like, optional
        Absolute tolerances per state (default: rtol x (1 rad, 1 rad, 1e3 rad/s x2,
        1 rad, 1e3 rad/s) scaled by 1e-3, i.e. 1e-12 rad on the angles for rtol 1e-9).
    max_step : float, optional
        Largest step [s]; default one output sample (see the module docstring).
    compiled_rhs : bool
        Integrate the kernel's compiled RHS (:class:`CompiledRHS`, for timing) instead
        of the independent plain-Python one (the outputs still come from the latter).

    Returns
    -------
    SimulationResult
        ``substeps`` holds the number of right-hand-side evaluations.
    """
    spec = model.build_spec(input_torque_nm, pinion_speed_rpm)
    omega1 = spec.pinion_speed_rpm * math.pi / 30.0
    y0 = static_rolling_state(spec, omega1, spec.input_torque_nm, initial_pinion_angle_rad)
    rhs = ReferenceRHS(spec, spec.input_torque_nm,
                       spec.input_torque_nm * spec.geometry.z2 / spec.geometry.z1,
                       omega1, y0[4] if spec.motor_inertia_kg_m2 > 0.0 else y0[0],
                       speed_loop_bandwidth_hz)
    n = int(round(duration_s * sample_rate_hz))
    t_eval = np.arange(n) / sample_rate_hz
    if atol is None:
        atol = rtol * 1e-3 * np.array([1.0, 1.0, 1e3, 1e3, 1.0, 1e3])
    fun = rhs
    if compiled_rhs:
        fun = CompiledRHS(spec, rhs.drive, rhs.load, rhs.wref, rhs.th_ref0, speed_loop_bandwidth_hz)
    sol = solve_ivp(fun, (0.0, t_eval[-1]), y0, method=method, t_eval=t_eval, rtol=rtol,
                    atol=atol, max_step=1.0 / sample_rate_hz if max_step is None else max_step)
    if not sol.success:
        raise RuntimeError('solve_ivp failed: ' + sol.message)
    data = np.empty((n, len(CHANNELS)))
    for i in range(n):
        y = sol.y[:, i]
        dy, diag = rhs.evaluate(t_eval[i], y)
        accel = rhs.rb1 * dy[2] - rhs.rb2 * dy[3]
        data[i] = (y[0], y[1], y[2], y[3], y[4], rhs.rb1 * y[0] - rhs.rb2 * y[1],
                   accel, diag['force'], diag['k'], diag['state'],
                   diag['tin'], diag['tout'], accel - _te_acceleration(spec, y, dy, diag['state']), accel)
    return SimulationResult(t_eval, data, spec, sample_rate_hz, sol.nfev)

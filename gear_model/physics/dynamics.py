"""Dynamics of the gear pair, Eq. (25) in theta1, theta2 (+ optional input-shaft DOF).

Equations (dimensional SI; ``dte = rb1*theta1 - rb2*theta2`` along the line of
action, ``e_d``/``e_b`` the transmission error on the driving/back flank, Eq. 27)::

    q_d = dte - e_d,  q_b = dte - e_b,  h = b_act/2                       (Eq. 29)
    F   = max(k(theta1) (q_d - h) + c_m (dte' - e_d'), 0)   if q_d >  h   (drive flank)
        = min(k(theta1) (q_b + h) + c_m (dte' - e_b'), 0)   if q_b < -h   (back flank)
        = 0                                                 otherwise     (separated)
    I1 theta1'' = T_in - rb1 F + T_f1                                     (Eq. 25)
    I2 theta2'' = rb2 F + T_f2 - T_load tanh(theta2' / 0.5 rad/s)
    c_m = 2 xi sqrt(k_m m_e)                                              (Eq. 27)

Damping acts only in contact and the contact force is never tensile: teeth
separated by the backlash carry no force (the paper's linear ``c_m q'`` would
pull them together across the gap). ``k(theta1 - s/rb1)`` (``s`` the runout part of
``e_d``, which moves the contact geometry with the eccentric gear) sums the uniform-grid
pair-stiffness table over the (at most two) pairs in contact, each times its
pinion/wheel tooth factor: O(1) per evaluation. ``T_f1, T_f2`` are the sliding
friction torques (effect ``sliding_friction``); with ``input_shaft_compliance``
``T_in = k_s (theta_m - theta1) + c_s (theta_m' - theta1')`` and the drive
torque acts on the motor-side inertia ``I_m theta_m'' = T_drive - T_in``.

Integrator: fixed-step classical RK4 (the paper's method) compiled with numba
(``cache=True``, no fastmath: deterministic), ``n_sub`` internal steps per
output sample with ``omega_max * h <= OMEGA_H_MAX`` (mesh natural frequency
from the largest mesh stiffness, the input-shaft mode and the speed loop).
Near standstill of the wheel the brake term is a stiff viscous damper
(rate load / (0.5 rad/s * I2)); samples that start there use enough extra RK4
steps to keep rate * h <= 1. Inputs (drive/load torque, speed reference) are
held constant over an output sample. The convergence check is in
docs/validation.md and test/test_dynamics.py.

Speed loop (``speed_reference_rad_s``): a virtual PI speed controller on the
driven inertia (pinion, or motor side with input_shaft_compliance),
``T_drive = T_ff + I_eq (2 omega_c (w_ref - w) + omega_c^2 (theta_ref - theta))``
with ``theta_ref = integral of w_ref`` (the integral of the speed error is the
angle error), critically damped with bandwidth ``speed_loop_bandwidth_hz``.
It makes the model's shaft angle follow the reference at low frequency while
the mesh dynamics above the loop bandwidth stay the model's own. With
``angle_lock`` (a replay of measured data, :mod:`gear_model.analysis.replay`) the loop
also integrates the angle error,
``T_drive = T_ff + I_eq (3 omega_c (w_ref - w) + 3 omega_c^2 e + omega_c^3 int e dt)``,
``e = theta_ref - theta`` (triple pole at omega_c), so a constant error of the
feed-forward (a torque meter's offset or span, friction the model lacks)
leaves no angle error in steady state; and it acts on the rigid-body angle
``theta1 - kappa (dte - dte0) / rb1``, ``kappa = I2 r^2 / (I1 + I2 r^2)``,
``r = rb1 / rb2``, which the mesh force does not move, so that the loop adds
no damping to the mesh vibration (on the pinion angle, its speed term would
act as a viscous damper of 20-30 % of the mesh damping at mesh frequencies).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from gear_model.physics.model import TOOTH_WINDOW_RAMP
from gear_model.physics.parameters import ParameterError

__all__ = ['CHANNELS', 'SimulationResult', 'PlantStepper', 'simulate', 'OMEGA_H_MAX',
           'BRAKE_SPEED_SCALE_RAD_S', 'FRICTION_REGULARISATION_M_S', 'DEFAULT_SPEED_LOOP_BANDWIDTH_HZ', 'STATE_KEYS',
           'DRIVE_LOOPS']

#: Per-sample output channels (docs/design.md), column order of PlantStepper.advance.
#: contact_state: +1 driving flank, 0 separated (inside the backlash), -1 back flank;
#: motor_angle = pinion_angle unless input_shaft_compliance is on; dte_accel is the mesh
#: acceleration as the DAQ samples it (mean over +-1 sample, PlantStepper._sampled_acceleration);
#: deflection_accel the same of the mesh deflection ``dte - e`` (the transmission error's own
#: motion taken out: what an accelerometer responding to the elastic deflection sees);
#: dte_accel_point the mesh acceleration at the sample instant (a DAQ without anti-aliasing).
CHANNELS = ('pinion_angle[rad]', 'wheel_angle[rad]', 'pinion_speed[rad/s]',
            'wheel_speed[rad/s]', 'motor_angle[rad]', 'dte[m]', 'dte_accel[m/s^2]',
            'mesh_force[N]', 'mesh_stiffness[N/m]', 'contact_state[-]',
            'input_torque[N*m]', 'output_torque[N*m]', 'deflection_accel[m/s^2]', 'dte_accel_point[m/s^2]')

#: State vector entries (get_state / set_state keys).
STATE_KEYS = ('pinion_angle_rad', 'wheel_angle_rad', 'pinion_speed_rad_s', 'wheel_speed_rad_s',
              'motor_angle_rad', 'motor_speed_rad_s')

#: Largest omega*h of an internal RK4 step (see docs/validation.md, convergence).
OMEGA_H_MAX = 0.3
#: The brake torque is -load * tanh(wheel_speed / this) so the brake never drives [rad/s].
BRAKE_SPEED_SCALE_RAD_S = 0.5
#: |wheel_speed| / BRAKE_SPEED_SCALE_RAD_S above which tanh = +-1 in double precision.
BRAKE_LINEAR_LIMIT = 20.0
#: Sliding speed over which the friction force reverses at the pitch point [m/s]: sgn(v_s) is
#: tanh(v_s / this) (ASSUMED; at 600 rpm the reversal then takes ~0.1 ms, 5 DAQ samples).
FRICTION_REGULARISATION_M_S = 0.02
#: Default bandwidth of the virtual speed loop [Hz].
DEFAULT_SPEED_LOOP_BANDWIDTH_HZ = 20.0

# indices of the packed parameter vector
(_RB1, _RB2, _INV_I1, _INV_I2, _INV_IM, _KS, _CS, _MOTOR, _START, _INV_PITCH, _PITCH,
 _ENGAGE, _INV_STEP, _NK, _CM, _HB, _MU, _L0, _LOA, _INV_BRAKE_W, _KP, _KI, _KII, _RIGID, _DTE0,
 _INV_VREG, _TOOTH, _NPAIR, _INV_NPAIR, _INV_RB1, _MSHARE, _TWIST, _WIN_LO, _WIN_HI, _WIN_RAMP, _NPAR) = range(36)
# columns of the packed transmission-error table
(_TE_BASIS, _TE_BASE, _TE_K, _TE_AD, _TE_CD, _TE_SD, _TE_AB, _TE_CB, _TE_SB, _TE_SHIFT,
 _TE_GROUP, _TE_NCOL) = range(12)


#: |x| beyond which (1 - e) / (1 + e), e = exp(-2|x|), is exactly 1 in double precision (from 18.715).
TANH_UNIT_LIMIT = 19.0


@njit(cache=True, inline='always')
def _tanh(x):
    """tanh(x) as (1 - e) / (1 + e), e = exp(-2|x|): within 3e-16 of math.tanh, at half its latency
    (one exp; measured 16 against 32 ns in a dependent chain); +-1 beyond TANH_UNIT_LIMIT without the
    exp (the same value: at 600 rpm about half the friction terms, a sliding speed above 0.38 m/s)."""
    if abs(x) > TANH_UNIT_LIMIT:
        return 1.0 if x > 0.0 else -1.0
    e = math.exp(-2.0 * abs(x))
    t = (1.0 - e) / (1.0 + e)
    return t if x >= 0.0 else -t


@njit(cache=True, inline='always')
def _stiffness(th1, w1, w2, P, kp, ftab, tooth_window, friction):
    """Total mesh stiffness and friction moment sums at pinion angle th1 (``tooth_window``: the tooth
    factor acts over a window of the engagement, ramped at its inner edges; ``friction``: the sums of
    the friction moments, else zero)."""
    pitch = P[_PITCH]
    u = (th1 - P[_START]) * P[_INV_PITCH]
    jf = math.floor(u)
    ktot = 0.0
    a1 = 0.0
    a2 = 0.0
    nk = int(P[_NK])
    for back in range(2):
        jj = jf - back
        phi = th1 - P[_START] - jj * pitch
        if phi >= P[_ENGAGE]:
            continue
        x = phi * P[_INV_STEP]
        i = int(x)
        if i > nk - 2:
            i = nk - 2
        fr = x - i
        k = kp[i] + fr * (kp[i + 1] - kp[i])
        if P[_TOOTH] > 0.0:
            r = jj - P[_NPAIR] * math.floor(jj * P[_INV_NPAIR])
            ir = int(r)
            if ir >= ftab.shape[0]:
                ir -= ftab.shape[0]
            elif ir < 0:
                ir += ftab.shape[0]
            f = ftab[ir]
            if tooth_window:
                # the factor acts over a window of the engagement, ramped at its inner edges
                w = 1.0
                if P[_WIN_LO] > 0.0:
                    w = min(max((phi - P[_WIN_LO]) / P[_WIN_RAMP] + 0.5, 0.0), 1.0)
                if P[_WIN_HI] < P[_ENGAGE]:
                    w *= min(max((P[_WIN_HI] - phi) / P[_WIN_RAMP] + 0.5, 0.0), 1.0)
                f = 1.0 - (1.0 - f) * w
            k *= f
        ktot += k
        if friction:
            l1 = P[_L0] + P[_RB1] * phi
            l2 = P[_LOA] - l1
            # Coulomb's sgn(v_s), regularised over FRICTION_REGULARISATION_M_S (a step within one
            # RK4 step would leave a sampling-grid artefact at non-mesh orders)
            sg = _tanh((w1 * l1 - w2 * l2) * P[_INV_VREG])
            a1 += sg * k * l1
            a2 += sg * k * l2
    return ktot, a1, a2


#: Largest |angle| a transmission-error group is rotated by (Taylor series of sin and cos to degree
#: 10: error below 1e-18 here); a larger one takes sin and cos anew.
ROTATION_MAX_RAD = 0.1
#: Below this |angle| the rotation's series stops at degree 4 (remainder below 1e-17).
SMALL_ROTATION_RAD = 1e-3
#: RK4 steps between exact sines and cosines of the transmission error's angles; in between they are
#: rotated on by each step's angle increment (a rounding error of ~1e-16 per step, bounded so).
TE_EXACT_EVERY_STEPS = 64
#: Columns of the TE angle cache per group: (angle, sin, cos) at an RK4 step's start, at its midpoint
#: and at its end as the start's speeds predict (the stages rotate on from these by a small angle).
_TRIG_START, _TRIG_MID, _TRIG_END, _TRIG_NCOL = 0, 3, 6, 9
# Taylor coefficients of sin and cos (multiplications: a division's latency would cost more than sin)
_S3, _S5, _S7, _S9 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_C2, _C4, _C6, _C8, _C10 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0


@njit(cache=True, inline='always')
def _rotated(s0, c0, x0, d):
    """(sin, cos) of ``x0 + d`` from ``s0, c0`` = sin, cos of ``x0``: the rotation by d as a Taylor
    series (degree 4 below SMALL_ROTATION_RAD, 10 up to ROTATION_MAX_RAD), sin and cos of x0 + d beyond."""
    if d == 0.0:
        return s0, c0
    d2 = d * d
    if abs(d) <= SMALL_ROTATION_RAD:
        sd = d * (1.0 + d2 * _S3)
        cd = 1.0 + d2 * (_C2 + d2 * _C4)
    elif abs(d) <= ROTATION_MAX_RAD:
        sd = d * (1.0 + d2 * (_S3 + d2 * (_S5 + d2 * (_S7 + d2 * _S9))))
        cd = 1.0 + d2 * (_C2 + d2 * (_C4 + d2 * (_C6 + d2 * (_C8 + d2 * _C10))))
    else:
        return math.sin(x0 + d), math.cos(x0 + d)
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@njit(cache=True, inline='always')
def _te_angles(th1, th2, w1, w2, hh, te, trig, exact):
    """Each TE group's base angle x and its sine and cosine at an RK4 step's start (th1, th2), and at
    x + d and x + 2 d, d = base * hh * speed (the midpoint and the end as the start's speeds
    predict), into ``trig`` (columns _TRIG_START, _TRIG_MID, _TRIG_END) on a group's first row (rows
    grouped by base angle, pack_spec). ``exact``: sin and cos anew, else rotated on from the last
    step's start. The stages rotate on from these by small angles only (:func:`_te`), off the
    step's critical path.
    """
    for n in range(te.shape[0]):
        if te[n, _TE_GROUP] > 0.0:
            if te[n, _TE_BASIS] == 0.0:
                x = te[n, _TE_BASE] * th1
                d = te[n, _TE_BASE] * (hh * w1)
            else:
                x = te[n, _TE_BASE] * th2
                d = te[n, _TE_BASE] * (hh * w2)
            if exact:
                s0 = math.sin(x)
                c0 = math.cos(x)
            else:
                s0, c0 = _rotated(trig[n, 1], trig[n, 2], trig[n, 0], x - trig[n, 0])
            trig[n, 0] = x
            trig[n, 1] = s0
            trig[n, 2] = c0
            sd, cd = _rotated(0.0, 1.0, 0.0, d)
            trig[n, 3] = x + d
            trig[n, 4] = s0 * cd + c0 * sd
            trig[n, 5] = c0 * cd - s0 * sd
            s2d = 2.0 * sd * cd
            c2d = cd * cd - sd * sd
            trig[n, 6] = x + 2.0 * d
            trig[n, 7] = s0 * c2d + c0 * s2d
            trig[n, 8] = c0 * c2d - s0 * s2d


@njit(cache=True, inline='always')
def _te(col, e1, e2, w1, w2, te, trig):
    """Transmission error on both flanks, their time derivatives and the runout part.

    At the angles of ``trig``'s columns ``col`` (:func:`_te_angles`) plus (e1, e2), the stage's small
    departure from them (pinion, wheel): each group's sin and cos are rotated by its base times
    that (:func:`_rotated`), harmonics k by rotation, sin(k x + phi) = s_k cos(phi) + c_k sin(phi).
    Returns (e_d, e_d', shift, e_b, e_b').
    """
    e_d = 0.0
    ed_dot = 0.0
    e_b = 0.0
    eb_dot = 0.0
    shift = 0.0
    s1 = 0.0
    c1 = 1.0
    sk = 0.0
    ck = 1.0
    kcur = 0.0
    wb = 0.0
    for n in range(te.shape[0]):
        if te[n, _TE_GROUP] > 0.0:
            if te[n, _TE_BASIS] == 0.0:
                d = te[n, _TE_BASE] * e1
                wb = te[n, _TE_BASE] * w1
            else:
                d = te[n, _TE_BASE] * e2
                wb = te[n, _TE_BASE] * w2
            s1, c1 = _rotated(trig[n, col + 1], trig[n, col + 2], trig[n, col], d)
            sk = s1
            ck = c1
            kcur = 1.0
        k = te[n, _TE_K]
        while kcur < k:
            sk, ck = sk * c1 + ck * s1, ck * c1 - sk * s1
            kcur += 1.0
        a = te[n, _TE_AD]
        en = a * (sk * te[n, _TE_CD] + ck * te[n, _TE_SD])
        e_d += en
        ed_dot += a * k * wb * (ck * te[n, _TE_CD] - sk * te[n, _TE_SD])
        if te[n, _TE_SHIFT] > 0.0:
            shift += en
        a = te[n, _TE_AB]
        e_b += a * (sk * te[n, _TE_CB] + ck * te[n, _TE_SB])
        eb_dot += a * k * wb * (ck * te[n, _TE_CB] - sk * te[n, _TE_SB])
    return e_d, ed_dot, shift, e_b, eb_dot


@njit(cache=True, inline='always')
def _deriv(th1, th2, w1, w2, thm, wm, t_rel, P, kp, ftab, te, trig, col, e1, e2, drive, load, wref, thref0, ierr, loop,
           tooth_window, friction):
    """Right-hand side of Eq. 25 (+ motor DOF) on scalars (kept in registers).

    Returns (theta1'', theta2'', theta_m', theta_m'', F, k, contact state, T_in, T_out, de/dt of the flank in
    contact (the driving flank when separated)).
    """
    rb1 = P[_RB1]
    rb2 = P[_RB2]
    # unconditional call (zero-length loop without terms): a runtime branch around it
    # made numba/LLVM compile the whole right-hand side 2x slower
    ed, edd, shift, eb, ebd = _te(col, e1, e2, w1, w2, te, trig)
    # runout moves the contact geometry with the gear: pair phase theta1 - shift/rb1
    ktot, a1, a2 = _stiffness(th1 - shift * P[_INV_RB1], w1, w2, P, kp, ftab, tooth_window, friction)
    dte = rb1 * th1 - rb2 * th2
    ddte = rb1 * w1 - rb2 * w2
    hb = P[_HB]
    force = 0.0
    state = 0.0
    qd = dte - ed
    if qd > hb:
        state = 1.0
        force = ktot * (qd - hb) + P[_CM] * (ddte - edd)
        if force < 0.0:
            force = 0.0
    else:
        qb = dte - eb
        if qb < -hb:
            state = -1.0
            force = ktot * (qb + hb) + P[_CM] * (ddte - ebd)
            if force > 0.0:
                force = 0.0
    tf1 = 0.0
    tf2 = 0.0
    if friction and state > 0.0 and ktot > 0.0:
        s = P[_MU] * force / ktot
        tf1 = -s * a1
        tf2 = s * a2
    xb = w2 * P[_INV_BRAKE_W]
    if xb > BRAKE_LINEAR_LIMIT:       # tanh(20) = 1 to machine precision
        tout = load
    elif xb < -BRAKE_LINEAR_LIMIT:
        tout = -load
    else:
        tout = load * math.tanh(xb)
    motor = P[_MOTOR] > 0.0
    # the loop's angle: the pinion's minus its share of the mesh deflection (_RIGID = 0 on the
    # bench; with angle_lock the rigid-body angle, which the mesh force does not move, so the loop
    # does not damp the mesh vibration); with the motor DOF on the bench the motor's (_MSHARE = 1)
    # or the pinion's (drive_loop 'pinion', _MSHARE = 0); with angle_lock the drive train's
    # rigid-body angle (motor and pinion by their inertias, the static twist drive/k_s taken
    # out), which the shaft mode does not move either
    th_c = th1 - P[_RIGID] * (dte - P[_DTE0])
    w_c = w1 - P[_RIGID] * ddte
    if motor:
        th_c = P[_MSHARE] * (thm - P[_TWIST] * drive) + (1.0 - P[_MSHARE]) * th_c
        w_c = P[_MSHARE] * wm + (1.0 - P[_MSHARE]) * w_c
    tdrive = drive
    if loop:
        tdrive += P[_KP] * (wref - w_c) + P[_KI] * (thref0 + wref * t_rel - th_c) + P[_KII] * ierr
    if motor:
        tin = P[_KS] * (thm - th1) + P[_CS] * (wm - w1)
        dwm = (tdrive - tin) * P[_INV_IM]
        dw1 = (tin - rb1 * force + tf1) * P[_INV_I1]
        dthm = wm
    else:
        tin = tdrive
        dw1 = (tin - rb1 * force + tf1) * P[_INV_I1]
        dthm = w1
        dwm = dw1
    dw2 = (rb2 * force + tf2 - tout) * P[_INV_I2]
    return dw1, dw2, dthm, dwm, force, ktot, state, tin, tout, ebd if state < 0.0 else edd

@njit(cache=True, inline='always')
def _rk4_samples(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out, tooth_window,
                 friction):
    """Advance ``out.shape[0]`` output samples with classical RK4 (n_sub steps each).

    Row s of ``out`` is the plant at the start of sample s; inputs are held over the
    sample; ``P`` is the packed parameter tuple of :func:`pack_spec`; ``tooth_window`` and
    ``friction`` (:func:`kernel_build`) constants of the build that inlines this (:data:`_ADVANCE`).
    ``trig`` (len(te) + 1 rows, kept between calls) holds the transmission error's angles and their
    sines and cosines; its last row's first entry counts the RK4 steps to the next exact ones
    (0: exact at the next step; :data:`TE_EXACT_EVERY_STEPS`). Returns de/dt of the flank in contact
    at the end state (what column 12 of the next sample will hold).
    """
    n = out.shape[0]
    th1, th2, w1, w2, thm, wm = y[0], y[1], y[2], y[3], y[4], y[5]
    rb1 = P[_RB1]
    rb2 = P[_RB2]
    nte = te.shape[0]
    for s in range(n):
        d = drive[s]
        ld = load[s]
        wr = wref[s] if loop else 0.0
        tr0 = thref[0]
        ie = thref[1]
        # angle error of the loop's angle at the sample start (integral action of the angle lock)
        err0 = th1 - P[_RIGID] * (rb1 * th1 - rb2 * th2 - P[_DTE0])
        if P[_MOTOR] > 0.0:
            err0 = P[_MSHARE] * (thm - P[_TWIST] * d) + (1.0 - P[_MSHARE]) * err0
        err0 = tr0 - err0
        ns = n_sub
        if abs(w2 * P[_INV_BRAKE_W]) < BRAKE_LINEAR_LIMIT:
            # near standstill the brake is a stiff viscous term, rate load/(0.5 rad/s I2):
            # keep rate * h <= 1 (RK4 is unstable above 2.78)
            ns = max(n_sub, int(math.ceil(ld * P[_INV_BRAKE_W] * P[_INV_I2] * dt)))
        h = dt / ns
        for sub in range(ns):
            t0 = sub * h
            hh = 0.5 * h
            # the TE's sines and cosines at the step's start; the later stages rotate them on
            exact = trig[nte, 0] <= 0.0
            _te_angles(th1, th2, w1, w2, hh, te, trig, exact)
            trig[nte, 0] = TE_EXACT_EVERY_STEPS - 1 if exact else trig[nte, 0] - 1.0
            # stage 1 (its derivative at the sample start also gives the outputs)
            a1, b1, c1, d1, force, ktot, state, tin, tout, te_rate = _deriv(
                th1, th2, w1, w2, thm, wm, t0, P, kp, ftab, te, trig, _TRIG_START, 0.0, 0.0, d, ld, wr, tr0, ie, loop,
                tooth_window, friction)
            if sub == 0:
                out[s, 0] = th1
                out[s, 1] = th2
                out[s, 2] = w1
                out[s, 3] = w2
                out[s, 4] = thm
                out[s, 5] = rb1 * th1 - rb2 * th2
                out[s, 6] = rb1 * a1 - rb2 * b1
                out[s, 7] = force
                out[s, 8] = ktot
                out[s, 9] = state
                out[s, 10] = tin
                out[s, 11] = tout
                out[s, 12] = te_rate      # the transmission error's rate, until _sampled_acceleration
            # dtheta/dt at the stages: w, w + h/2 a1, w + h/2 a2, w + h a3
            v1, v2 = w1 + hh * a1, w2 + hh * b1
            a2, b2, c2, d2, _, _, _, _, _, _ = _deriv(
                th1 + hh * w1, th2 + hh * w2, v1, v2, thm + hh * c1, wm + hh * d1, t0 + hh,
                P, kp, ftab, te, trig, _TRIG_MID, 0.0, 0.0, d, ld, wr, tr0, ie, loop, tooth_window, friction)
            u1, u2 = w1 + hh * a2, w2 + hh * b2
            a3, b3, c3, d3, _, _, _, _, _, _ = _deriv(
                th1 + hh * v1, th2 + hh * v2, u1, u2, thm + hh * c2, wm + hh * d2, t0 + hh,
                P, kp, ftab, te, trig, _TRIG_MID, hh * hh * a1, hh * hh * b1, d, ld, wr, tr0, ie, loop, tooth_window, friction)
            x1, x2 = w1 + h * a3, w2 + h * b3
            a4, b4, c4, d4, _, _, _, _, _, _ = _deriv(
                th1 + h * u1, th2 + h * u2, x1, x2, thm + h * c3, wm + h * d3, t0 + h,
                P, kp, ftab, te, trig, _TRIG_END, h * hh * a2, h * hh * b2, d, ld, wr, tr0, ie, loop, tooth_window, friction)
            th1 += h / 6.0 * (w1 + 2.0 * v1 + 2.0 * u1 + x1)
            th2 += h / 6.0 * (w2 + 2.0 * v2 + 2.0 * u2 + x2)
            thm += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            w1 += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            w2 += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            wm += h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
        if loop:
            thref[0] = tr0 + wr * dt
            thref[1] = ie + err0 * dt
    y[0] = th1
    y[1] = th2
    y[2] = w1
    y[3] = w2
    y[4] = thm
    y[5] = wm
    # the TE rate at the end state as the next step's stage 1 computes it (the last difference of
    # the sampled deflection acceleration; the cache itself is left to that step)
    ahead = trig.copy()
    _te_angles(th1, th2, w1, w2, 0.0, te, ahead, ahead[nte, 0] <= 0.0)
    return _deriv(th1, th2, w1, w2, thm, wm, 0.0, P, kp, ftab, te, ahead, _TRIG_START, 0.0, 0.0, 0.0, 0.0, 0.0,
                  thref[0], thref[1], loop, tooth_window, friction)[9]


@njit(cache=True)
def _advance_whole_engagement(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out):
    """:func:`_rk4_samples` of a model whose tooth factors act over the whole engagement."""
    return _rk4_samples(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out, False, False)


@njit(cache=True)
def _advance_tooth_window(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out):
    """:func:`_rk4_samples` of a model with a tooth factor over a window of the engagement."""
    return _rk4_samples(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out, True, False)


@njit(cache=True)
def _advance_whole_engagement_friction(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out):
    """:func:`_advance_whole_engagement` with sliding friction."""
    return _rk4_samples(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out, False, True)


@njit(cache=True)
def _advance_tooth_window_friction(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out):
    """:func:`_advance_tooth_window` with sliding friction."""
    return _rk4_samples(y, thref, trig, dt, n_sub, P, kp, ftab, te, drive, load, wref, loop, out, True, True)


#: The compiled RK4 loop by :func:`kernel_build` (tooth window, friction). Builds, not run-time flags:
#: a feature's lines in the right-hand side, never taken by a model without it, made numba/LLVM
#: compile the whole RK4 step slower (measured: the window's 100 against 140 ns per sample of the
#: paper model; friction's 66 against 111 ns). Module-level functions, so that numba's cache holds them
#: (closures of a kernel factory recompiled in every process: 8-10 s before the first sample).
_ADVANCE = {(False, False): _advance_whole_engagement, (True, False): _advance_tooth_window,
            (False, True): _advance_whole_engagement_friction, (True, True): _advance_tooth_window_friction}


#: Where the drive's speed loop may close when the input shaft is compliant (a bench form): on the
#: motor (its own encoder, the servo's usual loop) or on the pinion side of the shaft (a speed
#: pickup on the reducer output / torque-meter shaft).
DRIVE_LOOPS = ('motor', 'pinion')


def kernel_build(P):
    """The kernel build a packed spec needs (:data:`_ADVANCE`): (tooth factor over a window of the
    engagement, sliding friction)."""
    return (bool(P[_TOOTH] > 0.0 and (P[_WIN_LO] > 0.0 or P[_WIN_HI] < P[_ENGAGE])), bool(P[_MU] > 0.0))


def pack_spec(spec, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ, angle_lock=False, drive_loop='motor'):
    """Kernel inputs of a PlantSpec: (P tuple, pair table, tooth-factor table, TE table).

    P is a tuple (not an array) so numba keeps the constants in registers.
    ``angle_lock`` gives the speed loop integral action on the angle error
    (triple pole at the loop bandwidth; module docstring). ``drive_loop``
    (:data:`DRIVE_LOOPS`): the angle the bench's loop follows with a compliant
    input shaft (with ``angle_lock`` the drive train's rigid-body angle).

    The tooth-factor table is indexed by ``j mod (z1*z2/gcd)``: pair j uses pinion
    tooth j mod z1 and wheel tooth j mod z2 (docs/design.md).
    """
    g = spec.geometry
    P = np.zeros(_NPAR)
    P[_RB1], P[_RB2], P[_INV_RB1] = g.rb1, g.rb2, 1.0 / g.rb1
    P[_INV_I1] = 1.0 / spec.pinion_inertia_kg_m2
    P[_INV_I2] = 1.0 / spec.wheel_inertia_kg_m2
    motor = spec.motor_inertia_kg_m2 > 0.0
    P[_MOTOR] = 1.0 if motor else 0.0
    P[_INV_IM] = 1.0 / spec.motor_inertia_kg_m2 if motor else 0.0
    P[_KS], P[_CS] = spec.shaft_stiffness_n_m_per_rad, spec.shaft_damping_n_m_s_per_rad
    pitch = 2.0 * math.pi / g.z1
    P[_START], P[_PITCH], P[_INV_PITCH] = spec.start_offset_rad, pitch, 1.0 / pitch
    P[_ENGAGE] = spec.engagement_rad
    kp = np.ascontiguousarray(spec.pair_stiffness_n_m, dtype=float)
    P[_NK] = kp.shape[0]
    P[_INV_STEP] = (kp.shape[0] - 1) / spec.engagement_rad
    P[_CM] = spec.mesh_damping_n_s_m
    P[_HB] = spec.half_backlash_m
    P[_MU] = spec.friction_coefficient
    P[_L0] = g.start_of_contact_m + g.rb1 * spec.start_offset_rad
    P[_LOA] = g.line_of_action_m
    P[_INV_BRAKE_W] = 1.0 / BRAKE_SPEED_SCALE_RAD_S
    P[_INV_VREG] = 1.0 / FRICTION_REGULARISATION_M_S
    omega_c = 2.0 * math.pi * speed_loop_bandwidth_hz
    i_eq = spec.pinion_inertia_kg_m2 + spec.wheel_inertia_kg_m2 * (g.z1 / g.z2) ** 2 \
        + spec.motor_inertia_kg_m2
    if drive_loop not in DRIVE_LOOPS:
        raise ParameterError('drive_loop', drive_loop, 'one of ' + ', '.join(DRIVE_LOOPS))
    P[_MSHARE] = 1.0 if drive_loop == 'motor' else 0.0
    if angle_lock:
        P[_KP], P[_KI], P[_KII] = i_eq * 3.0 * omega_c, i_eq * 3.0 * omega_c ** 2, i_eq * omega_c ** 3
        # rigid-body angle theta1 - kappa (dte - dte0) / rb1, kappa = I2 r^2 / (I1 + I2 r^2), r = rb1/rb2
        r2 = (g.rb1 / g.rb2) ** 2
        kappa = spec.wheel_inertia_kg_m2 * r2 / (spec.pinion_inertia_kg_m2 + spec.wheel_inertia_kg_m2 * r2)
        P[_RIGID] = kappa / g.rb1
        P[_DTE0] = spec.half_backlash_m + spec.input_torque_nm / (g.rb1 * spec.mean_stiffness_n_m)
        if motor:
            # drive train rigid-body angle: motor and pinion side (I_p = I1 + I2 (z1/z2)^2) by inertia
            i_p = spec.pinion_inertia_kg_m2 + spec.wheel_inertia_kg_m2 * (g.z1 / g.z2) ** 2
            P[_MSHARE] = spec.motor_inertia_kg_m2 / (spec.motor_inertia_kg_m2 + i_p)
            P[_TWIST] = 1.0 / spec.shaft_stiffness_n_m_per_rad if spec.shaft_stiffness_n_m_per_rad > 0 else 0.0
    else:
        P[_KP], P[_KI] = i_eq * 2.0 * omega_c, i_eq * omega_c ** 2
    npair = g.z1 * g.z2 // math.gcd(g.z1, g.z2)
    j = np.arange(npair)
    ftab = spec.pinion_tooth_factor[j % g.z1] * spec.wheel_tooth_factor[j % g.z2]
    P[_TOOTH] = 0.0 if np.all(ftab == 1.0) else 1.0
    start, end = spec.tooth_factor_window
    P[_WIN_LO], P[_WIN_HI] = start * spec.engagement_rad, end * spec.engagement_rad
    P[_WIN_RAMP] = TOOTH_WINDOW_RAMP * spec.engagement_rad
    P[_NPAIR], P[_INV_NPAIR] = npair, 1.0 / npair
    te = _pack_transmission_error(spec.transmission_error, g.z1)
    return tuple(float(v) for v in P), kp, np.ascontiguousarray(ftab, dtype=float), te


def _pack_transmission_error(terms, z1):
    """TE table for :func:`_te`: rows grouped by (angle, base multiplier), harmonic k ascending.

    A pinion term with multiplier k*z1 is harmonic k of the mesh angle z1*theta1;
    another integer multiplier n is harmonic n of the shaft angle; any other
    multiplier is its own group.
    """
    rows = []
    for term in terms:
        basis = 0.0 if term.angle == 'pinion' else 1.0
        m = term.multiplier
        if basis == 0.0 and m >= z1 and float(m / z1).is_integer():
            base, k = float(z1), m / z1
        elif m >= 1.0 and float(m).is_integer():
            base, k = 1.0, m
        else:
            base, k = m, 1.0
        rows.append([basis, base, k, term.amplitude_drive_m, math.cos(term.phase_drive_rad),
                     math.sin(term.phase_drive_rad), term.amplitude_back_m,
                     math.cos(term.phase_back_rad), math.sin(term.phase_back_rad),
                     1.0 if term.shifts_contact else 0.0, 0.0])
    rows.sort(key=lambda r: (r[_TE_BASIS], r[_TE_BASE], r[_TE_K]))
    te = np.zeros((len(rows), _TE_NCOL))
    for n, row in enumerate(rows):
        te[n] = row
        te[n, _TE_GROUP] = 1.0 if n == 0 or (rows[n - 1][_TE_BASIS], rows[n - 1][_TE_BASE]) != (
            row[_TE_BASIS], row[_TE_BASE]) else 0.0
    return te


def substeps_for(spec, sample_rate_hz, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ,
                 omega_h_max=OMEGA_H_MAX):
    """RK4 steps per output sample so that omega_max * h <= omega_h_max.

    omega_max is the largest of the mesh natural frequency sqrt(k_max/m_e), the
    input-shaft torsional mode sqrt(k_s (1/I_m + 1/I1)) and the speed loop.
    """
    omega = spec.mesh_natural_frequency_rad_s
    if spec.motor_inertia_kg_m2 > 0.0:
        omega = max(omega, math.sqrt(spec.shaft_stiffness_n_m_per_rad * (
            1.0 / spec.motor_inertia_kg_m2 + 1.0 / spec.pinion_inertia_kg_m2)))
    omega = max(omega, 2.0 * math.pi * speed_loop_bandwidth_hz)
    return max(1, int(math.ceil(omega / (sample_rate_hz * omega_h_max))))


def _te_at(spec, th1, th2, w1, w2, flank):
    e = 0.0
    ed = 0.0
    for term in spec.transmission_error:
        ang, w = (th1, w1) if term.angle == 'pinion' else (th2, w2)
        amp, ph = ((term.amplitude_drive_m, term.phase_drive_rad) if flank == 'drive'
                   else (term.amplitude_back_m, term.phase_back_rad))
        e += amp * math.sin(term.multiplier * ang + ph)
        ed += amp * term.multiplier * math.cos(term.multiplier * ang + ph) * w
    return e, ed


def static_rolling_state(spec, pinion_speed_rad_s, input_torque_nm, pinion_angle_rad=0.0):
    """State vector in steady rolling at static equilibrium (no start transient).

    The mesh carries ``F = T_in / rb1`` with the static deflection ``F / k(theta1)``
    on top of the half backlash and the transmission error; the wheel turns at
    ``(rb1 w1 - e_d') / rb2``.
    """
    g = spec.geometry
    force = input_torque_nm / g.rb1
    th2 = g.rb1 * pinion_angle_rad / g.rb2
    w2 = pinion_speed_rad_s * g.rb1 / g.rb2
    for _ in range(3):
        shift = float(spec.contact_shift_m(pinion_angle_rad, th2))
        k0 = float(spec.mesh_stiffness(pinion_angle_rad - shift / g.rb1))
        e, ed = _te_at(spec, pinion_angle_rad, th2, pinion_speed_rad_s, w2, 'drive')
        dte = spec.half_backlash_m + e + force / k0
        th2 = (g.rb1 * pinion_angle_rad - dte) / g.rb2
        w2 = (g.rb1 * pinion_speed_rad_s - ed) / g.rb2
    y = np.array([pinion_angle_rad, th2, pinion_speed_rad_s, w2, pinion_angle_rad,
                  pinion_speed_rad_s])
    if spec.motor_inertia_kg_m2 > 0.0 and spec.shaft_stiffness_n_m_per_rad > 0.0:
        y[4] += input_torque_nm / spec.shaft_stiffness_n_m_per_rad
    return y


class SimulationResult:
    """Output of :func:`simulate`: ``time_s`` and one array per channel of CHANNELS.

    Index by channel name (``res['dte[m]']``); ``res.data`` is the (n, len(CHANNELS))
    array; ``res.spec`` the PlantSpec; ``res.substeps`` the RK4 steps per sample.
    """

    def __init__(self, time_s, data, spec, sample_rate_hz, substeps):
        self.time_s = time_s
        self.data = data
        self.spec = spec
        self.sample_rate_hz = sample_rate_hz
        self.substeps = substeps
        self._index = {name: i for i, name in enumerate(CHANNELS)}

    def __getitem__(self, channel):
        try:
            return self.data[:, self._index[channel]]
        except KeyError:
            raise KeyError('unknown channel {!r}; channels: {}'.format(channel, CHANNELS)) from None

    def keys(self):
        """Channel names (CHANNELS)."""
        return CHANNELS

    def __contains__(self, channel):
        return channel in self._index

    def __len__(self):
        return self.data.shape[0]

    def mesh_deflection_m(self):
        """Elastic mesh deflection (dte - e_d - b_act/2) [m]: the DTE without the backlash offset.

        Positive in drive-flank contact; it is what Table 5's "maximum DTE" compares
        (docs/validation.md).
        """
        e = self.spec.transmission_error_m(self['pinion_angle[rad]'], self['wheel_angle[rad]'])
        return self['dte[m]'] - e - self.spec.half_backlash_m


def _number(name, value, low, high, unit):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, value, 'a number in [{:g}, {:g}] {}'.format(low, high, unit))
    value = float(value)
    if not (math.isfinite(value) and low <= value <= high):
        raise ParameterError(name, value, 'a finite number in [{:g}, {:g}] {}'.format(low, high, unit))
    return value


def _per_sample(name, value, n, low, high, unit):
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        _number(name, float(arr), low, high, unit)
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(name, 'array of shape {}'.format(arr.shape),
                             'a scalar or an array of {} samples'.format(n))
    bad = ~np.isfinite(arr) | (arr < low) | (arr > high)
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError('{}[{}]'.format(name, i), float(arr[i]),
                             'finite values in [{:g}, {:g}] {}'.format(low, high, unit))
    return np.ascontiguousarray(arr)


_TORQUE_LIMIT_NM = 1.0e4
_SPEED_LIMIT_RAD_S = 1.0e4


class PlantStepper:
    """Incremental plant for real-time use: keeps the state between ``advance`` calls.

    Parameters
    ----------
    model : GearPairModel
    sample_rate_hz : float
        Output sample rate (50 kHz on the bench).
    input_torque_nm, pinion_speed_rpm : float
        Operating point the stiffness is built for (temperature, Eq. 1) and the
        initial steady-rolling state (static equilibrium).
    substeps : int, optional
        RK4 steps per output sample; default from :func:`substeps_for`.
    speed_loop_bandwidth_hz : float
        Bandwidth of the virtual speed loop used when ``speed_reference_rad_s`` is given.
    initial_pinion_angle_rad : float
        theta1 at the start.
    angle_lock : bool
        Integral action of the speed loop on the angle error (a replay that
        must follow a measured angle whatever the torque balance).
    """

    def __init__(self, model, sample_rate_hz=50_000, input_torque_nm=5.0, pinion_speed_rpm=600.0,
                 substeps=None, speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ,
                 initial_pinion_angle_rad=0.0, angle_lock=False, drive_loop='motor'):
        self.model = model
        if drive_loop not in DRIVE_LOOPS:
            raise ParameterError('drive_loop', drive_loop, 'one of ' + ', '.join(DRIVE_LOOPS))
        self.drive_loop = drive_loop
        self.sample_rate_hz = _number('sample_rate_hz', sample_rate_hz, 1.0, 1e7, 'Hz')
        self.speed_loop_bandwidth_hz = _number('speed_loop_bandwidth_hz', speed_loop_bandwidth_hz,
                                               0.1, 1000.0, 'Hz')
        if substeps is not None:
            substeps = int(_number('substeps', substeps, 1, 10_000, 'RK4 steps per sample'))
        self._fixed_substeps = substeps
        self.time_s = 0.0
        self.angle_lock = bool(angle_lock)
        self._thref = np.zeros(2)       # [reference angle, integral of the angle error]
        self._v_last = None             # mesh speed at the last output sample (sampled acceleration)
        self._u_last = None             # mesh deflection speed at the last output sample
        self._loop_on = False
        self.set_operating_point(input_torque_nm, pinion_speed_rpm)
        omega1 = self.pinion_speed_rpm * math.pi / 30.0
        self._y = static_rolling_state(self.spec, omega1, self.input_torque_nm,
                                       _number('initial_pinion_angle_rad', initial_pinion_angle_rad,
                                               -1e9, 1e9, 'rad'))

    def set_operating_point(self, input_torque_nm, pinion_speed_rpm):
        """Rebuild the stiffness (temperature, off-line meshing) for a new load/speed; state kept."""
        self.apply_spec(self.model.build_spec(input_torque_nm, pinion_speed_rpm))

    def apply_spec(self, spec):
        """Integrate on with ``spec`` (``model.build_spec`` of an operating point, built ahead); state kept."""
        self.spec = spec
        self.input_torque_nm = self.spec.input_torque_nm
        self.pinion_speed_rpm = self.spec.pinion_speed_rpm
        self._P, self._kp, self._ftab, self._te = pack_spec(self.spec, self.speed_loop_bandwidth_hz,
                                                            self.angle_lock, self.drive_loop)
        self._advance = _ADVANCE[kernel_build(self._P)]
        # the transmission error's angles, sines and cosines between calls; exact at the next step
        self._trig = np.zeros((self._te.shape[0] + 1, _TRIG_NCOL))
        self.substeps = self._fixed_substeps or substeps_for(
            self.spec, self.sample_rate_hz, self.speed_loop_bandwidth_hz)

    def get_state(self):
        """Dict of the state (STATE_KEYS, ``speed_reference_angle_rad``, ``angle_error_integral_rad_s``,
        ``last_mesh_speed_m_s`` (None at a run's start), ``speed_loop_on``, ``time_s``)."""
        state = {k: float(v) for k, v in zip(STATE_KEYS, self._y)}
        state['speed_reference_angle_rad'] = float(self._thref[0])
        state['angle_error_integral_rad_s'] = float(self._thref[1])
        state['last_mesh_speed_m_s'] = self._v_last      # None at the start of a run
        state['last_deflection_speed_m_s'] = self._u_last
        state['speed_loop_on'] = self._loop_on
        state['time_s'] = self.time_s
        return state

    def set_state(self, state):
        """Restore a state from :meth:`get_state` (unknown keys raise ParameterError)."""
        known = set(STATE_KEYS) | {'speed_reference_angle_rad', 'angle_error_integral_rad_s', 'speed_loop_on',
                                   'time_s', 'last_mesh_speed_m_s', 'last_deflection_speed_m_s'}
        for key in state:
            if key not in known:
                raise ParameterError('state.' + str(key), state[key], 'one of ' + ', '.join(sorted(known)))
        for i, key in enumerate(STATE_KEYS):
            if key in state:
                self._y[i] = _number('state.' + key, state[key], -1e12, 1e12, '')
        if 'speed_reference_angle_rad' in state:
            self._thref[0] = float(state['speed_reference_angle_rad'])
        if 'angle_error_integral_rad_s' in state:
            self._thref[1] = float(state['angle_error_integral_rad_s'])
        if 'speed_loop_on' in state:
            self._loop_on = bool(state['speed_loop_on'])
        if 'time_s' in state:
            self.time_s = float(state['time_s'])
        self._trig[-1, 0] = 0.0       # the transmission error's sines and cosines anew at the next step
        # the sampled acceleration's memory: given, or none (a new state is a new start)
        last = state.get('last_mesh_speed_m_s')
        self._v_last = None if last is None else _number('state.last_mesh_speed_m_s', last, -1e6, 1e6, 'm/s')
        last = state.get('last_deflection_speed_m_s', last)
        self._u_last = None if last is None else _number('state.last_deflection_speed_m_s', last, -1e6, 1e6,
                                                         'm/s')

    def warm_up(self):
        """Load (or compile) the numba kernel now, on a copy of the state: the state is unchanged.

        The first call of the cached kernel in a process takes about 0.1 s; a
        real-time plant calls this before its first block.
        """
        self._advance(self._y.copy(), self._thref.copy(), self._trig.copy(), 1.0 / self.sample_rate_hz,
                      self.substeps, self._P, self._kp, self._ftab, self._te, np.zeros(1), np.zeros(1), np.zeros(1),
                      False, np.empty((1, len(CHANNELS))))

    def advance(self, n_samples, drive_torque_nm, load_torque_nm, speed_reference_rad_s=None):
        """Integrate ``n_samples`` output samples.

        Parameters
        ----------
        n_samples : int
        drive_torque_nm : float or array (n_samples,)
            Torque of the drive on the input shaft [N m] (feed-forward when the speed
            loop is on), held over each sample.
        load_torque_nm : float or array (n_samples,)
            Brake's resisting torque on the wheel, >= 0 [N m]; applied as
            ``-load * tanh(wheel_speed / 0.5 rad/s)``.
        speed_reference_rad_s : float or array (n_samples,), optional
            Pinion speed reference [rad/s]: switches the virtual speed loop on (the
            model's driven shaft follows its integral, the reference angle, which
            starts at the current angle when the loop is switched on).

        Returns
        -------
        ndarray (n_samples, len(CHANNELS))
            Row s is the plant at ``time_s + s / sample_rate_hz`` (before the step).
        """
        n = int(_number('n_samples', n_samples, 0, 1e9, 'samples'))
        drive = _per_sample('drive_torque_nm', drive_torque_nm, n, -_TORQUE_LIMIT_NM,
                            _TORQUE_LIMIT_NM, 'N m')
        load = _per_sample('load_torque_nm', load_torque_nm, n, 0.0, _TORQUE_LIMIT_NM, 'N m (>= 0)')
        if speed_reference_rad_s is None:
            wref = np.zeros(n)
            self._loop_on = False
        else:
            wref = _per_sample('speed_reference_rad_s', speed_reference_rad_s, n,
                               -_SPEED_LIMIT_RAD_S, _SPEED_LIMIT_RAD_S, 'rad/s')
            if not self._loop_on:
                # the loop's angle: the motor's on the bench, about the pinion's with angle_lock (pack_spec)
                motor = self.spec.motor_inertia_kg_m2 > 0.0 and not self.angle_lock and self.drive_loop == 'motor'
                self._thref[0] = self._y[4] if motor else self._y[0]
                self._thref[1] = 0.0
                self._loop_on = True
        out = np.empty((n, len(CHANNELS)))
        rate_end = self._advance(self._y, self._thref, self._trig, 1.0 / self.sample_rate_hz, self.substeps,
                                 self._P, self._kp, self._ftab, self._te, drive, load, wref, self._loop_on, out)
        if not np.all(np.isfinite(self._y)):
            raise FloatingPointError('the integration diverged (non-finite state); '
                                     'reduce the RK4 step (substeps) or check the parameters')
        self._sampled_acceleration(out, rate_end)
        self.time_s += n / self.sample_rate_hz
        return out

    def _sampled_acceleration(self, out, rate_end):
        """``dte_accel`` as the DAQ samples it: the mean over +-1 sample, ``(v[s+1] - v[s-1]) / 2 dt``
        of the mesh speed ``v = rb1 w1 - rb2 w2``; ``deflection_accel`` the same of the
        deflection speed ``v - de/dt`` (the flank in contact; the driving flank when separated;
        ``rate_end`` the kernel's de/dt at the end state).

        A point sample of the mesh acceleration would alias its high mesh harmonics (the
        stiffness table's kinks give corners): at 600 rpm the 238th, at 49.98 kHz, folds onto
        20 Hz, pinion order 2 and its sidebands. Averaged over two samples (the DAQ's
        anti-aliasing, nulls at fs/2 and fs) the passband is kept within 0.2 % at 840 Hz.
        The first sample of a run has no predecessor: one-sided there.
        """
        if out.shape[0] == 0:
            return
        g = self.spec.geometry
        v_end = g.rb1 * self._y[2] - g.rb2 * self._y[3]
        self._v_last, self._u_last = _sampled_accelerations(
            out, g.rb1, g.rb2, v_end, v_end - rate_end, math.nan if self._v_last is None else self._v_last,
            math.nan if self._u_last is None else self._u_last, float(self.sample_rate_hz),
            bool(self.spec.transmission_error))


@njit(cache=True)
def _sampled_accelerations(out, rb1, rb2, v_end, u_end, v_last, u_last, fs, deflection):
    """In place in the kernel's ``out``: column 13 = the point acceleration of column 6; column 6 =
    ``(v[s+1] - v[s-1]) fs / 2`` of ``v = rb1 w1 - rb2 w2`` (``v[n] = v_end``, ``v[-1] = v_last``;
    one-sided ``(v[1] - v[0]) fs`` at the first sample when ``v_last`` is NaN, a run's start);
    column 12 the same of ``u = v - column 12`` (the TE rate; ``u_end``, ``u_last``) when
    ``deflection``, else column 6. Returns (v[n-1], u[n-1])."""
    n = out.shape[0]
    half = 0.5 * fs
    v_prev = v_last
    u_prev = u_last
    v = rb1 * out[0, 2] - rb2 * out[0, 3]
    u = v - out[0, 12]
    for s in range(n):
        if s + 1 < n:
            v_next = rb1 * out[s + 1, 2] - rb2 * out[s + 1, 3]
            u_next = v_next - out[s + 1, 12]
        else:
            v_next = v_end
            u_next = u_end
        out[s, 13] = out[s, 6]
        if math.isnan(v_prev):
            out[s, 6] = (v_next - v) * fs
        else:
            out[s, 6] = (v_next - v_prev) * half
        if not deflection:
            out[s, 12] = out[s, 6]
        elif math.isnan(u_prev):
            out[s, 12] = (u_next - u) * fs
        else:
            out[s, 12] = (u_next - u_prev) * half
        v_prev, v = v, v_next
        u_prev, u = u, u_next
    return v_prev, u_prev if deflection else v_prev


def simulate(model, duration_s, pinion_speed_rpm, input_torque_nm, sample_rate_hz=50_000, *,
             speed_reference_rad_s=None, drive_torque_nm=None, load_torque_nm=None,
             initial_pinion_angle_rad=0.0, substeps=None,
             speed_loop_bandwidth_hz=DEFAULT_SPEED_LOOP_BANDWIDTH_HZ):
    """Simulate the gear pair in steady rolling (batch API).

    The pinion is driven by the virtual speed loop at ``pinion_speed_rpm`` with the
    feed-forward ``input_torque_nm``; the wheel carries the brake load
    ``input_torque_nm * z2/z1``; the run starts from static equilibrium in steady
    rolling (:func:`static_rolling_state`). Measured replays pass per-sample
    arrays instead: ``speed_reference_rad_s``, ``drive_torque_nm`` (feed-forward),
    ``load_torque_nm``.

    Parameters
    ----------
    model : GearPairModel
    duration_s : float
        Simulated time [s] (> 0).
    pinion_speed_rpm, input_torque_nm : float
        Operating point (stiffness, temperature, initial state, default inputs).
    sample_rate_hz : float
        Output sample rate [Hz].

    Returns
    -------
    SimulationResult
    """
    duration_s = _number('duration_s', duration_s, 1e-9, 1e5, 's')
    stepper = PlantStepper(model, sample_rate_hz, input_torque_nm, pinion_speed_rpm, substeps,
                           speed_loop_bandwidth_hz, initial_pinion_angle_rad)
    n = int(round(duration_s * stepper.sample_rate_hz))
    spec = stepper.spec
    z1, z2 = spec.geometry.z1, spec.geometry.z2
    if speed_reference_rad_s is None:
        speed_reference_rad_s = stepper.pinion_speed_rpm * math.pi / 30.0
    if drive_torque_nm is None:
        drive_torque_nm = stepper.input_torque_nm
    if load_torque_nm is None:
        load_torque_nm = stepper.input_torque_nm * z2 / z1
    data = stepper.advance(n, drive_torque_nm, load_torque_nm, speed_reference_rad_s)
    time_s = np.arange(n) / stepper.sample_rate_hz
    return SimulationResult(time_s, data, spec, stepper.sample_rate_hz, stepper.substeps)

"""How far contact extends beyond A and B under load: the equations of off-line meshing.

The effect that switches them on is :mod:`gear_model.effects.offline_meshing`.

Sections 3.1-3.4 of the paper. Under load the soft POM teeth deflect so that
contact starts before the theoretical start A (premature tip contact, PTC,
the wheel's tip on the pinion's flank) and ends after the theoretical end B
(extended tip contact, ETC, the pinion's tip on the wheel's flank).

* Eq. (5), Koffi et al.'s empirical fit, in its native imperial units:
  Delta_s = 0.131 E2^-0.34 (z2 sqrt(w P cos a))^0.7 (z2/z1)^-0.55 with
  w = tangential load per face width [lbf/in], P = 25.4 / m[mm] the diametral
  pitch [1/in], E2 the POM modulus [psi]; Delta_s is a fraction of the
  circular pitch.
* Eq. (6): Delta_s_i = Delta_s (E_T1/E_T2)^tau_i p, tau_1 = -0.05 (pinion
  tip, ETC at B), tau_2 = -0.11 (wheel tip, PTC at A), p = pi m the circular
  pitch [m]. Delta_s_i is the length along the line of action between the
  theoretical point (A or B) and the projection of the real one (A*, B*).
  E_T1/E_T2 is taken as stiff/soft (the paper: swap the moduli when the
  pinion is the softer gear).
* Eqs. (7)-(10): rotation of the wheel during PTC (gamma, pinion
  theta = gamma i) and of the pinion during ETC (theta_1, wheel
  gamma_1 = theta_1 / i), with i = z2/z1.
* Eqs. (23)-(24): a pair's stiffness rises linearly from 0 at its real start
  (A') to its potential-energy value at A and falls linearly from B to 0 at
  its real end (B'), on the pinion-angle axis (wheel angles converted by i).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from gear_model.physics.materials import operating_temperature
from gear_model.physics.parameters import ParameterError

__all__ = ['RealContactPath', 'koffi_delta_s_fraction', 'contact_extensions_m',
           'premature_contact_wheel_angle_rad', 'extended_contact_pinion_angle_rad',
           'real_contact_path', 'max_input_torque_nm', 'ramp_profile']

PA_PER_PSI = 6894.757293168
NEWTON_PER_LBF = 4.4482216152605
METRE_PER_INCH = 0.0254
TAU_PINION_TIP = -0.05   # Eq. (6), i = 1: Delta_s1, extended contact at B
TAU_WHEEL_TIP = -0.11    # Eq. (6), i = 2: Delta_s2, premature contact at A
MAX_REAL_CONTACT_RATIO = 2.0


def koffi_delta_s_fraction(input_torque_nm, geometry, soft_modulus_pa):
    """Contact-path extension Delta_s as a fraction of the circular pitch, Eq. (5).

    Parameters
    ----------
    input_torque_nm : float
        Pinion torque [N m]; the unit load is w = T1 / (r1 b).
    geometry : GearGeometry
    soft_modulus_pa : float
        Young's modulus of the plastic gear E_T2 [Pa].
    """
    tangential_load_n = input_torque_nm / geometry.r1
    w_lbf_per_in = (tangential_load_n / NEWTON_PER_LBF) / (geometry.face_width_m / METRE_PER_INCH)
    diametral_pitch_1_in = 25.4 / (geometry.module_m * 1e3)
    modulus_psi = soft_modulus_pa / PA_PER_PSI
    z1, z2 = geometry.z1, geometry.z2
    return (0.131 * modulus_psi ** -0.34
            * (z2 * math.sqrt(w_lbf_per_in * diametral_pitch_1_in
                              * math.cos(geometry.pressure_angle_rad))) ** 0.7
            * (z2 / z1) ** -0.55)


def contact_extensions_m(input_torque_nm, geometry, pinion_modulus_pa, wheel_modulus_pa):
    """(Delta_s1, Delta_s2) [m] along the line of action beyond B and before A, Eq. (6)."""
    soft, stiff = sorted((pinion_modulus_pa, wheel_modulus_pa))
    fraction = koffi_delta_s_fraction(input_torque_nm, geometry, soft)
    ratio = stiff / soft
    return (fraction * ratio ** TAU_PINION_TIP * geometry.circular_pitch_m,
            fraction * ratio ** TAU_WHEEL_TIP * geometry.circular_pitch_m)


def _tip_rotation_rad(distance_to_pitch_point_m, tip_radius_m, working_pressure_angle_rad,
                      extension_m):
    """Solve Eqs. (7)/(9) for the rotation of the gear whose tip slides off the path.

    beta = asin(s sin(pi/2 + a0) / r_a); angle OAH = pi - beta - (a0 + pi/2);
    angle A*AA' = pi - OAH - (pi - g)/2; g r_a cos(A*AA') = Delta_s.
    """
    if extension_m <= 0.0:
        return 0.0
    beta = math.asin(distance_to_pitch_point_m * math.sin(math.pi / 2 + working_pressure_angle_rad)
                     / tip_radius_m)
    angle_oah = math.pi - beta - (working_pressure_angle_rad + math.pi / 2)

    def residual(g):
        return g * tip_radius_m * math.cos(math.pi - angle_oah - (math.pi - g) / 2) - extension_m

    upper = angle_oah  # the projection grows monotonically up to here (chord at 45 deg+)
    if residual(upper) < 0.0:
        raise ParameterError('input_torque_nm', extension_m,
                             'gives a contact extension [m] beyond the reach of the tip circle '
                             '(Eqs. 7/9); lower the torque')
    return brentq(residual, 0.0, upper, xtol=1e-15, rtol=1e-13)


def premature_contact_wheel_angle_rad(geometry, delta_s2_m):
    """Wheel rotation gamma during premature contact (PTC), Eq. (7) [rad]."""
    return _tip_rotation_rad(geometry.oa_m, geometry.ra2, geometry.working_pressure_angle_rad,
                             delta_s2_m)


def extended_contact_pinion_angle_rad(geometry, delta_s1_m):
    """Pinion rotation theta_1 during extended contact (ETC), Eq. (9) [rad]."""
    return _tip_rotation_rad(geometry.ob_m, geometry.ra1, geometry.working_pressure_angle_rad,
                             delta_s1_m)


@dataclass(frozen=True)
class RealContactPath:
    """Real contact path of one operating point (sections 3.1-3.2).

    Attributes
    ----------
    delta_s_fraction : float
        Eq. (5) [-] (fraction of the circular pitch).
    delta_s1_m, delta_s2_m : float
        Eq. (6) extensions along the line of action beyond B and before A [m].
    ptc_wheel_angle_rad, ptc_pinion_angle_rad : float
        gamma (Eq. 7) and theta = gamma i (Eq. 8).
    etc_pinion_angle_rad, etc_wheel_angle_rad : float
        theta_1 (Eq. 9) and gamma_1 = theta_1 / i (Eq. 10).
    theoretical_engagement_rad, engagement_rad : float
        Pinion rotation A -> B and A' -> B'.
    contact_ratio_theoretical, contact_ratio_real : float
        Engagement over the pinion pitch angle 2 pi / z1.
    """

    delta_s_fraction: float
    delta_s1_m: float
    delta_s2_m: float
    ptc_wheel_angle_rad: float
    ptc_pinion_angle_rad: float
    etc_pinion_angle_rad: float
    etc_wheel_angle_rad: float
    theoretical_engagement_rad: float
    engagement_rad: float
    contact_ratio_theoretical: float
    contact_ratio_real: float


def _real_contact_path_unchecked(geometry, input_torque_nm, pinion_modulus_pa, wheel_modulus_pa):
    soft = min(pinion_modulus_pa, wheel_modulus_pa)
    fraction = koffi_delta_s_fraction(input_torque_nm, geometry, soft)
    delta_s1, delta_s2 = contact_extensions_m(input_torque_nm, geometry, pinion_modulus_pa,
                                              wheel_modulus_pa)
    gamma = premature_contact_wheel_angle_rad(geometry, delta_s2)
    theta_1 = extended_contact_pinion_angle_rad(geometry, delta_s1)
    ptc_pinion = gamma * geometry.gear_ratio
    theoretical = geometry.theoretical_engagement_rad
    engagement = ptc_pinion + theoretical + theta_1
    pitch = geometry.pinion_pitch_angle_rad
    return RealContactPath(
        delta_s_fraction=fraction, delta_s1_m=delta_s1, delta_s2_m=delta_s2,
        ptc_wheel_angle_rad=gamma, ptc_pinion_angle_rad=ptc_pinion,
        etc_pinion_angle_rad=theta_1, etc_wheel_angle_rad=theta_1 / geometry.gear_ratio,
        theoretical_engagement_rad=theoretical, engagement_rad=engagement,
        contact_ratio_theoretical=theoretical / pitch, contact_ratio_real=engagement / pitch)


def _real_contact_ratio(params, geometry, input_torque_nm, pinion_speed_rpm,
                        temperature_softening):
    temps = operating_temperature(params, input_torque_nm, pinion_speed_rpm,
                                  temperature_softening)
    return _real_contact_path_unchecked(geometry, input_torque_nm, temps.pinion_modulus_pa,
                                      temps.wheel_modulus_pa).contact_ratio_real


def max_input_torque_nm(params, geometry, pinion_speed_rpm, temperature_softening=True):
    """Largest input torque [N m] whose real contact ratio stays below 2.

    Also bounded by the root-temperature limit of Eq. (1)
    (``temperature.max_root_temperature_c``).
    """
    def allowed(torque):
        try:
            return _real_contact_ratio(params, geometry, torque, pinion_speed_rpm,
                                       temperature_softening) < MAX_REAL_CONTACT_RATIO
        except ParameterError:
            return False  # beyond the root-temperature limit

    lower, upper = 0.0, 1.0
    while allowed(upper):
        lower, upper = upper, 2.0 * upper
        if upper > 1e6:
            return math.inf
    for _ in range(50):  # bisection: the boundary may be the temperature limit
        mid = 0.5 * (lower + upper)
        lower, upper = (mid, upper) if allowed(mid) else (lower, mid)
    return lower


def real_contact_path(params, geometry, input_torque_nm, pinion_speed_rpm, pinion_modulus_pa,
                      wheel_modulus_pa, temperature_softening=True):
    """Real contact path at one operating point, Eqs. (5)-(10).

    Parameters
    ----------
    params : GearPairParameters
    geometry : GearGeometry
    input_torque_nm, pinion_speed_rpm : float
        Operating point (speed only enters through the moduli, and the
        maximum torque reported in the error).
    pinion_modulus_pa, wheel_modulus_pa : float
        Moduli at the operating temperature (Eq. 2).
    temperature_softening : bool
        How the moduli were obtained (for the maximum-torque search).

    Raises
    ------
    ParameterError
        ``input_torque_nm`` whose real contact ratio reaches 2: the
        single/double-tooth superposition (Eq. 13) is no longer valid.
    """
    result = _real_contact_path_unchecked(geometry, input_torque_nm, pinion_modulus_pa,
                                        wheel_modulus_pa)
    if result.contact_ratio_real >= MAX_REAL_CONTACT_RATIO:
        limit = max_input_torque_nm(params, geometry, pinion_speed_rpm, temperature_softening)
        raise ParameterError(
            'input_torque_nm', input_torque_nm,
            f'the real contact ratio reaches {result.contact_ratio_real:.4f} >= 2 at '
            f'{pinion_speed_rpm} rpm, where the off-line meshing model (Eqs. 5-13) is not '
            f'valid; the maximum torque allowed is {limit:.3f} N m')
    return result


def ramp_profile(pair_angle_rad, ptc_angle_rad, theoretical_engagement_rad, etc_angle_rad):
    """Theoretical contact angle and stiffness ramp factor along a pair's engagement.

    Eqs. (23)-(24): linear ramps 0 -> 1 over the premature contact
    [0, ptc] and 1 -> 0 over the extended contact after B.

    Parameters
    ----------
    pair_angle_rad : ndarray
        Pinion angle from the pair's real start of contact A' [rad].
    ptc_angle_rad, theoretical_engagement_rad, etc_angle_rad : float
        Pinion angles of PTC, A -> B, ETC.

    Returns
    -------
    theoretical_angle_rad : ndarray
        Pinion angle from A, clipped to [0, A->B] (the load point used by
        the potential-energy terms: A during PTC, B during ETC).
    ramp_factor : ndarray
        Multiplier of the potential-energy stiffness, in [0, 1].
    """
    phi = np.asarray(pair_angle_rad, float) - ptc_angle_rad
    theoretical = np.clip(phi, 0.0, theoretical_engagement_rad)
    factor = np.ones_like(phi)
    if ptc_angle_rad > 0.0:
        factor = np.where(phi < 0.0, 1.0 + phi / ptc_angle_rad, factor)
    if etc_angle_rad > 0.0:
        beyond = phi - theoretical_engagement_rad
        factor = np.where(beyond > 0.0, 1.0 - beyond / etc_angle_rad, factor)
    return theoretical, np.clip(factor, 0.0, 1.0)

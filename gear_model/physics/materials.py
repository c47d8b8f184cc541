"""Temperature of the POM wheel and its Young's modulus, Eqs. (1)-(2).

Eq. (1) is the VDI 2736 tooth-root temperature as printed in the paper
(without VDI's unit constants 136 and 17100, with the power P in W):

    theta_root = theta_0 + P mu H_V (k / (b z (v_t m_n)^0.75) + R / A) E_D^0.64

with b and m_n in mm, v_t in m/s and k in K (m/s)^0.75 mm^1.75 / W so that
the bracket is in K/W. z is the POM wheel's z2 = 37 (the text's "z = 3" is an
extraction error). P = T1 omega1 is the transmitted power and v_t the pitch
line speed. Eq. (2): E(T) = 3.494 - 0.0246 T GPa (T in degC).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from gear_model.physics.parameters import ParameterError

__all__ = ['OperatingTemperature', 'root_temperature_c', 'operating_temperature',
           'transmitted_power_w', 'pitch_line_speed_m_s']


def transmitted_power_w(input_torque_nm, pinion_speed_rpm):
    """Power through the mesh P = T1 omega1 [W]."""
    return input_torque_nm * pinion_speed_rpm * 2.0 * math.pi / 60.0


def pitch_line_speed_m_s(pinion_speed_rpm, pinion_pitch_radius_m):
    """Tangential speed on the pitch circle v_t = omega1 r1 [m/s]."""
    return pinion_speed_rpm * 2.0 * math.pi / 60.0 * pinion_pitch_radius_m


def _check_operating_point(input_torque_nm, pinion_speed_rpm):
    if not (math.isfinite(input_torque_nm) and input_torque_nm >= 0.0):
        raise ParameterError('input_torque_nm', input_torque_nm,
                             'must be a finite torque >= 0 N m on the pinion shaft')
    if not (math.isfinite(pinion_speed_rpm) and pinion_speed_rpm > 0.0):
        raise ParameterError('pinion_speed_rpm', pinion_speed_rpm,
                             'must be a finite speed > 0 rpm (Eq. 1 needs v_t > 0)')


def root_temperature_c(params, input_torque_nm, pinion_speed_rpm):
    """VDI 2736 tooth-root temperature of the POM wheel [degC], Eq. (1).

    Parameters
    ----------
    params : GearPairParameters
    input_torque_nm : float
        Torque on the pinion shaft [N m].
    pinion_speed_rpm : float
        Pinion speed [rpm] (> 0).

    Raises
    ------
    ParameterError
        Negative/non-finite torque, speed <= 0, or a temperature above
        ``temperature.max_root_temperature_c``.
    """
    _check_operating_point(input_torque_nm, pinion_speed_rpm)
    t = params.temperature
    power_w = transmitted_power_w(input_torque_nm, pinion_speed_rpm)
    speed_m_s = pitch_line_speed_m_s(pinion_speed_rpm, params.pinion.teeth * params.module_m / 2)
    face_width_mm = params.face_width_m * 1e3
    module_mm = params.module_m * 1e3
    plastic_teeth = _plastic_gear(params).teeth
    resistance_k_w = (t.heat_transfer_k_fu
                      / (face_width_mm * plastic_teeth * (speed_m_s * module_mm) ** 0.75)
                      + t.housing_resistance_k_m2_w / t.housing_area_m2)
    temperature_c = (t.ambient_c + power_w * t.friction_coefficient * t.loss_factor_hv
                     * resistance_k_w * t.relative_contact_time ** 0.64)
    if temperature_c > t.max_root_temperature_c:
        raise ParameterError(
            'input_torque_nm', input_torque_nm,
            f'gives a root temperature {temperature_c:.1f} degC at {pinion_speed_rpm} rpm, above '
            f'temperature.max_root_temperature_c = {t.max_root_temperature_c} degC (Eq. 1-2 '
            'validity); lower the torque or the speed')
    return temperature_c


def _plastic_gear(params):
    """The gear whose temperature Eq. (1) describes: the one with the softer material."""
    e1 = params.pinion_material.modulus_at_0c_pa
    e2 = params.wheel_material.modulus_at_0c_pa
    return params.wheel if e2 <= e1 else params.pinion


@dataclass(frozen=True)
class OperatingTemperature:
    """Temperatures and moduli at one operating point (Eqs. 1-2).

    Attributes
    ----------
    root_temperature_c : float
        Eq. (1) tooth-root temperature [degC].
    temperature_rise_k : float
        root temperature minus ambient [K].
    pinion_modulus_pa, wheel_modulus_pa : float
        Young's moduli used by the stiffness model [Pa] (both gears at the
        root temperature, or at ambient when softening is off).
    material_temperature_c : float
        Temperature at which the moduli were taken [degC].
    """

    root_temperature_c: float
    temperature_rise_k: float
    pinion_modulus_pa: float
    wheel_modulus_pa: float
    material_temperature_c: float


def operating_temperature(params, input_torque_nm, pinion_speed_rpm,
                          temperature_softening=True):
    """Root temperature and moduli at an operating point, Eqs. (1)-(2).

    With ``temperature_softening=False`` the moduli are taken at the ambient
    temperature (the paper's plain potential-energy method); the root
    temperature is still reported.
    """
    root_c = root_temperature_c(params, input_torque_nm, pinion_speed_rpm)
    material_c = root_c if temperature_softening else params.temperature.ambient_c
    return OperatingTemperature(
        root_temperature_c=root_c,
        temperature_rise_k=root_c - params.temperature.ambient_c,
        pinion_modulus_pa=params.pinion_material.youngs_modulus_pa(material_c),
        wheel_modulus_pa=params.wheel_material.youngs_modulus_pa(material_c),
        material_temperature_c=material_c)

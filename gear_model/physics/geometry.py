"""Spur-gear geometry of the pair, Eqs. (3)-(4), and the tooth profile.

Standard (unshifted) involute gears on the standard centre distance, so the
working pressure angle alpha_0 equals the pressure angle alpha. Radii in m,
angles in rad.

The tooth profile used by the stiffness integrals (docs/physics.md): the
involute from the tip circle down to the base circle, continued by a radial
line from the base circle to the root circle (the usual potential-energy
approximation when the base circle lies above the root circle, true for
z < 42 at 20 deg); when the root circle is above the base circle the involute
runs down to the root circle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_model.physics.parameters import ParameterError

__all__ = ['GearGeometry', 'mesh_frequency_hz', 'shaft_frequencies_hz', 'involute',
           'half_tooth_angle_rad']


def involute(pressure_angle_rad):
    """Involute function inv(a) = tan(a) - a."""
    return np.tan(pressure_angle_rad) - pressure_angle_rad


def half_tooth_angle_rad(teeth, pressure_angle_rad, radius_m, base_radius_m):
    """Half angular tooth thickness at ``radius_m`` on the involute [rad].

    psi(r) = pi / (2 z) + inv(alpha) - inv(alpha_r), cos(alpha_r) = r_b / r
    (standard tooth, thickness = half the circular pitch on the pitch circle).
    """
    alpha_r = np.arccos(np.clip(base_radius_m / np.asarray(radius_m, float), -1.0, 1.0))
    return np.pi / (2.0 * teeth) + involute(pressure_angle_rad) - involute(alpha_r)


def mesh_frequency_hz(pinion_speed_rpm, z1):
    """Mesh frequency f_m = z1 n1 / 60 [Hz] (210 Hz at 600 rpm, z1 = 21)."""
    return np.asarray(pinion_speed_rpm, float) * z1 / 60.0


def shaft_frequencies_hz(pinion_speed_rpm, z1, z2):
    """Pinion and wheel shaft rotation frequencies (f1, f2) [Hz] (10, 5.676 at 600 rpm)."""
    f1 = np.asarray(pinion_speed_rpm, float) / 60.0
    return f1, f1 * z1 / z2


@dataclass(frozen=True)
class GearGeometry:
    """Radii, line of action and contact ratio of the pair, Eqs. (3)-(4).

    Attributes
    ----------
    z1, z2 : int
        Tooth counts (pinion, wheel).
    module_m, face_width_m : float
    pressure_angle_rad, working_pressure_angle_rad : float
        alpha and alpha_0 (equal on the standard centre distance).
    r1, r2, rb1, rb2, ra1, ra2, rf1, rf2 : float
        Pitch, base, tip and root radii [m].
    centre_distance_m : float
    circular_pitch_m, base_pitch_m : float
    line_of_action_m : float
        |N1 N2| = a sin(alpha_0), the tangent length between the base circles.
    oa_m, ob_m : float
        |OA| (pitch point to the start of contact A, the wheel's tip) and
        |OB| (pitch point to the end of contact B, the pinion's tip) [m],
        Eqs. (3)-(4) in their standard cos(alpha) form times the base pitch.
    oa_printed_m, ob_printed_m : float
        The same with the paper's printed ``cos^2(alpha) tan(alpha_0)``.
    contact_ratio : float
        Theoretical contact ratio (|OA| + |OB|) / p_b (1.634 for 21/37).
    contact_ratio_printed_formula : float
        The paper's printed Eqs. (3)-(4) taken literally (1.836 for 21/37).
    gear_ratio : float
        z2 / z1.
    """

    z1: int
    z2: int
    module_m: float
    face_width_m: float
    pressure_angle_rad: float
    working_pressure_angle_rad: float
    r1: float
    r2: float
    rb1: float
    rb2: float
    ra1: float
    ra2: float
    rf1: float
    rf2: float
    centre_distance_m: float
    circular_pitch_m: float
    base_pitch_m: float
    line_of_action_m: float
    oa_m: float
    ob_m: float
    oa_printed_m: float
    ob_printed_m: float
    contact_ratio: float
    contact_ratio_printed_formula: float
    gear_ratio: float

    @classmethod
    def from_parameters(cls, p):
        """Geometry of a :class:`~gear_model.physics.parameters.GearPairParameters`.

        Raises
        ------
        ParameterError
            Contact ratio outside [1, 2) or tip interference (the contact path
            leaves the tangent segment N1 N2).
        """
        z1, z2, m = p.pinion.teeth, p.wheel.teeth, p.module_m
        alpha = p.pressure_angle_rad
        alpha_0 = alpha  # standard centre distance
        ha, hf = p.addendum_coefficient, p.dedendum_coefficient
        r1, r2 = z1 * m / 2.0, z2 * m / 2.0
        base_pitch = math.pi * m * math.cos(alpha)

        def approach(z, printed):
            # Eqs. (3)-(4): distance from the pitch point in base pitches
            factor = math.cos(alpha) ** 2 if printed else math.cos(alpha)
            return z / (2.0 * math.pi * math.cos(alpha)) * (
                math.sqrt((1.0 + 2.0 * ha / z) ** 2 - math.cos(alpha) ** 2)
                - factor * math.tan(alpha_0))

        oa, ob = approach(z2, False) * base_pitch, approach(z1, False) * base_pitch
        oa_p, ob_p = approach(z2, True) * base_pitch, approach(z1, True) * base_pitch
        contact_ratio = (oa + ob) / base_pitch
        centre = r1 + r2
        loa = centre * math.sin(alpha_0)
        if oa >= r1 * math.sin(alpha_0) or ob >= r2 * math.sin(alpha_0):
            raise ParameterError('gear_pair.addendum_coefficient', ha,
                                 'tip interference: the contact path A-B leaves the tangent '
                                 'segment N1-N2; lower the addendum or use more teeth')
        if not 1.0 <= contact_ratio < 2.0:
            raise ParameterError('gear_pair.addendum_coefficient', ha,
                                 f'gives a theoretical contact ratio {contact_ratio:.4f}; the '
                                 'model needs 1 <= contact ratio < 2 (Eq. 13)')
        return cls(
            z1=z1, z2=z2, module_m=m, face_width_m=p.face_width_m,
            pressure_angle_rad=alpha, working_pressure_angle_rad=alpha_0,
            r1=r1, r2=r2, rb1=r1 * math.cos(alpha), rb2=r2 * math.cos(alpha),
            ra1=r1 + ha * m, ra2=r2 + ha * m, rf1=r1 - hf * m, rf2=r2 - hf * m,
            centre_distance_m=centre, circular_pitch_m=math.pi * m, base_pitch_m=base_pitch,
            line_of_action_m=loa, oa_m=oa, ob_m=ob, oa_printed_m=oa_p, ob_printed_m=ob_p,
            contact_ratio=contact_ratio,
            contact_ratio_printed_formula=(oa_p + ob_p) / base_pitch,
            gear_ratio=z2 / z1)

    @property
    def start_of_contact_m(self):
        """|N1 A|: distance of A from the pinion's base tangent point N1 [m]."""
        return self.r1 * math.sin(self.working_pressure_angle_rad) - self.oa_m

    @property
    def pinion_pitch_angle_rad(self):
        """Angular pitch of the pinion 2 pi / z1 [rad]."""
        return 2.0 * math.pi / self.z1

    @property
    def theoretical_engagement_rad(self):
        """Pinion rotation from A to B, |AB| / r_b1 [rad]."""
        return (self.oa_m + self.ob_m) / self.rb1

    def contact_radii_m(self, distance_from_n1_m):
        """Contact radii (on the pinion, on the wheel) of a point of the line of action.

        Parameters
        ----------
        distance_from_n1_m : array_like
            Position on the line of action measured from N1 [m].
        """
        s = np.asarray(distance_from_n1_m, float)
        return (np.hypot(self.rb1, s), np.hypot(self.rb2, self.line_of_action_m - s))

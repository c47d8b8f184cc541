"""The clearance between the flanks: thermal backlash, Eq. (26), and the backlash dead zone, Eq. (29).

The effects that switch them on are :mod:`gear_model.effects.thermal_backlash` and
:mod:`gear_model.effects.backlash`.

The paper adds a thermal increment to the design backlash,
b_act = b + delta_b, with Eq. (26) (after Chen et al.)

    delta_b = 1/2 (dT l1 (S_b1 + r1 sin a_b) + dT l2 (S_b2 + r2 sin a_b)),

which is positive: warm teeth would *increase* the backlash. At a fixed
centre distance (shafts in a housing at ambient temperature) warm gears
grow: pitch radii and tooth thicknesses scale by (1 + l_i dT_i), the
tight-mesh centre distance grows by l1 dT r1 + l2 dT r2 and the backlash
along the line of action *shrinks* by

    delta_b = -2 sin(a_w) dT (l1 r1 + l2 r2)          (used by this model).

Both are provided; the model uses the physical form (docs/assumptions.md).
In the paper's form S_b is the pitch-circle tooth thickness pi m / 2 and
a_b = a_w (the thermally deformed values differ from these by O(l dT)).
"""
from __future__ import annotations

import math

import numpy as np

from gear_model.physics.parameters import ParameterError

__all__ = ['thermal_backlash_change_m', 'thermal_backlash_increment_paper_m',
           'actual_backlash_m', 'dead_zone']


def thermal_backlash_change_m(params, geometry, temperature_rise_k):
    """Physical change of backlash on the line of action [m] (< 0 when warm).

    delta_b = -2 sin(alpha_w) dT (lambda1 r1 + lambda2 r2), both gears at the
    same temperature rise, centre distance fixed (housing at ambient).
    """
    expansion = (params.pinion_material.thermal_expansion_1_k * geometry.r1
                 + params.wheel_material.thermal_expansion_1_k * geometry.r2)
    return -2.0 * math.sin(geometry.working_pressure_angle_rad) * temperature_rise_k * expansion


def thermal_backlash_increment_paper_m(params, geometry, temperature_rise_k):
    """Eq. (26) as printed [m] (positive), with S_b = pi m / 2 and alpha_b = alpha_w."""
    tooth_thickness = math.pi * geometry.module_m / 2.0
    sin_ab = math.sin(geometry.working_pressure_angle_rad)
    return 0.5 * temperature_rise_k * (
        params.pinion_material.thermal_expansion_1_k * (tooth_thickness + geometry.r1 * sin_ab)
        + params.wheel_material.thermal_expansion_1_k * (tooth_thickness + geometry.r2 * sin_ab))


def actual_backlash_m(params, geometry, temperature_rise_k):
    """Actual backlash b_act = b + delta_b on the line of action [m] (physical delta_b).

    Raises
    ------
    ParameterError
        The warm teeth close the backlash (b_act <= 0): the gears would jam.
    """
    backlash = params.design_backlash_m + thermal_backlash_change_m(params, geometry,
                                                                    temperature_rise_k)
    if backlash <= 0.0:
        raise ParameterError(
            'gear_pair.design_backlash_m', params.design_backlash_m,
            f'a temperature rise of {temperature_rise_k:.2f} K closes the backlash '
            f'(b_act = {backlash:.3e} m <= 0); increase the design backlash or lower the load')
    return backlash


def dead_zone(q, half_backlash_m):
    """Backlash nonlinearity f(q), Eq. (29) in dimensional form [m].

    f = q - h for q > h, 0 for |q| <= h, q + h for q < -h, with h the half
    backlash b_act / 2 [m]. Vectorised over ``q`` (and ``half_backlash_m``).
    """
    q = np.asarray(q, float)
    return np.where(q > half_backlash_m, q - half_backlash_m,
                    np.where(q < -half_backlash_m, q + half_backlash_m, 0.0))

"""Tooth-pair stiffness by the potential energy method, Eqs. (11)-(22).

Each tooth is a cantilever on the gear body (Fig. 5). For a contact point at
radius r_c the compliances (1/k [m/N], per unit normal load) are

* bending, Eq. (21):  int (cos a_B (x_B - x) - y_B sin a_B)^2 / (E I_x) dx
* shear, Eq. (20):    int 1.2 cos^2 a_B / (G A_x) dx,  G = E / (2 (1 + nu))
* axial, Eq. (19):    int sin^2 a_B / (E A_x) dx
* gear body (Sainsot, Eqs. 16-18):
  cos^2 a_B / (E b) [L* (u_f/S_f)^2 + M* (u_f/S_f) + P* (1 + Q* tan^2 a_B)]

with A_x = 2 y b and I_x = (2/3) y^3 b (Eq. 22), x along the tooth centreline
from the gear centre, y the half tooth thickness, a_B the angle between the
normal load and the perpendicular to the centreline. The integrals run from
the root point D to the load point on the real profile (involute + radial
line from the base circle to the root circle, see ``gear_model.physics.geometry``)
by Gauss-Legendre quadrature. Hertz, Eqs. (14)-(15): K_h = pi b / (2 E')
with E' = (1 - nu1^2)/E1 + (1 - nu2^2)/E2; this equals Yang's
pi E b / (4 (1 - nu^2)) for two equal materials. One pair, Eq. (12):
1/k = 1/k_h + sum over both teeth of 1/k_b + 1/k_s + 1/k_a + 1/k_f.
"""
from __future__ import annotations

import numpy as np

from gear_model.physics.geometry import involute

__all__ = ['SAINSOT_COEFFICIENTS', 'tooth_compliances_m_n', 'hertz_stiffness_n_m',
           'pair_stiffness_terms_n_m', 'pair_stiffness_n_m', 'TERM_NAMES']

#: Sainsot et al. (2004) coefficients A..F of L*, M*, P*, Q* (paper Table 2).
SAINSOT_COEFFICIENTS = np.array([
    [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],    # L*
    [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],    # M*
    [-50.952e-5, 185.50e-3, 0.0538e-4, 53.3e-3, 0.2895, 0.9236],       # P*
    [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],   # Q*
])

TERM_NAMES = ('hertz', 'bending1', 'bending2', 'shear1', 'shear2', 'axial1', 'axial2',
              'body1', 'body2')

SHEAR_FACTOR = 1.2  # Eq. (20), rectangular section
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(24)


def _gauss(lower, upper):
    """Nodes (N, n) and weights (N, n) of Gauss-Legendre rules on [lower_i, upper_i]."""
    lower = np.asarray(lower, float)[..., None]
    upper = np.asarray(upper, float)[..., None]
    half = 0.5 * (upper - lower)
    return lower + half * (_GAUSS_NODES + 1.0), half * _GAUSS_WEIGHTS


def tooth_compliances_m_n(teeth, module_m, pressure_angle_rad, dedendum_coefficient,
                          face_width_m, shaft_radius_m, youngs_modulus_pa, poisson_ratio,
                          contact_radius_m):
    """Bending, shear, axial and body compliances of one tooth [m/N], Eqs. (16)-(22).

    Parameters
    ----------
    teeth : int
    module_m, face_width_m, shaft_radius_m : float
    pressure_angle_rad, dedendum_coefficient : float
    youngs_modulus_pa, poisson_ratio : float
    contact_radius_m : array_like
        Radius of the contact point on this tooth's involute [m].

    Returns
    -------
    dict
        ``bending``, ``shear``, ``axial``, ``body``: arrays shaped like
        ``contact_radius_m`` [m/N].
    """
    r_c = np.atleast_1d(np.asarray(contact_radius_m, float))
    pitch_radius = teeth * module_m / 2.0
    base_radius = pitch_radius * np.cos(pressure_angle_rad)
    root_radius = pitch_radius - dedendum_coefficient * module_m
    if np.any(r_c < base_radius * (1 - 1e-12)) or np.any(r_c < root_radius):
        raise ValueError('contact radius below the base/root circle: the contact point is '
                         'not on the involute')
    half_angle_base = np.pi / (2.0 * teeth) + involute(pressure_angle_rad)
    shear_modulus = youngs_modulus_pa / (2.0 * (1.0 + poisson_ratio))

    # load point B on the involute and its load angle a_B
    alpha_c = np.arccos(np.clip(base_radius / r_c, -1.0, 1.0))
    psi_c = half_angle_base - involute(alpha_c)
    x_b, y_b = r_c * np.cos(psi_c), r_c * np.sin(psi_c)
    load_angle = alpha_c - psi_c
    cos_a, sin_a = np.cos(load_angle)[:, None], np.sin(load_angle)[:, None]

    # section 1: radial line from the root circle to the base circle (if above it)
    sections = []
    if base_radius > root_radius:
        r, w = _gauss(np.full_like(r_c, root_radius), np.full_like(r_c, base_radius))
        sections.append((r * np.cos(half_angle_base), r * np.sin(half_angle_base),
                         w * np.cos(half_angle_base)))
        alpha_start = 0.0
        theta_root = half_angle_base
    else:
        alpha_start = np.arccos(base_radius / root_radius)
        theta_root = half_angle_base - involute(alpha_start)
    # section 2: involute from its start (base or root circle) to the load point
    a, w = _gauss(np.full_like(r_c, alpha_start), alpha_c)
    r = base_radius / np.cos(a)
    psi = half_angle_base - involute(a)
    # dx/da with dr/da = r_b sin a / cos^2 a and dpsi/da = -tan^2 a
    dx_da = (base_radius * np.sin(a) / np.cos(a) ** 2 * np.cos(psi)
             + r * np.sin(psi) * np.tan(a) ** 2)
    sections.append((r * np.cos(psi), r * np.sin(psi), w * dx_da))

    bending = shear = axial = 0.0
    for x, y, dx in sections:
        area = 2.0 * y * face_width_m
        inertia = 2.0 / 3.0 * y ** 3 * face_width_m
        moment_arm = cos_a * (x_b[:, None] - x) - sin_a * y_b[:, None]
        bending = bending + np.sum(moment_arm ** 2 / (youngs_modulus_pa * inertia) * dx, axis=1)
        shear = shear + np.sum(SHEAR_FACTOR * cos_a ** 2 / (shear_modulus * area) * dx, axis=1)
        axial = axial + np.sum(sin_a ** 2 / (youngs_modulus_pa * area) * dx, axis=1)

    # gear body, Sainsot (Eqs. 16-18): u_f from the root circle along the centreline
    h_f = root_radius / shaft_radius_m
    polynomial = np.array([1.0 / theta_root ** 2, h_f ** 2, h_f / theta_root,
                           1.0 / theta_root, h_f, 1.0])
    l_star, m_star, p_star, q_star = SAINSOT_COEFFICIENTS @ polynomial
    u_f = x_b - y_b * np.tan(load_angle) - root_radius
    s_f = 2.0 * root_radius * theta_root
    body = np.cos(load_angle) ** 2 / (youngs_modulus_pa * face_width_m) * (
        l_star * (u_f / s_f) ** 2 + m_star * (u_f / s_f)
        + p_star * (1.0 + q_star * np.tan(load_angle) ** 2))
    shape = np.shape(contact_radius_m)
    return {name: value.reshape(shape) for name, value in
            (('bending', bending), ('shear', shear), ('axial', axial), ('body', body))}


def hertz_stiffness_n_m(face_width_m, modulus1_pa, poisson1, modulus2_pa, poisson2):
    """Hertzian contact stiffness of two materials K_h = pi b / (2 E') [N/m], Eqs. (14)-(15)."""
    compliance = (1.0 - poisson1 ** 2) / modulus1_pa + (1.0 - poisson2 ** 2) / modulus2_pa
    return np.pi * face_width_m / (2.0 * compliance)


def pair_stiffness_terms_n_m(geometry, params, pinion_modulus_pa, wheel_modulus_pa,
                             distance_from_n1_m):
    """Per-term stiffnesses [N/m] of one tooth pair along the line of action, Eq. (11).

    Parameters
    ----------
    geometry : GearGeometry
    params : GearPairParameters
    pinion_modulus_pa, wheel_modulus_pa : float
        Young's moduli at the operating temperature.
    distance_from_n1_m : array_like
        Contact point on the line of action, measured from N1 [m].

    Returns
    -------
    dict
        One array per name in ``TERM_NAMES`` (index 1 pinion, 2 wheel) [N/m].
    """
    r_c1, r_c2 = geometry.contact_radii_m(distance_from_n1_m)
    common = dict(module_m=params.module_m, pressure_angle_rad=params.pressure_angle_rad,
                  dedendum_coefficient=params.dedendum_coefficient,
                  face_width_m=params.face_width_m)
    pinion = tooth_compliances_m_n(
        params.pinion.teeth, shaft_radius_m=params.pinion.shaft_radius_m,
        youngs_modulus_pa=pinion_modulus_pa,
        poisson_ratio=params.pinion_material.poisson_ratio, contact_radius_m=r_c1, **common)
    wheel = tooth_compliances_m_n(
        params.wheel.teeth, shaft_radius_m=params.wheel.shaft_radius_m,
        youngs_modulus_pa=wheel_modulus_pa,
        poisson_ratio=params.wheel_material.poisson_ratio, contact_radius_m=r_c2, **common)
    hertz = hertz_stiffness_n_m(params.face_width_m, pinion_modulus_pa,
                                params.pinion_material.poisson_ratio, wheel_modulus_pa,
                                params.wheel_material.poisson_ratio)
    terms = {'hertz': np.full(np.shape(r_c1), hertz)}
    for name in ('bending', 'shear', 'axial', 'body'):
        terms[name + '1'] = 1.0 / pinion[name]
        terms[name + '2'] = 1.0 / wheel[name]
    return {name: terms[name] for name in TERM_NAMES}


def pair_stiffness_n_m(terms):
    """Single tooth-pair stiffness, Eq. (12): the terms in series [N/m]."""
    return 1.0 / sum(1.0 / terms[name] for name in TERM_NAMES)

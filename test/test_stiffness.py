"""Eqs. 11-22: potential-energy tooth-pair stiffness and its superposition (Eq. 13)."""
import math
import time

import numpy as np
import pytest
from scipy.integrate import quad

from gear_model.physics.geometry import GearGeometry
from gear_model.physics.mesh import build_mesh_stiffness
from gear_model.physics.parameters import ParameterError, load_parameters
from gear_model.physics.stiffness import (hertz_stiffness_n_m, pair_stiffness_n_m,
                                          pair_stiffness_terms_n_m, tooth_compliances_m_n)

ALPHA = math.radians(20.0)


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def _inv(a):
    return math.tan(a) - a


def _reference_bending_shear_axial(z, m, b, e, nu, r_c):
    """Independent scipy.quad integration in the radius along the real profile."""
    rb, rf = z * m / 2 * math.cos(ALPHA), z * m / 2 - 1.25 * m
    half_base = math.pi / (2 * z) + _inv(ALPHA)

    def half_angle(r):
        return half_base - _inv(math.acos(rb / r)) if r > rb else half_base

    def point(r):
        psi = half_angle(r)
        return r * math.cos(psi), r * math.sin(psi)

    alpha_c = math.acos(rb / r_c)
    psi_c = half_angle(r_c)
    x_b, y_b = point(r_c)
    a_b = alpha_c - psi_c
    g = e / (2 * (1 + nu))

    def integrand(r, kind):
        h = 1e-7 * m
        dx = (point(r + h)[0] - point(r - h)[0]) / (2 * h)
        x, y = point(r)
        if kind == 'bending':
            arm = math.cos(a_b) * (x_b - x) - math.sin(a_b) * y_b
            return arm ** 2 / (e * 2 / 3 * y ** 3 * b) * dx
        if kind == 'shear':
            return 1.2 * math.cos(a_b) ** 2 / (g * 2 * y * b) * dx
        return math.sin(a_b) ** 2 / (e * 2 * y * b) * dx

    return {kind: quad(integrand, rf, r_c, args=(kind,), points=[rb], limit=200,
                       epsabs=0, epsrel=1e-8)[0] for kind in ('bending', 'shear', 'axial')}


@pytest.mark.parametrize('z, radius_fraction', [(21, 0.05), (21, 0.6), (37, 0.3), (37, 0.95)])
def test_profile_integrals_match_independent_quadrature(z, radius_fraction):
    m, b, e, nu = 0.003, 0.02, 2.9e9, 0.385
    rb, ra = z * m / 2 * math.cos(ALPHA), z * m / 2 + m
    r_c = rb + 1e-4 + radius_fraction * (ra - rb - 1e-4)
    got = tooth_compliances_m_n(z, m, ALPHA, 1.25, b, 0.01, e, nu, r_c)
    ref = _reference_bending_shear_axial(z, m, b, e, nu, r_c)
    for kind in ('bending', 'shear', 'axial'):
        assert got[kind] == pytest.approx(ref[kind], rel=1e-5), kind


def test_hertz_two_materials_reduces_to_yang_form():
    # pi b / (2 E') with E' = sum (1 - nu^2)/E equals Yang's pi E b / (4 (1 - nu^2))
    assert hertz_stiffness_n_m(0.02, 206e9, 0.3, 206e9, 0.3) == pytest.approx(
        math.pi * 206e9 * 0.02 / (4 * (1 - 0.09)))
    k = hertz_stiffness_n_m(0.02, 206e9, 0.3, 2.93e9, 0.385)
    assert k == pytest.approx(math.pi * 0.02 / (2 * ((1 - 0.09) / 206e9 + (1 - 0.385**2) / 2.93e9)))


def test_bending_stiffness_falls_as_load_moves_to_the_tip():
    rb, ra = 21 * 0.0015 * math.cos(ALPHA), 0.0345
    c = tooth_compliances_m_n(21, 0.003, ALPHA, 1.25, 0.02, 0.01, 206e9, 0.3,
                              np.linspace(rb * 1.01, ra, 5))
    assert np.all(np.diff(c['bending']) > 0)


def test_steel_terms_two_orders_above_pom(params):
    m = build_mesh_stiffness(params, 5.0, 600, offline_meshing=False)
    for kind in ('bending', 'shear', 'axial', 'body'):
        steel = 1 / np.mean(1 / m.terms[kind + '1'])
        pom = 1 / np.mean(1 / m.terms[kind + '2'])
        assert 1.5 < math.log10(steel / pom) < 2.5, (kind, steel, pom)


def test_steel_steel_pair_stiffness_is_in_literature_range(params):
    g = GearGeometry.from_parameters(params)
    s = np.linspace(g.start_of_contact_m, g.start_of_contact_m + g.oa_m + g.ob_m, 101)
    k = pair_stiffness_n_m(pair_stiffness_terms_n_m(g, params, 206e9, 206e9, s))
    per_width = k / (params.face_width_m * 1e3) / 1e6   # N/(mm um)
    assert 5.0 < per_width.mean() < 15.0
    assert k.max() < 2 * k.min() + 1   # smooth single-pair curve


def test_double_tooth_superposition_eq13(params):
    m = build_mesh_stiffness(params, 5.0, 600, offline_meshing=False)
    pitch = 2 * math.pi / 21
    theta = np.linspace(0, 3 * pitch, 3001, endpoint=False)
    k = m.mesh_stiffness(theta)
    phi = np.mod(theta - m.start_offset_rad, pitch)
    expected = m.pair_stiffness_at(phi) + m.pair_stiffness_at(phi + pitch)
    assert np.allclose(k, expected, rtol=1e-12)
    double = phi < m.engagement_rad - pitch
    assert k[double].min() > 1.5 * k[~double].max() * 0.9   # two pairs carry more
    assert np.mean(double) == pytest.approx(m.contact_ratio_real - 1, abs=2e-3)
    assert np.mean(m.mesh_stiffness(np.linspace(0, pitch, 20001))) == pytest.approx(
        m.mean_stiffness_n_m, rel=1e-3)


def test_pair_factors_act_on_one_tooth_pair(params):
    m = build_mesh_stiffness(params, 5.0, 600)
    pitch = m.pitch_angle_rad
    theta = np.linspace(-pitch, 3 * pitch, 4001)
    factors = np.ones(21 * 37)
    factors[1] = 0.5
    weak = m.mesh_stiffness(theta, pair_factors=factors)
    full = m.mesh_stiffness(theta)
    pair1 = (theta - m.start_offset_rad - pitch >= 0) & (
        theta - m.start_offset_rad - pitch <= m.engagement_rad)
    assert np.allclose(weak[~pair1], full[~pair1])
    assert np.all(weak[pair1] <= full[pair1]) and np.any(weak[pair1] < 0.9 * full[pair1])
    by_callable = m.mesh_stiffness(theta, pair_factors=lambda j: np.where(j == 1, 0.5, 1.0))
    assert np.allclose(by_callable, weak)


def test_mean_stiffness_falls_linearly_with_load(params):
    torques = np.linspace(5.0, 30.0, 11)
    for offline in (False, True):
        k = np.array([build_mesh_stiffness(params, t, 600, offline_meshing=offline)
                      .mean_stiffness_n_m for t in torques])
        slope, intercept = np.polyfit(torques, k, 1)
        r2 = 1 - np.sum((np.polyval([slope, intercept], torques) - k) ** 2) / np.sum(
            (k - k.mean()) ** 2)
        assert slope < 0 and r2 > 0.95, (offline, slope, r2)
    assert 3e6 < build_mesh_stiffness(params, 5.0, 600).mean_stiffness_n_m < 2e7


def test_temperature_softening_lowers_stiffness(params):
    warm = build_mesh_stiffness(params, 20.0, 800)
    cold = build_mesh_stiffness(params, 20.0, 800, temperature_softening=False)
    assert warm.pom_modulus_pa < cold.pom_modulus_pa
    assert warm.mean_stiffness_n_m < cold.mean_stiffness_n_m
    assert warm.temperature_c == cold.temperature_c


def test_mesh_stiffness_is_immutable_cached_and_fast(params):
    q = params.with_overrides({'gear_pair.wheel.shaft_radius_m': 0.0123})
    start = time.perf_counter()
    m = build_mesh_stiffness(q, 7.5, 650)
    assert time.perf_counter() - start < 0.2
    assert build_mesh_stiffness(q, 7.5, 650) is m
    with pytest.raises(ValueError):
        m.pair_stiffness_n_m[0] = 1.0
    with pytest.raises(TypeError):
        m.terms['hertz'] = None
    assert m.pair_angle_rad.size == 2001 and np.allclose(np.diff(m.pair_angle_rad),
                                                         m.engagement_rad / 2000)


def test_bad_torque_type_is_refused(params):
    with pytest.raises(ParameterError) as err:
        build_mesh_stiffness(params, '5', 600)
    assert err.value.field == 'input_torque_nm'


def test_sainsot_body_term_original_form():
    """Sainsot's X* = A/theta_f^2 + B h_f^2 + C h_f/theta_f + D/theta_f + E h_f + F (not the
    paper's garbled B/h_f^2): a larger clamped bore (smaller h_f) gives a stiffer body."""
    z, m, b, e = 37, 0.003, 0.02, 2.9e9
    rf = z * m / 2 - 1.25 * m
    r_c = z * m / 2
    body = [tooth_compliances_m_n(z, m, ALPHA, 1.25, b, r_int, e, 0.385, r_c)['body']
            for r_int in (0.008, 0.012, 0.020)]
    assert body[0] > body[1] > body[2]
    # hand evaluation at the pitch point, r_int = 12 mm
    theta_f = math.pi / (2 * z) + _inv(ALPHA)
    h_f = rf / 0.012
    table = [[-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
             [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
             [-50.952e-5, 185.50e-3, 0.0538e-4, 53.3e-3, 0.2895, 0.9236],
             [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904]]
    l_, m_, p_, q_ = (a / theta_f**2 + bb * h_f**2 + c * h_f / theta_f + d / theta_f
                      + ee * h_f + f for a, bb, c, d, ee, f in table)
    psi = math.pi / (2 * z)                      # half tooth angle on the pitch circle
    a_m = ALPHA - psi
    u_f = r_c * math.cos(psi) - r_c * math.sin(psi) * math.tan(a_m) - rf
    s_f = 2 * rf * theta_f
    expected = math.cos(a_m) ** 2 / (e * b) * (l_ * (u_f / s_f) ** 2 + m_ * (u_f / s_f)
                                               + p_ * (1 + q_ * math.tan(a_m) ** 2))
    assert body[1] == pytest.approx(expected, rel=1e-9)

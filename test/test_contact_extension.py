"""Eqs. 5-10, 23-24: off-line meshing, real contact ratio, PTC/ETC ramps."""
import math

import numpy as np
import pytest

from gear_model.physics.mesh import build_mesh_stiffness
from gear_model.physics.contact_extension import (contact_extensions_m, koffi_delta_s_fraction,
                                                max_input_torque_nm,
                                                premature_contact_wheel_angle_rad, ramp_profile)
from gear_model.physics.parameters import ParameterError


def test_eq5_in_imperial_units_by_hand(pair):
    _, g = pair
    e2 = 2.93e9
    w = (5.0 / 0.0315 / 4.4482216152605) / (0.020 / 0.0254)   # lbf/in
    big_p = 25.4 / 3.0                                          # 1/in
    expected = (0.131 * (e2 / 6894.757293168) ** -0.34
                * (37 * math.sqrt(w * big_p * math.cos(math.radians(20)))) ** 0.7
                * (37 / 21) ** -0.55)
    assert koffi_delta_s_fraction(5.0, g, e2) == pytest.approx(expected, rel=1e-12)
    assert 0.05 < expected < 0.2          # a fraction of the pitch, not an SI absurdity


def test_eq6_exponents(pair):
    _, g = pair
    ds1, ds2 = contact_extensions_m(5.0, g, 206e9, 2.93e9)
    base = koffi_delta_s_fraction(5.0, g, 2.93e9) * math.pi * 0.003
    assert ds1 == pytest.approx(base * (206 / 2.93) ** -0.05)
    assert ds2 == pytest.approx(base * (206 / 2.93) ** -0.11)
    # pinion softer than the wheel: moduli swapped, same result
    assert contact_extensions_m(5.0, g, 2.93e9, 206e9) == pytest.approx((ds1, ds2))


def test_eq7_wheel_angle_projects_to_delta_s2(pair):
    """Rotate the wheel tip point A back by gamma: its projection on the line of action
    lies Delta_s2 before A (exact geometry, independent of Eq. 7's construction)."""
    _, g = pair
    delta_s2 = 8e-4
    gamma = premature_contact_wheel_angle_rad(g, delta_s2)
    a = np.array([-g.oa_m, 0.0])                  # pitch point at the origin, LOA on x
    phi = math.pi / 2 - g.pressure_angle_rad
    o2 = g.r2 * np.array([math.cos(phi), math.sin(phi)])
    assert np.linalg.norm(a - o2) == pytest.approx(g.ra2)
    extensions = []
    for sign in (1, -1):
        c, s = math.cos(sign * gamma), math.sin(sign * gamma)
        a_prime = o2 + np.array([[c, -s], [s, c]]) @ (a - o2)
        extensions.append(-g.oa_m - a_prime[0])
    assert max(extensions) == pytest.approx(delta_s2, rel=1e-4)


def test_real_contact_ratio_rises_with_load_and_stays_below_2(pair):
    p, _ = pair
    ratios = [build_mesh_stiffness(p, t, 600).contact_ratio_real for t in (1, 5, 10, 20, 30)]
    assert np.all(np.diff(ratios) > 0)
    assert ratios[0] > 1.6336 and ratios[-1] < 2.0
    m = build_mesh_stiffness(p, 5.0, 600)
    assert m.contact_ratio_theoretical == pytest.approx(1.6336, abs=1e-4)
    assert m.start_offset_rad < 0 and m.delta_s1_m > m.delta_s2_m > 0
    off = build_mesh_stiffness(p, 5.0, 600, offline_meshing=False)
    assert off.contact_ratio_real == off.contact_ratio_theoretical and off.start_offset_rad == 0


def test_contact_ratio_two_is_refused_with_max_torque(pair):
    p, g = pair
    limit = max_input_torque_nm(p, g, 600)
    assert 20.0 < limit < 100.0
    assert build_mesh_stiffness(p, limit * 0.999, 600).contact_ratio_real < 2.0
    with pytest.raises(ParameterError) as err:
        build_mesh_stiffness(p, limit * 1.01, 600)
    assert err.value.field == 'input_torque_nm' and err.value.value == limit * 1.01
    message = str(err.value)
    assert 'real contact ratio reaches 2.0' in message and f'{limit:.3f} N m' in message
    # without off-line meshing the theoretical path is valid at that torque
    assert build_mesh_stiffness(p, limit * 1.01, 600, offline_meshing=False)


def test_ramp_profile_is_linear():
    phi = np.array([0.0, 0.05, 0.1, 0.3, 0.6, 0.65, 0.7])
    from_a, factor = ramp_profile(phi, 0.1, 0.5, 0.1)
    assert np.allclose(factor, [0, 0.5, 1, 1, 1, 0.5, 0])
    assert np.allclose(from_a, [0, 0, 0, 0.2, 0.5, 0.5, 0.5])


def test_offline_meshing_lengthens_double_contact_and_ramps_transitions(pair):
    p, _ = pair
    on = build_mesh_stiffness(p, 20.0, 800)
    off = build_mesh_stiffness(p, 20.0, 800, offline_meshing=False)
    theta = np.linspace(0, on.pitch_angle_rad, 20001)

    def double_fraction(m):
        _, angle = m.pairs_in_contact(theta)
        return np.mean((m.pair_stiffness_at(angle) > 0).sum(axis=1) == 2)

    assert double_fraction(on) == pytest.approx(on.contact_ratio_real - 1, abs=2e-3)
    assert double_fraction(on) > double_fraction(off) + 0.25
    jump_on = np.abs(np.diff(on.mesh_stiffness(theta))).max()
    jump_off = np.abs(np.diff(off.mesh_stiffness(theta))).max()
    assert jump_off > 0.3 * off.mean_stiffness_n_m     # PE method: step at A and B
    assert jump_on < 0.01 * on.mean_stiffness_n_m      # off-line meshing: ramps
    # Fig. 10/section 3.6: off-line meshing raises the mean stiffness
    assert on.mean_stiffness_n_m > off.mean_stiffness_n_m


def test_no_load_means_no_offline_meshing(pair):
    p, _ = pair
    m = build_mesh_stiffness(p, 0.0, 600)
    assert m.delta_s1_m == m.delta_s2_m == 0.0
    assert m.contact_ratio_real == pytest.approx(m.contact_ratio_theoretical)
    assert m.start_offset_rad == 0.0
    assert np.ndim(m.mesh_stiffness(0.1)) == 0 and m.mesh_stiffness(0.1) > 0

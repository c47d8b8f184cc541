"""Eqs. 1-2: VDI 2736 root temperature of the POM wheel and its modulus."""
import math

import pytest

from gear_model.physics.materials import (operating_temperature, pitch_line_speed_m_s,
                                          root_temperature_c, transmitted_power_w)
from gear_model.physics.parameters import ParameterError, load_parameters


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def test_eq1_hand_computed_at_5nm_600rpm(params):
    power_w = 5.0 * 600 * 2 * math.pi / 60          # 314.16 W
    v_t = 600 * 2 * math.pi / 60 * 0.0315           # 1.979 m/s
    # k / (b[mm] z2 (v_t m[mm])^0.75) with z2 = 37 (the text's "z = 3" is an extraction error)
    bracket_k_w = 900.0 / (20.0 * 37 * (v_t * 3.0) ** 0.75)
    expected = 20.0 + power_w * 0.2 * 0.1494 * bracket_k_w
    assert transmitted_power_w(5.0, 600) == pytest.approx(power_w)
    assert pitch_line_speed_m_s(600, 0.0315) == pytest.approx(v_t)
    assert root_temperature_c(params, 5.0, 600) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(23.0, abs=0.01)


def test_eq2_pom_modulus(params):
    pom = params.wheel_material
    assert pom.youngs_modulus_pa(20.0) == pytest.approx((3.494 - 0.0246 * 20) * 1e9)
    assert pom.shear_modulus_pa(20.0) == pytest.approx(pom.youngs_modulus_pa(20.0) / 2.77)


@pytest.mark.parametrize('speed_rpm', [600, 800])
def test_pom_modulus_falls_with_load(params, speed_rpm):
    moduli = [operating_temperature(params, t, speed_rpm).wheel_modulus_pa for t in (5, 10, 20)]
    temps = [operating_temperature(params, t, speed_rpm).root_temperature_c for t in (5, 10, 20)]
    assert moduli[0] > moduli[1] > moduli[2]
    assert temps[0] < temps[1] < temps[2]
    assert moduli[0] - moduli[2] > 0.1e9   # Fig. 1: a visible fall, not rounding


def test_steel_modulus_does_not_soften(params):
    hot = operating_temperature(params, 20, 800)
    assert hot.pinion_modulus_pa == 206e9


def test_softening_off_uses_ambient_modulus(params):
    cold = operating_temperature(params, 20, 800, temperature_softening=False)
    assert cold.material_temperature_c == params.temperature.ambient_c
    assert cold.wheel_modulus_pa == pytest.approx(params.wheel_material.youngs_modulus_pa(20.0))
    assert cold.root_temperature_c > 30.0   # still reported


def test_temperature_rise_scales_with_plastic_tooth_count(params):
    rise37 = root_temperature_c(params, 10, 600) - 20.0
    more = params.with_overrides({'gear_pair.wheel.teeth': 74})
    assert root_temperature_c(more, 10, 600) - 20.0 == pytest.approx(rise37 / 2, rel=1e-12)


@pytest.mark.parametrize('torque, speed, field', [
    (-1.0, 600, 'input_torque_nm'), (float('nan'), 600, 'input_torque_nm'),
    (5.0, 0.0, 'pinion_speed_rpm'), (1000.0, 800, 'input_torque_nm')])
def test_bad_operating_points_are_refused(params, torque, speed, field):
    with pytest.raises(ParameterError) as err:
        root_temperature_c(params, torque, speed)
    assert err.value.field == field

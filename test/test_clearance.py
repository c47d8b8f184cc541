"""Eq. 26 thermal backlash (physical sign and the paper's form), Eq. 29 dead zone."""
import math

import numpy as np
import pytest

from gear_model.physics.clearance import (actual_backlash_m, dead_zone, thermal_backlash_change_m,
                                         thermal_backlash_increment_paper_m)
from gear_model.physics.parameters import ParameterError


def test_warm_gears_at_fixed_centre_distance_lose_backlash(pair):
    p, g = pair
    change = thermal_backlash_change_m(p, g, 10.0)
    expected = -2 * math.sin(math.radians(20)) * 10.0 * (11.5e-6 * 0.0315 + 110e-6 * 0.0555)
    assert change == pytest.approx(expected, rel=1e-12)
    assert change < 0
    assert thermal_backlash_change_m(p, g, 0.0) == 0.0


def test_paper_eq26_form_is_positive(pair):
    p, g = pair
    s_b = math.pi * 0.003 / 2
    sa = math.sin(math.radians(20))
    expected = 0.5 * 10.0 * (11.5e-6 * (s_b + 0.0315 * sa) + 110e-6 * (s_b + 0.0555 * sa))
    assert thermal_backlash_increment_paper_m(p, g, 10.0) == pytest.approx(expected, rel=1e-12)


def test_closed_backlash_is_refused(pair):
    p, g = pair
    expected = 1e-4 + thermal_backlash_change_m(p, g, 5.0)
    assert actual_backlash_m(p, g, 5.0) == pytest.approx(expected)
    with pytest.raises(ParameterError) as err:
        actual_backlash_m(p, g, 30.0)
    assert err.value.field == 'gear_pair.design_backlash_m'


def test_dead_zone_eq29():
    q = np.array([-3e-5, -1e-5, 0.0, 1e-5, 2e-5, 5e-5])
    f = dead_zone(q, 2e-5)
    assert np.allclose(f, [-1e-5, 0, 0, 0, 0, 3e-5], atol=1e-18)
    assert dead_zone(1e-4, 0.0) == pytest.approx(1e-4)
    # continuous at the edges, slope 1 outside
    eps = 1e-12
    assert abs(dead_zone(2e-5 + eps, 2e-5)) < 2 * eps
    assert dead_zone(np.zeros((3, 4)), 1e-5).shape == (3, 4)

"""Geometry (Eqs. 3-4): radii, contact ratio vs the paper's 1.6535, frequencies."""
import math

import numpy as np
import pytest

from gear_model.physics.geometry import (GearGeometry, half_tooth_angle_rad, mesh_frequency_hz,
                                         shaft_frequencies_hz)
from gear_model.physics.parameters import ParameterError, load_parameters

PAPER_CONTACT_RATIO = 1.6535


@pytest.fixture(scope='module')
def geo():
    return GearGeometry.from_parameters(load_parameters())


def test_radii_of_the_paper_pair(geo):
    assert geo.r1 == pytest.approx(0.0315) and geo.r2 == pytest.approx(0.0555)
    assert geo.ra1 == pytest.approx(0.0345) and geo.rf2 == pytest.approx(0.05175)
    assert geo.rb1 == pytest.approx(0.0315 * math.cos(math.radians(20)))
    assert geo.base_pitch_m == pytest.approx(math.pi * 0.003 * math.cos(math.radians(20)))
    assert geo.gear_ratio == pytest.approx(37 / 21)
    assert geo.working_pressure_angle_rad == geo.pressure_angle_rad


def test_contact_ratio_matches_textbook_formula_not_paper_print(geo):
    # independent textbook formula: (sqrt(ra1^2-rb1^2) + sqrt(ra2^2-rb2^2) - a sin a) / pb
    textbook = (math.sqrt(geo.ra1**2 - geo.rb1**2) + math.sqrt(geo.ra2**2 - geo.rb2**2)
                - geo.centre_distance_m * math.sin(geo.pressure_angle_rad)) / geo.base_pitch_m
    assert geo.contact_ratio == pytest.approx(textbook, rel=1e-12)
    assert geo.contact_ratio == pytest.approx(1.6336, abs=5e-4)
    # documented discrepancy with the paper's printed 1.6535: -1.2 %
    assert (geo.contact_ratio - PAPER_CONTACT_RATIO) / PAPER_CONTACT_RATIO == pytest.approx(
        -0.0120, abs=5e-4)
    # the printed cos^2(alpha) variant of Eqs. 3-4 taken literally
    assert geo.contact_ratio_printed_formula == pytest.approx(1.836, abs=1e-3)


def test_mesh_and_shaft_frequencies():
    assert mesh_frequency_hz(600, 21) == pytest.approx(210.0)
    f1, f2 = shaft_frequencies_hz(600, 21, 37)
    assert f1 == pytest.approx(10.0) and f2 == pytest.approx(5.68, abs=0.005)
    assert np.allclose(mesh_frequency_hz([600, 800], 21), [210, 280])


def test_half_tooth_angle_is_quarter_pitch_on_pitch_circle(geo):
    psi = half_tooth_angle_rad(21, geo.pressure_angle_rad, geo.r1, geo.rb1)
    assert psi == pytest.approx(math.pi / (2 * 21))
    # tooth gets thinner towards the tip
    assert half_tooth_angle_rad(21, geo.pressure_angle_rad, geo.ra1, geo.rb1) < psi


def test_contact_ratio_two_or_more_is_refused():
    p = load_parameters()
    with pytest.raises(ParameterError) as err:
        GearGeometry.from_parameters(p.with_overrides({
            'gear_pair.addendum_coefficient': 1.5, 'gear_pair.dedendum_coefficient': 1.8,
            'gear_pair.pinion.teeth': 60, 'gear_pair.wheel.teeth': 120}))
    assert err.value.field == 'gear_pair.addendum_coefficient'
    assert 'contact ratio' in str(err.value)

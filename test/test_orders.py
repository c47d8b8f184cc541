"""Known answers of the order analysis of a sweep (gear_model.analysis.orders)."""
import numpy as np
import pytest

from gear_model.analysis.orders import OrderMap, crossing_speeds_rpm, fit_mode, order_map
from gear_model.physics.parameters import ParameterError

FS = 50_000
Z1 = 21


def _run_up(seconds=10.0, rpm0=120.0, rpm1=600.0):
    """Exact pinion angle of a linear run-up and the time base."""
    t = np.arange(int(seconds * FS)) / FS
    rate = (rpm1 - rpm0) / seconds / 60.0 * 2 * np.pi           # [rad/s^2]
    angle = rpm0 / 60.0 * 2 * np.pi * t + 0.5 * rate * t ** 2
    return t, angle


def test_an_order_locked_tone_has_its_amplitude_at_its_order_at_every_speed():
    t, angle = _run_up()
    x = 3e-6 * np.cos(2 * Z1 * angle + 0.4) + 1e-6 * np.cos(5 * angle)
    om = order_map(t, angle, x, FS, Z1, max_mesh_harmonic=3, revolutions_per_window=4, counts_per_rev=None, unit='m')
    assert om.mesh_harmonic(2) == pytest.approx(np.full(om.time_s.size, 3e-6), rel=0.01)
    assert om.amplitude[:, int(np.argmin(np.abs(om.orders - 5)))] == pytest.approx(1e-6, rel=0.02)
    assert om.mesh_harmonic(1).max() < 3e-8                     # nothing at fm
    speed_true = 120.0 + (600.0 - 120.0) * om.time_s / 10.0
    assert om.pinion_speed_rpm == pytest.approx(speed_true, rel=0.01)
    assert om.frequency_hz(2 * Z1) == pytest.approx(2 * Z1 * om.pinion_speed_rpm / 60)


def _synthetic_map(fn, zeta, channel, harmonics=range(1, 9)):
    speeds = np.linspace(100, 800, 200)
    orders = np.arange(0, 9 * Z1 + 1, dtype=float)
    amp = np.full((speeds.size, orders.size), 1e-12)
    for k in harmonics:
        f = k * Z1 * speeds / 60.0
        r = f / fn
        h = 1 / np.sqrt((1 - r ** 2) ** 2 + (2 * zeta * r) ** 2)
        amp[:, k * Z1] = (1e-6 / k) * h * (f ** 2 if channel == 'accel' else 1.0)
    return OrderMap(speeds / 100.0, speeds, orders, amp, Z1, 'm')


@pytest.mark.parametrize('channel', ['dte', 'accel'])
def test_fit_mode_recovers_a_known_mode_from_the_mesh_harmonics(channel):
    fit = fit_mode(_synthetic_map(1250.0, 0.2, channel), range(1, 9), channel)
    assert fit.natural_frequency_hz == pytest.approx(1250.0, rel=0.005)
    assert fit.damping_ratio == pytest.approx(0.2, rel=0.03)
    assert fit.rms_log_error < 0.01


def test_crossing_speeds():
    assert crossing_speeds_rpm(1260.0, Z1, (4, 6)) == {4: pytest.approx(900.0), 6: pytest.approx(600.0)}


def test_a_record_that_never_turns_is_refused_naming_the_field():
    t = np.arange(FS) / FS
    with pytest.raises(ParameterError, match='pinion_angle_rad'):
        order_map(t, np.zeros_like(t), np.zeros_like(t), FS, Z1, counts_per_rev=None)

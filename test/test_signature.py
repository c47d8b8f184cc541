"""gear_model.analysis.signature: order amplitudes and noise floors with known answers (synthesized signals).

A shaft pair turning uniformly at 600 rpm (21/37 teeth), sampled at 50 kHz like the DAQ:
a sinusoid at a known order must come out at that order with its amplitude and phase,
and the floor of pure white noise must be the power of that noise's own order amplitudes.
"""
import math

import numpy as np
import pytest

from gear_model.physics.geometry import GearGeometry
from gear_model.analysis.measurement import Measurement, Segment
from gear_model.physics.parameters import load_parameters
from gear_model.analysis.replay import Replay
from gear_model.analysis.signature import measured_signature, model_signature, noise_floor

FS = 50_000.0
Z1, Z2 = 21, 37
GEOMETRY = GearGeometry.from_parameters(load_parameters())
CPR = 14400


def _angles(seconds, rpm=600.0):
    t = np.arange(int(seconds * FS)) / FS
    theta1 = 2 * math.pi * rpm / 60.0 * t
    return t, theta1, theta1 * Z1 / Z2


def _replay(t, theta1, theta2, dte, accel, torque):
    return Replay(time_s=t, sample_rate_hz=FS, pinion_angle_rad=theta1, wheel_angle_rad=theta2, dte_m=dte,
                  dte_accel_m_s2=accel, deflection_accel_m_s2=accel, dte_accel_point_m_s2=accel, input_torque_nm=torque,
                  output_torque_nm=np.zeros_like(t), reference_angle_rad=theta1, gear_ratio=Z2 / Z1)


def test_a_sinusoid_at_a_pinion_order_and_one_at_a_wheel_order_come_out_with_amplitude_and_phase():
    t, th1, th2 = _angles(3.0)
    dte = 2e-6 * np.cos(21 * th1 + 0.4) + 5e-7 * np.cos(3 * th2 - 1.1)
    accel = 4.0 * np.cos(42 * th1 - 0.7)
    torque = 0.2 * np.cos(2 * th1 + 0.3)
    sig = model_signature(_replay(t, th1, th2, dte, accel, torque), GEOMETRY)
    pin, whl = sig.orders['pinion'], sig.orders['wheel']
    mesh = sig.spectra['dte', 'pinion'][pin == 21][0]
    assert abs(mesh) == pytest.approx(2e-6, rel=1e-3) and np.angle(mesh) == pytest.approx(0.4, abs=1e-3)
    wheel = sig.spectra['dte', 'wheel'][whl == 3][0]
    assert abs(wheel) == pytest.approx(5e-7, rel=1e-3) and np.angle(wheel) == pytest.approx(-1.1, abs=1e-3)
    # the band limit (4 mesh harmonics, Butterworth applied twice) keeps the passband within 0.5 %
    assert abs(sig.spectra['accel', 'pinion'][pin == 42][0]) == pytest.approx(4.0, rel=5e-3)
    assert abs(sig.spectra['torque', 'pinion'][pin == 2][0]) == pytest.approx(0.2, rel=1e-3)
    # elsewhere only the wheel tone's leak into the pinion TSA: it is not synchronous with the pinion and
    # averages down as ~1 / revolutions (30 here), the pinion tone leaves nothing
    others = np.abs(sig.spectra['dte', 'pinion'][pin != 21])
    assert 1e-4 * 5e-7 < others.max() < 2.0 / 30 * 5e-7
    # the wheel block leaves out the mesh harmonics (they are the pinion's)
    assert not np.any(whl % Z2 == 0)


def test_the_floor_of_pure_noise_is_the_power_of_its_own_order_amplitudes():
    """White noise of sd sigma on the accelerometer: the half-split floor of each order equals, on average,
    the |amplitude|^2 the noise leaves there, and both are ~ 2 sigma_band^2 / (samples per revolution x
    revolutions) in the band."""
    rng = np.random.default_rng(7)
    t, th1, th2 = _angles(8.0)
    counts1, counts2 = np.floor(th1 / (2 * math.pi / CPR)), np.floor(th2 / (2 * math.pi / CPR))
    sigma = 3.0
    n = t.size
    m = Measurement(time_s=t, t0_ns=0, sample_rate_hz=FS, pinion_angle_rad=counts1 * 2 * math.pi / CPR,
                    wheel_angle_rad=counts2 * 2 * math.pi / CPR, input_torque_nm=5.0 + 0.01 * rng.standard_normal(n),
                    output_torque_nm=np.full(n, 8.8), input_speed_rpm=np.full(n, 600.0),
                    output_speed_rpm=np.full(n, 600.0 * Z1 / Z2), accel_loa_m_s2=sigma * rng.standard_normal(n),
                    counts_per_rev=CPR)
    segment = Segment(0.0, t[-1], 600.0, 5.0, 8.8)
    sig = measured_signature(m, m.segment_slice(segment), GEOMETRY)
    floor = noise_floor(m, segment, GEOMETRY, sig)
    assert floor.method == 'half split'
    for shaft in ('pinion', 'wheel'):
        power = np.abs(sig.spectra['accel', shaft]) ** 2
        ratio = power.mean() / floor.variance['accel', shaft].mean()
        assert ratio == pytest.approx(1.0, rel=0.25), (shaft, ratio)


def test_the_counting_floor_follows_the_drive_trains_rigid_body_ripple_that_the_replay_leaves_out():
    """The replay's pinion follows a smoothed encoder angle; the bench's shafts also carry a rigid-body
    ripple (a drive loop answering a shaft-order torque). Which counts the samples fall between depends
    on it: the floor counted on the replay's motion alone misses what the encoders put in the
    signature, the floor given the measured encoder angle covers it, and leaves the DTE alone."""
    from gear_model.analysis.residual import order_family
    from gear_model.analysis.signature import _family_mean, _quantized_signature, quantization_floor, rigid_body_ripple
    t, th1, th2 = _angles(2.2)
    count = 2 * math.pi / CPR
    ripple = 1.5 * count * np.sin(2 * math.pi * 90.0 * t)
    zeros = np.zeros_like(t)
    smooth = _replay(t, th1, th2, zeros, zeros, zeros)
    bench = _replay(t, th1 + ripple, th2 + ripple * Z1 / Z2, zeros, zeros, zeros)
    measured = (np.floor((th1 + ripple) / count + 0.3) - 0.3) * count
    found = rigid_body_ripple(smooth, measured, GEOMETRY)
    inner = slice(5000, -5000)      # away from the filter's edges
    assert np.std(found[inner] - ripple[inner]) < 0.1 * np.std(ripple)
    # what the encoders put in the wheel's DTE block at these edge offsets, per family
    truth = _quantized_signature(bench, slice(None), GEOMETRY, CPR, (0.3, 0.6))
    exact = model_signature(bench, GEOMETRY)
    orders = exact.orders['wheel']
    actual = _family_mean(np.abs(truth.spectra['dte', 'wheel'] - exact.spectra['dte', 'wheel']) ** 2, orders, Z2)
    alone = quantization_floor(smooth, GEOMETRY, CPR)['dte', 'wheel']
    given = quantization_floor(smooth, GEOMETRY, CPR, measured_pinion_angle_rad=measured)['dte', 'wheel']
    families = np.array([order_family(o, Z2) for o in orders])
    worst = families[np.argmax(actual / alone)]
    ratio_alone = float(np.max(actual / alone))
    ratio_given = float(np.max(actual / given))
    assert ratio_alone > 3.0, (worst, ratio_alone)
    assert ratio_given < 2.0, ratio_given

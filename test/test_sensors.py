"""gear_model.bench.sensors: encoder counting, torque-meter dynamics and noise, accelerometer chain."""
import math
import os

import numpy as np
import pytest

from gear_model.bench.sensors import AccelerometerModel, EncoderModel, STANDARD_GRAVITY_M_S2, TorqueMeterModel
from gear_model.physics.parameters import ParameterError, node_parameters

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FS = 50_000
PLANT = ('pinion_angle[rad]', 'wheel_angle[rad]', 'pinion_speed[rad/s]', 'wheel_speed[rad/s]',
         'dte_accel[m/s^2]', 'input_torque[N*m]', 'output_torque[N*m]')


def plant_block(n, **columns):
    data = np.zeros((n, len(PLANT)))
    for name, values in columns.items():
        data[:, [c.split('[')[0] for c in PLANT].index(name)] = values
    return data


def measure_in_pieces(model_factory, data, cuts):
    whole = model_factory().measure(PLANT, data)
    model = model_factory()
    parts = [model.measure(PLANT, piece) for piece in np.split(data, cuts)]
    return whole, np.concatenate(parts)


def test_encoder_counts_x4_from_the_first_sample():
    t = np.arange(5000) / FS
    theta1 = 0.3 + 62.83 * t            # arbitrary start angle: the counter starts at 0
    theta2 = -0.1 + 62.83 * 21 / 37 * t
    out = EncoderModel(3600, 4).measure(PLANT, plant_block(5000, pinion_angle=theta1, wheel_angle=theta2))
    step = 2 * math.pi / 14400
    assert out[0, 0] == 0 and out[0, 1] == 0
    np.testing.assert_array_equal(out[:, 0], np.floor((theta1 - 0.3) / step))
    np.testing.assert_allclose(out[:, 2], out[:, 0] * step)
    err = (theta1 - 0.3) - out[:, 2]
    assert err.min() >= 0 and err.max() < step and abs(err.mean() - step / 2) < 0.05 * step


def test_encoder_resolution_follows_quadrature_factor():
    theta = np.linspace(0, 2 * math.pi, 100001)
    out = EncoderModel(3600, 1).measure(PLANT, plant_block(theta.size, pinion_angle=theta))
    assert out[-1, 0] == 3600
    with pytest.raises(ParameterError, match='quadrature_factor'):
        EncoderModel(3600, 3)


def test_torque_meter_first_order_bandwidth_offset_and_noise():
    n = 20000
    step = np.where(np.arange(n) >= 1000, 10.0, 0.0)
    meter = TorqueMeterModel(input_bandwidth_hz=500.0, input_noise_std_n_m=0.0, input_offset_n_m=0.0,
                             output_noise_std_n_m=0.02, output_offset_n_m=-0.05, seed=3)
    out = meter.measure(PLANT, plant_block(n, input_torque=step, output_torque=17.6))
    tau_samples = FS / (2 * math.pi * 500.0)
    k63 = np.argmax(out[:, 0] >= 10.0 * (1 - math.exp(-1))) - 1000
    assert abs(k63 - tau_samples) <= 1.0
    assert out[:, 1].mean() == pytest.approx(17.6 - 0.05, abs=0.002)
    assert out[:, 1].std() == pytest.approx(0.02, rel=0.05)


def test_torque_meter_speed_in_rpm_with_resolution():
    n = 20000
    out = TorqueMeterModel(speed_resolution_rpm=0.1).measure(
        PLANT, plant_block(n, pinion_speed=62.8319, wheel_speed=62.8319 * 21 / 37))
    assert out[-1, 2] == pytest.approx(600.0, abs=0.05)
    assert out[-1, 3] == pytest.approx(600 * 21 / 37, abs=0.05)
    np.testing.assert_allclose(out[:, 2] / 0.1, np.round(out[:, 2] / 0.1), atol=1e-6)


@pytest.mark.parametrize('factory', [
    lambda: TorqueMeterModel(seed=5),
    lambda: AccelerometerModel(seed=5),
    lambda: EncoderModel(),
])
def test_block_cutting_does_not_change_the_measurement(factory):
    rng = np.random.default_rng(0)
    n = 3000
    data = plant_block(n, pinion_angle=np.cumsum(rng.random(n)) * 1e-3,
                       wheel_angle=np.cumsum(rng.random(n)) * 5e-4,
                       pinion_speed=60 + rng.standard_normal(n), wheel_speed=35 + rng.standard_normal(n),
                       dte_accel=50 * rng.standard_normal(n), input_torque=5 + rng.standard_normal(n),
                       output_torque=8 + rng.standard_normal(n))
    whole, pieces = measure_in_pieces(factory, data, [500, 1000, 1700])
    np.testing.assert_array_equal(whole, pieces)


def test_same_seed_same_noise_other_seed_other_noise():
    data = plant_block(1000, dte_accel=0.0)
    a = AccelerometerModel(seed=7).measure(PLANT, data)
    b = AccelerometerModel(seed=7).measure(PLANT, data)
    c = AccelerometerModel(seed=8).measure(PLANT, data)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_accelerometer_passes_mesh_frequency_and_rings_at_the_path_resonance():
    n = FS * 2
    t = np.arange(n) / FS
    tone = 100.0 * np.sin(2 * math.pi * 210.0 * t)
    quiet = dict(structural_noise_std_m_s2=0.0, electrical_noise_std_v=0.0)
    out = AccelerometerModel(loa_path_gain=0.1, **quiet).measure(PLANT, plant_block(n, dte_accel=tone))
    amp = np.abs(np.fft.rfft(out[FS:, 0])) * 2 / FS
    freq = np.fft.rfftfreq(FS, 1 / FS)
    w = (210 / 2600) ** 2
    assert freq[np.argmax(amp)] == 210.0
    assert amp.max() == pytest.approx(10.0 / math.sqrt((1 - w) ** 2 + (2 * 0.05 * math.sqrt(w)) ** 2),
                                      rel=0.01)
    noise_only = AccelerometerModel(structural_noise_std_m_s2=1.0, electrical_noise_std_v=0.0).measure(
        PLANT, plant_block(n, dte_accel=0.0))
    spec = np.abs(np.fft.rfft(noise_only[:, 0] * np.hanning(n)))
    f = np.fft.rfftfreq(n, 1 / FS)
    smooth = np.convolve(spec, np.ones(200) / 200, mode='same')
    assert abs(f[np.argmax(smooth)] - 2600.0) < 100.0
    assert abs(f[np.argmax(np.convolve(np.abs(np.fft.rfft(noise_only[:, 1] * np.hanning(n))),
                                       np.ones(200) / 200, mode='same'))] - 1900.0) < 100.0


def test_accelerometer_voltage_chain_quantizes_and_clips():
    model = AccelerometerModel(structural_noise_std_m_s2=0.0, electrical_noise_std_v=0.0,
                               adc_range_v=5.0, adc_bits=16, loa_path_gain=1.0)
    big = np.full(20000, 1000.0 * STANDARD_GRAVITY_M_S2)      # 1000 g -> 100 V before clipping
    out = model.measure(PLANT, plant_block(big.size, dte_accel=big))
    assert out[:, 0].max() == pytest.approx(5.0 / model.volts_per_m_s2)
    lsb = model.lsb_v / model.volts_per_m_s2
    np.testing.assert_allclose(out[:, 1] / lsb, np.round(out[:, 1] / lsb), atol=1e-6)


def test_models_build_from_bench_yaml_parameters():
    path = os.path.join(REPO, 'config', 'bench.yaml')
    enc = EncoderModel.from_mapping(node_parameters(path, 'encoders'))
    assert enc.counts_per_rev == 14400
    tm = node_parameters(path, 'torque_meters')
    assert set(TorqueMeterModel.KEYS) <= set(tm)
    TorqueMeterModel.from_mapping(tm)
    acc = node_parameters(path, 'accelerometer')
    assert set(AccelerometerModel.KEYS) <= set(acc)
    assert AccelerometerModel.from_mapping(acc).sensitivity_v_per_g == 0.1


def test_missing_plant_channel_is_named():
    with pytest.raises(ParameterError, match='dte_accel'):
        AccelerometerModel().measure(('pinion_angle[rad]',), np.zeros((10, 1)))

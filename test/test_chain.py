"""gear_model.bench.chain: the measurement chain an analysis compares through, and where it comes from."""
import numpy as np
import pytest

from gear_bench.analysis_inputs import InputError, load_inputs
from gear_bench.bags.reader import read_bag
from gear_bench.bags.synthesis import synthesize_bag
from gear_model.bench.chain import MeasurementChain, resolve_chain
from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError
from gear_model.bench.sensors import AccelerometerModel


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    model = GearPairModel.from_yaml(default_model_path())
    d = tmp_path_factory.mktemp('chain')
    sensors = {'accelerometer': {'loa_path_gain': 0.7, 'loa_resonance_hz': 6000.0}}
    synthesize_bag(d / 'recorded', model, [(600, 5.0, 2.0)], seed=1, sensor_parameters=sensors)
    synthesize_bag(d / 'bare', model, [(600, 5.0, 2.0)], seed=1, sensor_parameters=sensors,
                   record_sensor_parameters=False)
    return d


def test_the_bag_carries_the_bench_sensor_parameters(bags):
    bag = read_bag(bags / 'recorded')
    assert bag.sensor_parameters['accelerometer']['loa_path_gain'] == 0.7
    assert bag.sensor_parameters['encoders'] == {'pulses_per_rev': 3600, 'quadrature_factor': 4}


def test_without_a_model_file_the_analysis_uses_the_bench_values(bags):
    measurement, _, chain, _ = load_inputs(str(bags / 'recorded'))
    assert chain.value('accelerometer.loa_path_gain') == 0.7 and chain.source == 'bag'
    assert not any('documented defaults' in w for w in measurement.warnings)


def test_a_bag_without_them_gets_the_documented_defaults_and_says_so(bags):
    measurement, _, chain, _ = load_inputs(str(bags / 'bare'))
    assert chain.value('accelerometer.loa_path_gain') == 0.1
    assert any('documented defaults' in w and 'calibrate' in w for w in measurement.warnings)


def test_the_model_file_wins_over_the_bag(bags, tmp_path):
    model = tmp_path / 'm.yaml'
    model.write_text('gear_pair: %s\nsensors:\n  accelerometer: {loa_path_gain: 2.5}\n'
                     % (GearPairModel.from_yaml(default_model_path()).to_dict()['gear_pair']))
    _, _, chain, _ = load_inputs(str(bags / 'recorded'), str(model))
    assert chain.value('accelerometer.loa_path_gain') == 2.5           # the model file's
    assert chain.value('accelerometer.loa_resonance_hz') == 6000.0     # the bag's for the rest
    assert chain.source.startswith('model file') and 'bag' in chain.source


def test_a_model_file_can_name_a_ros_params_file(tmp_path):
    gp = GearPairModel.from_yaml(default_model_path()).to_dict()['gear_pair']
    (tmp_path / 'bench.yaml').write_text('/**/accelerometer:\n  ros__parameters:\n    loa_path_gain: 0.33\n')
    (tmp_path / 'm.yaml').write_text('gear_pair: %s\nsensors: bench.yaml\n' % gp)
    model = GearPairModel.from_yaml(str(tmp_path / 'm.yaml'))
    chain, _ = resolve_chain(model.sensors, 'm.yaml', {})
    assert chain.value('accelerometer.loa_path_gain') == 0.33


@pytest.mark.parametrize('sensors, field', [
    ({'accelerometer': {'loa_path_gain': -1.0}}, 'sensors.accelerometer.loa_path_gain'),
    ({'accelerometer': {'gain': 1.0}}, 'sensors.accelerometer.gain'),
    ({'thermometer': {}}, 'sensors.thermometer'),
    ({'torque_meters': {'input_gain': 3.0}}, 'sensors.torque_meters.input_gain'),
])
def test_bad_sensor_parameters_name_the_field(sensors, field):
    with pytest.raises(ParameterError) as err:
        MeasurementChain.from_mapping(sensors)
    assert err.value.field == field


def test_bad_model_file_sensors_is_one_line(bags, tmp_path):
    (tmp_path / 'm.yaml').write_text('sensors:\n  accelerometer: {loa_path_gain: nope}\n')
    with pytest.raises(InputError, match=r'm.yaml: sensors.accelerometer.loa_path_gain'):
        load_inputs(str(bags / 'recorded'), str(tmp_path / 'm.yaml'))


def test_the_order_domain_path_equals_filtering_the_samples():
    """MeasurementChain.accel_response is what AccelerometerModel does to a sinusoid, sample by sample."""
    fs, f = 50_000, 840.0
    chain = MeasurementChain.from_mapping({'accelerometer': {'loa_path_gain': 0.4, 'loa_resonance_hz': 1500.0,
                                                             'loa_damping_ratio': 0.05}})
    sensor = AccelerometerModel.from_mapping(dict(chain.node('accelerometer'), structural_noise_std_m_s2=0.0,
                                                  electrical_noise_std_v=0.0, adc_bits=32), sample_rate_hz=fs)
    t = np.arange(fs) / fs
    out = sensor.measure(('dte_accel[m/s^2]',), np.sin(2 * np.pi * f * t)[:, None])[fs // 2:, 0]
    c = 2 * np.mean(out * np.exp(-2j * np.pi * f * t[fs // 2:]))       # complex amplitude of sin -> -i c
    h = chain.accel_response(f, fs)
    assert abs(c * 1j - h) < 1e-3 * abs(h)

"""Known answers of the gear condition indicators (gear_model.analysis.condition_indicators)."""
import numpy as np
import pytest

from gear_model.analysis import condition_indicators as ci
from gear_model.physics.parameters import ParameterError

Z = 37
N = Z * 64
PHI = np.arange(N) * 2 * np.pi / N


def _noise(seed=0, scale=1.0):
    return scale * np.random.default_rng(seed).standard_normal(N)


def _bump(width_samples, at=500):
    i = np.arange(N)
    return np.exp(-0.5 * ((i - at) / width_samples) ** 2)


def test_gaussian_noise_gives_the_gaussian_moments():
    """FM4 -> 3, M6A -> 15, M8A -> 105 (the moments of a normal law), averaged over draws."""
    values = np.array([[ci.fm4(_noise(s), Z), ci.m6a(_noise(s), Z), ci.m8a(_noise(s), Z)] for s in range(20)])
    fm4, m6a, m8a = values.mean(axis=0)
    assert fm4 == pytest.approx(3.0, abs=0.05)
    assert m6a == pytest.approx(15.0, rel=0.08)
    assert m8a == pytest.approx(105.0, rel=0.2)


def test_na4_of_a_run_that_is_its_own_reference_is_the_residual_kurtosis():
    x = _noise(1)
    own = ci.condition_indicators(x, Z)
    assert own.na4 == pytest.approx(3.0, abs=0.3)
    assert ci.na4(x, Z, own.residual_variance) == pytest.approx(own.na4, rel=1e-12)
    # twice the reference variance: NA4 falls fourfold (the square in its denominator)
    assert ci.na4(x, Z, 2 * own.residual_variance) == pytest.approx(own.na4 / 4, rel=1e-12)


def test_pure_mesh_tone():
    tone = 2.5e-6 * np.cos(Z * PHI + 0.3)
    assert ci.fm0(tone, Z) == pytest.approx(2.0, rel=1e-4)    # the grid's nearest sample to the peak
    # cos u + 0.5 cos 2u: max 1.5 (u = 0), min -0.75 (cos u = -1/2); amplitudes sum 1.5
    assert ci.fm0(np.cos(Z * PHI) + 0.5 * np.cos(2 * Z * PHI), Z) == pytest.approx(2.25 / 1.5, rel=1e-3)
    assert np.allclose(ci.difference_signal(tone, Z), 0.0, atol=1e-18)
    assert np.allclose(ci.regular_signal(tone, Z), tone, atol=1e-18)
    assert ci.sideband_index(tone, Z) == pytest.approx(0.0, abs=1e-18)


def test_parts_split_the_orders_as_defined():
    x = (np.cos(PHI) + np.cos(3 * PHI) + np.cos(5 * PHI)          # shaft orders 1, 3 (regular) and 5
         + np.cos(Z * PHI) + 0.2 * np.cos((Z + 1) * PHI) + 0.1 * np.cos((2 * Z - 1) * PHI))
    regular = np.cos(PHI) + np.cos(3 * PHI) + np.cos(Z * PHI)
    assert np.allclose(ci.regular_signal(x, Z), regular, atol=1e-12)
    assert np.allclose(ci.residual_signal(x + 4.0, Z), x - regular, atol=1e-12)
    assert np.allclose(ci.difference_signal(x, Z), np.cos(5 * PHI), atol=1e-12)
    assert ci.sideband_index(x, Z) == pytest.approx(0.1, rel=1e-9)            # (0 + 0.2) / 2
    assert ci.sideband_level_factor(x, Z) == pytest.approx(0.2 / np.std(x), rel=1e-9)
    assert ci.energy_ratio(x, Z) == pytest.approx(1.0, rel=1e-9)               # rms cos(5 phi) / rms cos(Z phi)


def test_a_single_tooth_impulse_raises_fm4_and_na4_by_the_expected_order():
    """A narrow Gaussian event of width s samples on a circle of N: kurtosis ~ N / (s sqrt(2 pi))."""
    width = 3.0
    expected = N / (width * np.sqrt(2 * np.pi))
    assert ci.fm4(_bump(width), Z) == pytest.approx(expected, rel=0.25)

    healthy = 1e-6 * np.cos(Z * PHI) + _noise(2, 1e-8)
    faulty = healthy + 3e-7 * _bump(width)
    reference = ci.condition_indicators(healthy, Z)
    judged = ci.condition_indicators(faulty, Z, reference_variance=reference.residual_variance)
    assert reference.fm4 == pytest.approx(3.0, abs=0.4)
    assert judged.fm4 > 10 * reference.fm4
    assert judged.na4 > 10 * reference.na4
    assert judged.m6a > 10 * reference.m6a and judged.m8a > 10 * reference.m8a


def test_a_runout_raises_the_sideband_level():
    mesh = np.cos(Z * PHI)
    runout = (1 + 0.2 * np.cos(PHI)) * mesh           # amplitude modulation once per revolution
    assert ci.sideband_level_factor(runout, Z) > 5 * max(ci.sideband_level_factor(mesh + _noise(3, 1e-3), Z), 1e-3)
    assert ci.sideband_index(runout, Z) == pytest.approx(0.1, rel=1e-9)


def test_bad_input_names_the_field():
    with pytest.raises(ParameterError, match='tsa_mean'):
        ci.fm4(np.array([1.0, np.nan] * 64), Z)
    with pytest.raises(ParameterError, match='z'):
        ci.fm0(np.zeros(64), 40)


def test_na4_rescaled_to_a_reference_equals_na4_against_it():
    x = _noise(4) + 0.5 * _bump(2.0)
    own = ci.condition_indicators(x, Z)
    assert ci.with_na4_reference(own, 3.0).na4 == pytest.approx(ci.na4(x, Z, 3.0), rel=1e-12)
    assert ci.with_na4_reference(own, 3.0).fm4 == own.fm4


@pytest.fixture(scope='module')
def drawn_bench_bags(tmp_path_factory):
    """A drawn bench (values and forms away from the model's), healthy twice and with a defect or a runout."""
    from gear_bench.bags.reader import load_measurement
    from gear_bench.synthetic.drawn_bench import draw_bench, record
    from gear_model.physics.model import GearPairModel
    from gear_model.analysis.compare import default_model_path
    model = GearPairModel.from_yaml(default_model_path())
    draw = draw_bench(model, 23)
    cases = {'healthy': {}, 'healthy_again': {},
             'tooth_defect': {'tooth_defect': dict(wheel_tooth=11, stiffness_loss=0.3)},
             'wheel_runout': {'wheel_runout': dict(eccentricity_m=2e-5, phase_rad=0.4)}}
    out = {}
    for i, (name, effects) in enumerate(cases.items()):
        path = tmp_path_factory.mktemp('indicators') / name
        record(path, model, draw, [(600.0, 8.0, 3.0)], effects=effects, seed=30 + i, start='rest')
        out[name] = load_measurement(str(path))
    return out, model


def test_on_a_drawn_bench_a_tooth_defect_raises_fm4_na4_and_a_runout_fm0(drawn_bench_bags):
    from gear_bench.commands.indicators import reference_variances
    from gear_model.analysis.compare import measured_condition_indicators
    from gear_model.physics.geometry import GearGeometry
    bags, model = drawn_bench_bags
    g = GearGeometry.from_parameters(model.params)
    reference = reference_variances(measured_condition_indicators(bags['healthy'], g))
    ind = {name: measured_condition_indicators(m, g, reference)[0][1] for name, m in bags.items()}
    healthy = ind['healthy_again']
    for key in ('dte_wheel', 'accel_wheel'):
        assert healthy[key]['fm4'] < 6 and healthy[key]['na4'] < 6, healthy[key]
        assert ind['tooth_defect'][key]['fm4'] > 5 * healthy[key]['fm4'], key
        assert ind['tooth_defect'][key]['na4'] > 5 * healthy[key]['na4'], key
    # a runout: in the DTE's FM0 on its shaft (its once-per-revolution error adds to the peak-to-peak);
    # not in its sidebands: this bench's runout hardly modulates the mesh, and with the brake's torque
    # fluctuating (drawn) the healthy run's own sidebands scatter as much (sideband index x0.74 of the
    # second healthy run's; x1.4 with a steady brake, whose two healthy runs were one motion)
    runout = ind['wheel_runout']['dte_wheel']
    assert runout['fm0'] > 1.5 * healthy['dte_wheel']['fm0']
    assert 0.5 < runout['sideband_index'] / healthy['dte_wheel']['sideband_index'] < 2.0

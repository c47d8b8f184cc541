"""gear_model.analysis.residual: the floors a residual is judged against, with known answers.

A short bag of the paper's pair (made by this project's plant: these tests pin the
estimators, not a diagnosis) is compared with the model that made it; a known
excess is then added to the residual of one block and the estimators must find it
where it was put.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from gear_bench.bags.reader import load_measurement
from gear_bench.bags.synthesis import synthesize_bag
from gear_model.analysis.calibration import CALIBRATION_TOLERANCE
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel
from gear_model.analysis.residual import (TORQUE_BALANCE, Comparison, alias_families, discrepancy_floor,
                                          discrepancy_variances, family_chi2, order_family)

MODEL = GearPairModel.from_yaml(default_model_path())


@pytest.fixture(scope='module')
def comparison(tmp_path_factory):
    bag = tmp_path_factory.mktemp('residual') / 'bag'
    synthesize_bag(bag, MODEL, [(600.0, 6.0, 2.5)], seed=4, start='rolling', record_sensor_parameters=True)
    measurement = load_measurement(bag)
    chain = MeasurementChain.from_mapping(measurement.sensor_parameters)
    return Comparison(measurement, MODEL, chain, CALIBRATION_TOLERANCE, accel_gain_sd=0.0,
                      torque_covariance=np.zeros((4, 4)))


def _with_excess(evaluation, comparison, block, family, variance, seed=0):
    """The evaluation with complex noise of ``variance`` per order added to one family of one block."""
    rng = np.random.default_rng(seed)
    signal, shaft = block
    z = comparison.geometry.z1 if shaft == 'pinion' else comparison.geometry.z2
    residual = []
    for i, per in enumerate(evaluation.residual):
        per = dict(per)
        orders = comparison.targets['full'][i].measured.orders[shaft]
        mask = np.array([order_family(n, z) == family for n in orders])
        noise = (rng.standard_normal(orders.size) + 1j * rng.standard_normal(orders.size)) * math.sqrt(variance / 2)
        per[block] = per[block] + np.where(mask, noise, 0.0)
        residual.append(per)
    return replace(evaluation, residual=tuple(residual))


def test_alias_families_are_where_mesh_harmonics_near_the_daq_rate_fold():
    # 600 rpm at 50 kHz: 5000 samples per pinion revolution; 5000, 10000, 15000 mod 21 = 2, 4, 6
    assert alias_families(5000.0, 21) == {2, 4, 6}
    # 700 rpm: 4285.7 samples per revolution, no multiple lands on a whole order: nothing folds synchronously
    assert alias_families(50_000 / (700 / 60), 21) == set()
    # 900 rpm: 3333.3; only 3 x fs = 10000 samples is whole: family 4
    assert alias_families(50_000 / 15.0, 21) == {4}


def test_discrepancy_floor_finds_a_known_excess_in_its_family(comparison):
    evaluation = comparison.evaluate(MODEL)[0]
    block, family = ('dte', 'pinion'), 5
    base = discrepancy_floor(evaluation, comparison)
    residual = comparison.residuals['full']
    orders = residual.targets[0].measured.orders['pinion']
    sigma2 = float(np.mean(2.0 / residual.weights[0][block][orders % 21 == 5]))
    added = _with_excess(evaluation, comparison, block, family, 20.0 * sigma2)
    floor = discrepancy_floor(added, comparison)
    found = floor[block][family]['variance'] - base[block][family]['variance']
    # 9 orders x 1 condition: the excess is estimated within ~1/3 (the worst-condition mean of chi2 / 2 of 18 dof)
    assert found == pytest.approx(20.0 * sigma2, rel=0.4), (found, sigma2)
    assert floor[block][family]['spread'] > 0.0
    far = [f for f in (8, 9, 10) if f in floor[block]]
    assert all(floor[block][f]['variance'] < 3.0 * sigma2 + base[block][f]['variance'] for f in far)
    # a family with no excess keeps (about) the floor the model left
    assert floor['accel', 'wheel'] == base['accel', 'wheel']


def test_a_comparison_judged_with_its_discrepancy_floor_is_at_its_floor(comparison):
    evaluation = comparison.evaluate(MODEL)[0]
    residual = comparison.residuals['full']
    orders = residual.targets[0].measured.orders['pinion']
    sigma2 = float(np.mean(2.0 / residual.weights[0]['dte', 'pinion'][orders % 21 == 3]))
    added = _with_excess(evaluation, comparison, ('dte', 'pinion'), 3, 30.0 * sigma2, seed=1)
    row = next(f for f in family_chi2(added, comparison) if f['family'] == 'pinion order 3')
    assert row['above_floor'] and row['sensor'] in ('dte', 'best'), row
    judged = comparison.with_floor(discrepancy=discrepancy_variances(discrepancy_floor(added, comparison)))
    # the same residual against the floor it left: no family above it
    row = next(f for f in family_chi2(added, judged) if f['family'] == 'pinion order 3')
    assert not row['above_floor'], row
    assert not any(f['above_floor'] for f in family_chi2(added, judged)), family_chi2(added, judged)[:3]


def test_a_loss_the_model_lacks_is_kept_as_the_torque_balances_discrepancy(comparison):
    """The bench loses 0.05 N m more than the model (bearings at this speed: a loss of another form):
    the torque balance is above its floor, calibration's discrepancy floor keeps that loss, and judged
    against it the torque balance is at its floor."""
    m = comparison.measurement
    lossy = replace(m, input_torque_nm=m.input_torque_nm + 0.05)
    bench = Comparison(lossy, MODEL, comparison.chain, CALIBRATION_TOLERANCE, accel_gain_sd=0.0,
                       torque_covariance=np.zeros((4, 4)))
    evaluation = bench.evaluate(MODEL)[0]

    def balance(c):
        return next(f for f in family_chi2(c.evaluate(MODEL)[0], c) if f['family'] == 'torque balance')

    assert balance(bench)['above_floor'], balance(bench)
    floor = discrepancy_floor(evaluation, bench)
    assert math.sqrt(floor[TORQUE_BALANCE][0]['variance']) == pytest.approx(0.05, rel=0.2)
    judged = bench.with_floor(discrepancy=discrepancy_variances(floor))
    assert not balance(judged)['above_floor'], balance(judged)


def test_an_excess_one_sensor_alone_sees_is_above_the_floor(comparison):
    """A transmission error an accelerometer of response mesh_deflection does not see: the family is
    judged by the sensor in which it stands out, not averaged away by the other."""
    evaluation = comparison.evaluate(MODEL)[0]
    residual = comparison.residuals['full']
    orders = residual.targets[0].measured.orders['pinion']
    sigma2 = float(np.mean(2.0 / residual.weights[0]['dte', 'pinion'][orders % 21 == 0]))
    added = _with_excess(evaluation, comparison, ('dte', 'pinion'), 0, 40.0 * sigma2, seed=2)
    row = next(f for f in family_chi2(added, comparison) if f['family'] == 'mesh harmonics')
    assert row['above_floor'] and row['sensor'] == 'dte', row


def test_the_input_torque_alone_judges_a_shaft_order_only_where_the_model_predicts_it(comparison):
    """A rigid input shaft's model gives the drive's low-passed torque: torque ripple at a shaft order is
    the drive answering the gears' motion, not a prediction to judge. It judges the mesh harmonics (an
    input-shaft resonance's trace) and, with a compliant shaft, every family."""
    evaluation = comparison.evaluate(MODEL)[0]
    assert not evaluation.input_torque_resolved
    residual = comparison.residuals['full']
    orders = residual.targets[0].measured.orders['pinion']
    rows = {}
    for family, label in ((1, 'pinion order 1'), (0, 'mesh harmonics')):
        sigma2 = float(np.mean(2.0 / residual.weights[0]['torque', 'pinion'][orders % 21 == family]))
        added = _with_excess(evaluation, comparison, ('torque', 'pinion'), family, 40.0 * sigma2, seed=3)
        for resolved in (False, True):
            judged = replace(added, input_torque_resolved=resolved)
            rows[label, resolved] = next(f for f in family_chi2(judged, comparison) if f['family'] == label)
    assert not rows['pinion order 1', False]['above_floor'], rows['pinion order 1', False]
    assert rows['pinion order 1', False]['sensor'] != 'torque'
    for key in (('pinion order 1', True), ('mesh harmonics', False), ('mesh harmonics', True)):
        assert rows[key]['above_floor'] and rows[key]['sensor'] == 'torque', (key, rows[key])


#: A bench of the design with other shafts, inertias and backlash (config/scenarios/other_bench.yaml).
OTHER_BENCH = {'gear_pair.pinion.shaft_radius_m': 0.010, 'gear_pair.wheel.shaft_radius_m': 0.010,
               'gear_pair.pinion.moment_of_inertia_kg_m2': 2.43e-4,
               'gear_pair.wheel.moment_of_inertia_kg_m2': 4.20e-4, 'gear_pair.design_backlash_m': 5.0e-5}


def test_the_counting_floor_of_a_candidate_is_counted_on_its_own_motion(tmp_path):
    """A runout moves the shafts past other count edges: the encoders' counting error of that motion
    lands at a wheel family the runout does not touch. Judged against the base model's counting floor,
    the model with the true runout leaves that family above the floor (a false lead: "another effect");
    counted on its own motion (Comparison.counted_on), it is at the floor, and the base model's runout
    order stays far above it (the floor does not hide the effect)."""
    bench = MODEL.with_overrides(OTHER_BENCH)
    plant = bench.with_effect('pinion_runout', eccentricity_m=1.2e-5, phase_rad=0.7)
    synthesize_bag(tmp_path / 'bag', plant, [(600.0, 5.0, 5.0), (600.0, 10.0, 4.0)], seed=4)
    measurement = load_measurement(tmp_path / 'bag')
    chain = MeasurementChain.from_mapping(measurement.sensor_parameters)
    base = Comparison(measurement, bench, chain, CALIBRATION_TOLERANCE, accel_gain_sd=0.0)
    counted = base.counted_on(plant, chain)

    def above(c, model):
        return {f['family']: f['z_score'] for f in family_chi2(c.evaluate(model, chain)[0], c) if f['above_floor']}

    assert 'wheel order 16' in above(base, plant), above(base, plant)
    assert above(counted, plant) == {}
    assert above(counted, bench)['pinion order 1'] > 1e4


def test_a_condition_whose_accelerometer_clipped_is_compared_without_its_acceleration(tmp_path):
    # the DAQ's range at +-0.5 g: the plant's mesh acceleration clips on its peaks
    bag = tmp_path / 'clipped'
    synthesize_bag(bag, MODEL, [(600.0, 6.0, 2.5)], seed=4, start='rolling',
                   sensor_parameters={'accelerometer': {'adc_range_v': 0.05}})
    measurement = load_measurement(bag)
    fraction, rails = measurement.accel_saturation(measurement.segments[0])
    assert fraction > 1e-3 and rails == pytest.approx([-0.5 * 9.80665, 0.5 * 9.80665], rel=1e-3)
    comparison = Comparison(measurement, MODEL, MeasurementChain.from_mapping(measurement.sensor_parameters),
                            CALIBRATION_TOLERANCE, accel_gain_sd=0.0, torque_covariance=np.zeros((4, 4)))
    warning = next(w for w in comparison.warnings if 'saturated' in w)
    assert 'adc_range_v' in warning and 'sensitivity_v_per_g' in warning
    evaluation = comparison.evaluate(MODEL)[0]
    assert evaluation.dof_of(signal='accel') == 0 and evaluation.chi2_of(signal='accel') == 0.0
    # the encoders still judge the model that made the bag: at its floor
    assert evaluation.dof_of(signal='dte') > 0
    assert evaluation.chi2_of(signal='dte') / evaluation.dof_of(signal='dte') < 2.0
    assert evaluation.dof == evaluation.dof_of() < evaluation.vector.size   # left out, not counted


def test_an_unclipped_accelerometer_is_compared(comparison):
    assert comparison.measurement.accel_saturation(comparison.measurement.segments[0])[0] == 0.0
    assert not any('saturated' in w for w in comparison.warnings)
    assert comparison.evaluate(MODEL)[0].dof_of(signal='accel') > 0

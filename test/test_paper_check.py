"""paper-check and benchmark commands: Table 5, spectra, convergence, calibration, JSON keys."""
import argparse
import io
import json
import os
from contextlib import redirect_stdout

import numpy as np
import pytest

from gear_bench.commands import benchmark, paper_check
from gear_model.physics.model import GearPairModel


@pytest.fixture(scope='module')
def result():
    return paper_check.collect()


def test_table5_max_dte_within_30_percent_and_ratio_within_15_percent(result):
    t5 = result['table5']
    for key, paper in (('5nm', 3.6715e-5), ('10nm', 6.5268e-5)):
        assert t5[key]['paper_simulated_m'] == paper
        assert abs(t5[key]['max_dte_m'] / paper - 1.0) <= 0.30, key
    assert abs(t5['ratio_10_5'] / 1.7777 - 1.0) <= 0.15


def test_max_dte_excludes_the_backlash_offset(result):
    model = GearPairModel.from_yaml(paper_check.default_model_path())
    from gear_model.physics.dynamics import simulate
    res = simulate(model, 0.2, 600, 5.0)
    d = res.mesh_deflection_m()
    assert np.allclose(res['dte[m]'] - d, res.spec.half_backlash_m)
    assert result['table5']['half_backlash_m']['5nm'] == pytest.approx(res.spec.half_backlash_m)


def test_calibrated_wheel_shaft_radius_is_the_least_squares_optimum():
    model = GearPairModel.from_yaml(paper_check.default_model_path())
    r0 = model.params.wheel.shaft_radius_m

    def cost(r):
        res = paper_check.table5_residuals(
            model.with_overrides({'gear_pair.wheel.shaft_radius_m': r}))
        return 0.5 * float(np.sum(res ** 2))
    c0 = cost(r0)
    assert c0 <= cost(r0 - 0.0005) and c0 <= cost(r0 + 0.0005)
    assert c0 < 0.01                                   # residuals of a few percent


def test_spectra_at_800rpm_dte_dominant_is_fm_and_offline_meshing_lowers_the_accel_harmonic(result):
    sp = result['spectra_800rpm_20nm']
    fm = sp['mesh_frequency_hz']
    assert fm == pytest.approx(280.0)
    for label in ('offline_meshing', 'no_offline_meshing'):
        assert sp[label]['dte_dominant_frequency_hz'] == pytest.approx(fm, abs=1.0)
    # the paper's trend (8 fm -> 6 fm): off-line meshing moves the dominant harmonic down
    assert sp['offline_meshing']['accel_dominant_harmonic'] < \
        sp['no_offline_meshing']['accel_dominant_harmonic']
    assert sp['offline_meshing']['accel_rms_m_s2'] < sp['no_offline_meshing']['accel_rms_m_s2']


def test_convergence_figures(result):
    c = result['convergence']
    assert c['max_dte_change_on_step_halving'] < 1e-3
    assert c['rk4_vs_solve_ivp_rms_relative_to_dte'] < 5e-3


def test_geometry_rows(result):
    g = result['geometry']
    assert g['contact_ratio'] == pytest.approx(1.63, abs=0.01)
    assert g['contact_ratio_paper'] == 1.6535
    assert g['mesh_frequency_600rpm_hz'] == pytest.approx(210.0)
    assert g['output_shaft_600rpm_hz'] == pytest.approx(5.68, abs=0.005)
    s = result['stiffness']
    assert np.all(np.diff(s['pom_modulus_pa']) < 0)
    assert s['mean_stiffness_slope_n_m_per_nm'] < 0           # falls with load (Fig. 10)
    assert s['mean_stiffness_n_m'][-1] < s['mean_stiffness_n_m'][1]
    assert np.all(np.diff(s['contact_ratio_real']) > 0) and max(s['contact_ratio_real']) < 2


def test_effect_signature_rows(result):
    e = result['effect_signatures']
    assert e['pinion_runout']['dte_at_pinion_order_m'] == pytest.approx(2e-5, rel=0.05)
    assert e['wheel_runout']['dte_at_wheel_order_m'] == pytest.approx(2e-5, rel=0.05)
    assert min(e['tooth_defect']['dte_at_wheel_orders_1_2_3_m']) > \
        100 * max(e['tooth_defect']['baseline_dte_at_wheel_orders_1_2_3_m'])
    assert 0.85 < e['sliding_friction']['efficiency'] < 1.0
    c = e['input_shaft_compliance']
    assert c['input_torque_ringing_hz'] == pytest.approx(c['predicted_frequency_hz'], rel=0.05)


def test_table_and_json_output(result):
    text = paper_check.format_table(result)
    for needle in ('Table 5', '1.6535', '3.6715e-05', '6.5268e-05', '6 fm', '8 fm', 'solve_ivp'):
        assert needle in text
    json.dumps(result)                                  # JSON-serialisable as documented


def test_benchmark_reports_rk4_and_matched_solve_ivp_side_by_side():
    out = benchmark.measure(seconds=0.02, repeats=1, match_s=0.01)
    assert out['rk4_paper']['real_time_factor_median'] > 0
    m = out['matched']
    assert m['solve_ivp_best_matched'] is not None
    assert m['solve_ivp_best_matched']['dte_rms_error_rel'] <= m['rk4_dte_rms_error_rel']
    assert m['speedup_vs_solve_ivp'] > 1.0
    text = benchmark.format_report(out)
    assert 'real-time factor' in text and 'solve_ivp' in text
    parser = argparse.ArgumentParser()
    benchmark.add_arguments(parser)
    args = parser.parse_args(['--json', '--seconds', '0.01', '--repeats', '1', '--match-s', '0.005'])
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert benchmark.run(args) == 0
    assert 'speedup_vs_solve_ivp' in json.loads(buf.getvalue())['matched']
    # each catalogue effect's cost alone, by name
    assert set(out['effect_cost_ns_per_sample']) == {name for name, _ in benchmark.CATALOGUE_EFFECTS}
    assert 'added ns/sample' in text


def test_benchmark_against_another_build_times_both_in_one_child_chunk_by_chunk_and_names_a_bad_ref(tmp_path, capsys):
    """A source tree given as REF (here this one: the ratio is one build against itself) is loaded next to this
    build in each child process and their plants are timed chunk by chunk in turn; the ratio is the median
    of neighbouring chunks' ratios, between its quartiles; a REF that is neither a tree nor a git ref is
    refused."""
    tree = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(benchmark.__file__))))
    if not os.path.isdir(os.path.join(tree, 'config')):
        pytest.skip('gear_bench imported from an installed copy, not from a source tree: %s' % tree)
    out = benchmark.compare_builds(tree, seconds=0.02, repeats=2, rounds=2)
    assert out['chunks_per_round'] == 2 and out['chunk_samples'] == 1000
    for name in ('this build', tree):
        assert os.path.realpath(out['gear_model'][name]) == os.path.realpath(os.path.join(tree, 'gear_model'))
        ns = out['median_ns_per_sample'][name]
        assert ns['paper'] > 0 and ns['all_effects'] > 0
    for case in ('paper', 'all_effects'):
        low, high = out['speed_ratio_quartiles'][case]
        assert 0 < low <= out['speed_ratio_this_over_reference'][case] <= high
    assert ('speed ratio' in benchmark.format_comparison(out)) and 'quartiles' in benchmark.format_comparison(out)
    parser = argparse.ArgumentParser()
    benchmark.add_arguments(parser)
    args = parser.parse_args(['--against', str(tmp_path / 'no-such-build')])
    assert benchmark.run(args) == 2
    err = capsys.readouterr().err
    assert '--against' in err and 'no-such-build' in err and 'fix:' in err
    args = parser.parse_args(['--against', tree, '--seconds', '0.01', '--repeats', '1', '--rounds', '1'])
    assert benchmark.run(args) == 2
    err = capsys.readouterr().err
    assert '--rounds 1' in err and '1 chunks' in err and 'fix:' in err

"""`gear-bench paper-check [--json] [--calibrate]`: the table "paper vs this model".

Every quantity of issue 2 "what it must show" next to the paper's value
(Xiong et al. 2024, shared/seeds), computed with the model file
``config/models/paper.yaml`` (``--model`` for another). The JSON keys are
documented in docs/validation.md.

Definition used for Table 5: *maximum DTE* = the largest elastic mesh deflection
along the line of action over two wheel revolutions of steady rolling,
``max(dte - e_d - b_act/2)``, i.e. the DTE ``rb1 theta1 - rb2 theta2`` without the
constant backlash offset b_act/2 (and without the geometric transmission error).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

PAPER = {
    'contact_ratio': 1.6535,
    'mesh_frequency_600rpm_hz': 210.0,
    'output_shaft_600rpm_hz': 5.68,
    'max_dte_simulated_m': {5.0: 3.6715e-5, 10.0: 6.5268e-5},
    'max_dte_measured_m': {5.0: 3.2875e-5, 10.0: 5.3205e-5},
    'max_dte_ratio_10_5': 6.5268e-5 / 3.6715e-5,
    'accel_dominant_harmonic_offline': 6,
    'accel_dominant_harmonic_no_offline': 8,
    'dte_dominant_frequency': 'fm',
}
TABLE5_TOLERANCE = 0.30
RATIO_TOLERANCE = 0.15
SETTLE_S = 0.05
CALIBRATION_BOUNDS_M = (0.004, 0.030)


def default_model_path():
    """config/models/paper.yaml of the repository (or the installed share)."""
    from gear_model.physics.parameters import default_config_path
    return os.path.join(os.path.dirname(default_config_path()), 'models', 'paper.yaml')


def max_dte_m(model, input_torque_nm, pinion_speed_rpm=600.0, wheel_revolutions=2.0):
    """Maximum elastic mesh deflection (module docstring) in steady rolling [m]."""
    from gear_model.physics.dynamics import simulate
    z1, z2 = model.params.pinion.teeth, model.params.wheel.teeth
    wheel_rev_s = 60.0 / pinion_speed_rpm * z2 / z1
    res = simulate(model, SETTLE_S + wheel_revolutions * wheel_rev_s, pinion_speed_rpm,
                   input_torque_nm)
    start = int(SETTLE_S * res.sample_rate_hz)
    return float(res.mesh_deflection_m()[start:].max())


def table5_residuals(model):
    """Relative errors of the maximum DTE vs the paper's simulated Table 5 values."""
    return np.array([max_dte_m(model, t) / ref - 1.0
                     for t, ref in PAPER['max_dte_simulated_m'].items()])


def calibrate_wheel_shaft_radius(model, bounds_m=CALIBRATION_BOUNDS_M):
    """Least-squares fit of the wheel shaft radius r_int (Eq. 18) to Table 5 (simulated).

    Minimises sum_i (DTE_max,i(r) / DTE_paper,i - 1)^2 over the 5 and 10 N m cases
    with scipy.optimize.least_squares (one parameter, two residuals).

    Returns
    -------
    dict
        ``wheel_shaft_radius_m`` (optimum), ``residuals`` (relative, at the optimum),
        ``cost`` (0.5 sum r^2), ``nfev``.
    """
    from scipy.optimize import least_squares
    key = 'gear_pair.wheel.shaft_radius_m'

    def residuals(x):
        return table5_residuals(model.with_overrides({key: float(x[0])}))

    x0 = model.params.wheel.shaft_radius_m
    fit = least_squares(residuals, [x0], bounds=([bounds_m[0]], [bounds_m[1]]),
                        diff_step=1e-3, xtol=1e-6)
    return {'parameter': key, 'wheel_shaft_radius_m': float(fit.x[0]),
            'residuals': [float(r) for r in fit.fun], 'cost': float(fit.cost),
            'nfev': int(fit.nfev)}


def _spectrum(x, fs):
    x = np.asarray(x, float) - np.mean(x)
    amp = np.abs(np.fft.rfft(x * np.hanning(len(x)))) * 4.0 / len(x)
    return np.fft.rfftfreq(len(x), 1.0 / fs), amp


def spectra_800rpm(model_offline, model_no_offline, input_torque_nm=20.0, duration_s=1.0):
    """DTE dominant frequency and acceleration harmonics at 800 rpm (Fig. 13)."""
    from gear_model.physics.dynamics import simulate
    out = {}
    fm = 800.0 / 60.0 * model_offline.params.pinion.teeth
    for label, model in (('offline_meshing', model_offline), ('no_offline_meshing', model_no_offline)):
        res = simulate(model, SETTLE_S + duration_s, 800.0, input_torque_nm)
        start = int(SETTLE_S * res.sample_rate_hz)
        f, dte = _spectrum(res['dte[m]'][start:], res.sample_rate_hz)
        _, acc = _spectrum(res['dte_accel[m/s^2]'][start:], res.sample_rate_hz)
        harmonics = np.array([acc[np.argmin(np.abs(f - k * fm))] for k in range(1, 21)])
        ranked = np.argsort(harmonics)[::-1] + 1
        out[label] = {
            'dte_dominant_frequency_hz': float(f[np.argmax(dte)]),
            'accel_dominant_harmonic': int(ranked[0]),
            'accel_top_harmonics': [int(k) for k in ranked[:5]],
            'accel_harmonic_amplitudes_m_s2': [float(a) for a in harmonics],
            'dte_rms_m': float(np.std(res['dte[m]'][start:])),
            'accel_rms_m_s2': float(np.std(res['dte_accel[m/s^2]'][start:])),
            'contact_ratio_real': float(res.spec.mesh.contact_ratio_real),
            'mesh_natural_frequency_hz': float(math.sqrt(
                res.spec.mean_stiffness_n_m / res.spec.equivalent_mass_kg) / (2 * math.pi)),
        }
    out['mesh_frequency_hz'] = fm
    return out


def convergence(model, input_torque_nm=10.0, pinion_speed_rpm=600.0):
    """Step halving and RK4 vs solve_ivp (rtol 1e-9) on the Table 5 case."""
    from gear_model.physics.dynamics import simulate
    from gear_model.physics.reference import reference_simulate
    coarse = simulate(model, 0.3, pinion_speed_rpm, input_torque_nm)
    fine = simulate(model, 0.3, pinion_speed_rpm, input_torque_nm, substeps=2 * coarse.substeps)
    a, b = coarse.mesh_deflection_m().max(), fine.mesh_deflection_m().max()
    duration = 0.04
    rk4 = simulate(model, duration, pinion_speed_rpm, input_torque_nm)
    ref = reference_simulate(model, duration, pinion_speed_rpm, input_torque_nm, rtol=1e-9)
    d_ref = ref['dte[m]']
    err = float(np.sqrt(np.mean((rk4['dte[m]'] - d_ref) ** 2)))
    return {
        'rk4_substeps_per_sample': int(coarse.substeps),
        'omega_h': float(coarse.spec.mesh_natural_frequency_rad_s / coarse.sample_rate_hz
                         / coarse.substeps),
        'max_dte_change_on_step_halving': float(abs(a / b - 1.0)),
        'rk4_vs_solve_ivp_rms_relative_to_dte': err / float(np.sqrt(np.mean(d_ref ** 2))),
        'rk4_vs_solve_ivp_rms_relative_to_dte_fluctuation':
            err / float(np.sqrt(np.mean((d_ref - d_ref.mean()) ** 2))),
        'solve_ivp_duration_s': duration,
    }


def stiffness_trends(model, loads_nm=(2.0, 5.0, 10.0, 15.0, 20.0), pinion_speed_rpm=600.0):
    """POM modulus, mean mesh stiffness and real contact ratio vs load (Figs. 1, 10, 11)."""
    specs = [model.build_spec(t, pinion_speed_rpm) for t in loads_nm]
    k = np.array([s.mean_stiffness_n_m for s in specs])
    slope, intercept = np.polyfit(loads_nm, k, 1)
    fit = slope * np.asarray(loads_nm) + intercept
    r2 = 1.0 - np.sum((k - fit) ** 2) / np.sum((k - k.mean()) ** 2)
    terms = specs[1].mesh.terms
    steel = 1.0 / sum(1.0 / np.mean(terms[n]) for n in ('bending1', 'shear1', 'axial1', 'body1'))
    pom = 1.0 / sum(1.0 / np.mean(terms[n]) for n in ('bending2', 'shear2', 'axial2', 'body2'))
    return {
        'loads_nm': list(loads_nm),
        'root_temperature_c': [float(s.mesh.temperature_c) for s in specs],
        'pom_modulus_pa': [float(s.mesh.pom_modulus_pa) for s in specs],
        'mean_stiffness_n_m': [float(v) for v in k],
        'mean_stiffness_linear_fit_r2': float(r2),
        'mean_stiffness_slope_n_m_per_nm': float(slope),
        'contact_ratio_real': [float(s.mesh.contact_ratio_real) for s in specs],
        'steel_to_pom_tooth_stiffness_ratio_5nm': float(steel / pom),
    }


def _amplitude(x, f_hz, fs):
    """Amplitude at f_hz (Hann-windowed single-bin DFT of x minus its mean)."""
    x = np.asarray(x, float) - np.mean(x)
    t = np.arange(len(x)) / fs
    w = np.hanning(len(x))
    return float(2.0 * abs(np.sum(w * x * np.exp(-2j * math.pi * f_hz * t))) / np.sum(w))


def effect_signatures(model, input_torque_nm=5.0, pinion_speed_rpm=600.0):
    """Each bench effect's predicted signature next to what its catalogue entry says.

    Four wheel revolutions at 600 rpm, 5 N m, the model with and without the effect.
    """
    from gear_model import effects
    from gear_model.physics.dynamics import PlantStepper, simulate
    z1, z2 = model.params.pinion.teeth, model.params.wheel.teeth
    f1 = pinion_speed_rpm / 60.0
    f2, fm = f1 * z1 / z2, f1 * z1
    duration = 4.0 * z2 / fm
    fs = 50_000

    def run(m):
        return simulate(m, duration, pinion_speed_rpm, input_torque_nm, fs)
    base = run(model)
    out = {}
    ecc = 2e-5
    r = run(model.with_effect('pinion_runout', eccentricity_m=ecc))
    out['pinion_runout'] = {
        'eccentricity_m': ecc, 'dte_at_pinion_order_m': _amplitude(r['dte[m]'], f1, fs),
        'accel_at_fm_plus_pinion_order_m_s2': _amplitude(r['dte_accel[m/s^2]'], fm + f1, fs),
        'baseline_accel_at_fm_plus_pinion_order_m_s2':
            _amplitude(base['dte_accel[m/s^2]'], fm + f1, fs)}
    r = run(model.with_effect('wheel_runout', eccentricity_m=ecc))
    out['wheel_runout'] = {
        'eccentricity_m': ecc, 'dte_at_wheel_order_m': _amplitude(r['dte[m]'], f2, fs),
        'accel_at_fm_plus_wheel_order_m_s2': _amplitude(r['dte_accel[m/s^2]'], fm + f2, fs),
        'baseline_accel_at_fm_plus_wheel_order_m_s2':
            _amplitude(base['dte_accel[m/s^2]'], fm + f2, fs)}
    r = run(model.with_effect('tooth_defect', wheel_tooth=5, stiffness_loss=0.3))
    out['tooth_defect'] = {
        'stiffness_loss': 0.3,
        'dte_at_wheel_orders_1_2_3_m': [_amplitude(r['dte[m]'], k * f2, fs) for k in (1, 2, 3)],
        'baseline_dte_at_wheel_orders_1_2_3_m': [_amplitude(base['dte[m]'], k * f2, fs)
                                                 for k in (1, 2, 3)],
        'extra_max_deflection_m': float(r.mesh_deflection_m().max()
                                        - base.mesh_deflection_m().max())}
    r = run(model.with_effect('sliding_friction', friction_coefficient=0.2))
    t_in = float(r['input_torque[N*m]'].mean())
    out['sliding_friction'] = {
        'friction_coefficient': 0.2,
        'efficiency': float(r['output_torque[N*m]'].mean() * f2 / (t_in * f1)),
        'dte_mesh_harmonic_change_1_2': [
            _amplitude(r['dte[m]'], k * fm, fs) / _amplitude(base['dte[m]'], k * fm, fs) - 1.0
            for k in (1, 2)]}
    r = run(model.with_effect('profile_error', amplitudes_m=[0.0, 2e-6], phases_rad=[0.0, 0.0]))
    diff = r['dte[m]'] - base['dte[m]']
    out['profile_error'] = {'amplitude_2fm_m': 2e-6,
                            'dte_change_at_1_2_3_fm_m': [_amplitude(diff, k * fm, fs)
                                                         for k in (1, 2, 3)]}
    compliance = effects.get('input_shaft_compliance')(damping_ratio=0.02)
    m = model.with_effect('input_shaft_compliance', **compliance.params)
    st = PlantStepper(m, fs, input_torque_nm, pinion_speed_rpm)
    load = input_torque_nm * z2 / z1
    st.advance(500, input_torque_nm, load)
    ring = st.advance(10_000, input_torque_nm + 1.0, load)[:, 10]
    spec = np.abs(np.fft.rfft((ring - ring.mean()) * np.hanning(len(ring))))
    freqs = np.fft.rfftfreq(len(ring), 1.0 / fs)
    band = (freqs > 50.0) & (freqs < 2000.0)
    out['input_shaft_compliance'] = {
        'predicted_frequency_hz': compliance.natural_frequency_hz(
            m.build_spec(input_torque_nm, pinion_speed_rpm)),
        'input_torque_ringing_hz': float(freqs[band][np.argmax(spec[band])])}
    return out


def collect(model_path=None, calibrate=False):
    """All paper-check quantities as a JSON-ready dict (keys: docs/validation.md)."""
    from gear_model.physics.geometry import GearGeometry, mesh_frequency_hz, shaft_frequencies_hz
    from gear_model.physics.model import GearPairModel
    path = model_path or default_model_path()
    model = GearPairModel.from_yaml(path)
    no_offline = model.without_effect('offline_meshing')
    g = GearGeometry.from_parameters(model.params)
    f1, f2 = shaft_frequencies_hz(600.0, g.z1, g.z2)
    out = {
        'model_file': path,
        'effects': list(model.effect_names),
        'geometry': {
            'contact_ratio': g.contact_ratio, 'contact_ratio_paper': PAPER['contact_ratio'],
            'contact_ratio_printed_formula': g.contact_ratio_printed_formula,
            'mesh_frequency_600rpm_hz': float(mesh_frequency_hz(600.0, g.z1)),
            'pinion_shaft_600rpm_hz': float(f1), 'output_shaft_600rpm_hz': float(f2),
        },
        'stiffness': stiffness_trends(model),
    }
    sim = {t: max_dte_m(model, t) for t in PAPER['max_dte_simulated_m']}
    rows = {}
    for t, value in sim.items():
        paper_sim, paper_meas = PAPER['max_dte_simulated_m'][t], PAPER['max_dte_measured_m'][t]
        rows['{:g}nm'.format(t)] = {
            'max_dte_m': value, 'paper_simulated_m': paper_sim, 'paper_measured_m': paper_meas,
            'error_vs_paper_simulated': value / paper_sim - 1.0,
            'error_vs_paper_measured': value / paper_meas - 1.0,
            'within_tolerance': abs(value / paper_sim - 1.0) <= TABLE5_TOLERANCE}
    ratio = sim[10.0] / sim[5.0]
    out['table5'] = {
        'definition': 'max over 2 wheel revolutions of steady rolling at 600 rpm of the elastic '
                      'mesh deflection dte - e_d - b_act/2 (DTE without the backlash offset)',
        'tolerance': TABLE5_TOLERANCE, **rows,
        'ratio_10_5': ratio, 'ratio_10_5_paper': PAPER['max_dte_ratio_10_5'],
        'ratio_error': ratio / PAPER['max_dte_ratio_10_5'] - 1.0,
        'ratio_tolerance': RATIO_TOLERANCE,
        'ratio_within_tolerance': abs(ratio / PAPER['max_dte_ratio_10_5'] - 1.0) <= RATIO_TOLERANCE,
        'half_backlash_m': {'{:g}nm'.format(t): model.build_spec(t, 600.0).half_backlash_m
                            for t in sim},
        'calibrated_parameter': 'gear_pair.wheel.shaft_radius_m',
        'calibrated_value_m': model.params.wheel.shaft_radius_m,
        'calibration_cost': 0.5 * float(sum((sim[t] / ref - 1.0) ** 2
                                            for t, ref in PAPER['max_dte_simulated_m'].items())),
    }
    if calibrate:
        out['table5']['calibration'] = calibrate_wheel_shaft_radius(model)
    out['spectra_800rpm_20nm'] = spectra_800rpm(model, no_offline)
    out['spectra_800rpm_20nm']['paper_accel_dominant_harmonic'] = {
        'offline_meshing': PAPER['accel_dominant_harmonic_offline'],
        'no_offline_meshing': PAPER['accel_dominant_harmonic_no_offline']}
    out['convergence'] = convergence(model)
    out['effect_signatures'] = effect_signatures(model)
    return out


def format_table(r):
    """Human-readable 'paper vs this model' table of :func:`collect`'s result."""
    lines = []
    add = lines.append
    add('paper-check: {}  (effects: {})'.format(r['model_file'], ', '.join(r['effects'])))
    add('{:<52} {:>14} {:>14}  {}'.format('quantity', 'paper', 'this model', 'note'))
    add('-' * 100)
    g = r['geometry']

    def row(name, paper, model, note=''):
        add('{:<52} {:>14} {:>14}  {}'.format(name, paper, model, note))
    row('theoretical contact ratio', '1.6535', '{:.4f}'.format(g['contact_ratio']),
        'printed Eqs. 3-4 literally: {:.4f}'.format(g['contact_ratio_printed_formula']))
    row('mesh frequency at 600 rpm [Hz]', '210', '{:.2f}'.format(g['mesh_frequency_600rpm_hz']))
    row('output shaft at 600 rpm [Hz]', '5.68', '{:.3f}'.format(g['output_shaft_600rpm_hz']))
    s = r['stiffness']
    row('POM modulus 2..20 N m [GPa]', 'falls (Fig. 1)',
        '{:.3f}..{:.3f}'.format(s['pom_modulus_pa'][0] / 1e9, s['pom_modulus_pa'][-1] / 1e9))
    row('mean mesh stiffness 2..20 N m [MN/m]', 'falls ~linear',
        '{:.3f}..{:.3f}'.format(s['mean_stiffness_n_m'][0] / 1e6, s['mean_stiffness_n_m'][-1] / 1e6),
        'linear fit R^2 = {:.4f}'.format(s['mean_stiffness_linear_fit_r2']))
    row('real contact ratio 2..20 N m', 'rises, < 2',
        '{:.3f}..{:.3f}'.format(s['contact_ratio_real'][0], s['contact_ratio_real'][-1]))
    row('steel / POM tooth stiffness (5 N m)', '~100 (sec. 3.6)',
        '{:.0f}'.format(s['steel_to_pom_tooth_stiffness_ratio_5nm']))
    t5 = r['table5']
    for key in ('5nm', '10nm'):
        v = t5[key]
        row('max DTE {} [m] (Table 5, simulated)'.format(key.replace('nm', ' N m')),
            '{:.4e}'.format(v['paper_simulated_m']), '{:.4e}'.format(v['max_dte_m']),
            '{:+.1f} % ({}; measured {:.4e}: {:+.1f} %)'.format(
                100 * v['error_vs_paper_simulated'], 'ok' if v['within_tolerance'] else 'OUT',
                v['paper_measured_m'], 100 * v['error_vs_paper_measured']))
    row('max DTE ratio 10/5 N m', '{:.3f}'.format(t5['ratio_10_5_paper']),
        '{:.3f}'.format(t5['ratio_10_5']), '{:+.1f} % ({}, tolerance 15 %)'.format(
            100 * t5['ratio_error'], 'ok' if t5['ratio_within_tolerance'] else 'OUT'))
    add('  max DTE = ' + t5['definition'])
    add('  calibrated: {} = {:.4g} m (least squares to the two simulated Table 5 values, '
        'cost {:.3g})'.format(t5['calibrated_parameter'], t5['calibrated_value_m'],
                             t5['calibration_cost']))
    if 'calibration' in t5:
        c = t5['calibration']
        add('  --calibrate: optimum {:.5g} m, residuals {}, cost {:.3g}, {} evaluations'.format(
            c['wheel_shaft_radius_m'], ['{:+.2%}'.format(x) for x in c['residuals']], c['cost'],
            c['nfev']))
    sp = r['spectra_800rpm_20nm']
    fm = sp['mesh_frequency_hz']
    for label, name in (('offline_meshing', 'with off-line meshing'),
                        ('no_offline_meshing', 'without off-line meshing')):
        v = sp[label]
        row('800 rpm 20 N m {}: DTE dominant [Hz]'.format(name), 'fm = {:g}'.format(fm),
            '{:g}'.format(v['dte_dominant_frequency_hz']))
        row('800 rpm 20 N m {}: accel dominant'.format(name),
            '{} fm'.format(sp['paper_accel_dominant_harmonic'][label]),
            '{} fm'.format(v['accel_dominant_harmonic']),
            'top: {}; mesh f_n {:.0f} Hz'.format(
                ', '.join('{}fm'.format(k) for k in v['accel_top_harmonics']),
                v['mesh_natural_frequency_hz']))
    c = r['convergence']
    row('RK4 step halving: max DTE change', '< 0.1 %', '{:.2e} %'.format(
        100 * c['max_dte_change_on_step_halving']), '{} step(s)/sample, omega h = {:.3f}'.format(
            c['rk4_substeps_per_sample'], c['omega_h']))
    row('RK4 vs solve_ivp (rtol 1e-9) RMS', '< 0.5 %', '{:.2e} %'.format(
        100 * c['rk4_vs_solve_ivp_rms_relative_to_dte']),
        'relative to the DTE fluctuation: {:.2e} %'.format(
            100 * c['rk4_vs_solve_ivp_rms_relative_to_dte_fluctuation']))
    e = r['effect_signatures']
    add('effect signatures (600 rpm, 5 N m; catalogue entry -> this model):')
    v = e['pinion_runout']
    add('  pinion_runout e = {:.1e} m: DTE at f_pinion {:.3e} m; accel at fm+f_pinion {:.3g} m/s^2 '
        '(baseline {:.2g})'.format(v['eccentricity_m'], v['dte_at_pinion_order_m'],
                                   v['accel_at_fm_plus_pinion_order_m_s2'],
                                   v['baseline_accel_at_fm_plus_pinion_order_m_s2']))
    v = e['wheel_runout']
    add('  wheel_runout e = {:.1e} m: DTE at f_wheel {:.3e} m; accel at fm+f_wheel {:.3g} m/s^2 '
        '(baseline {:.2g})'.format(v['eccentricity_m'], v['dte_at_wheel_order_m'],
                                   v['accel_at_fm_plus_wheel_order_m_s2'],
                                   v['baseline_accel_at_fm_plus_wheel_order_m_s2']))
    v = e['tooth_defect']
    add('  tooth_defect loss 0.3: DTE at 1,2,3 x f_wheel {} m (baseline {}); max deflection '
        '+{:.2e} m'.format(', '.join('{:.2e}'.format(a) for a in v['dte_at_wheel_orders_1_2_3_m']),
                          ', '.join('{:.0e}'.format(a) for a in v['baseline_dte_at_wheel_orders_1_2_3_m']),
                          v['extra_max_deflection_m']))
    v = e['sliding_friction']
    add('  sliding_friction mu 0.2: efficiency {:.3f}; DTE at fm {:+.1%}, at 2 fm {:+.1%}'.format(
        v['efficiency'], *v['dte_mesh_harmonic_change_1_2']))
    v = e['profile_error']
    add('  profile_error 2e-6 m at 2 fm: DTE change at fm, 2 fm, 3 fm = {:.2e}, {:.2e}, {:.2e} m'.format(
        *v['dte_change_at_1_2_3_fm_m']))
    v = e['input_shaft_compliance']
    add('  input_shaft_compliance: predicted f_s {:.0f} Hz, input torque rings at {:.0f} Hz'.format(
        v['predicted_frequency_hz'], v['input_torque_ringing_hz']))
    return '\n'.join(lines)


def add_arguments(parser):
    """CLI options."""
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument('--model', default=None, help='model YAML (default config/models/paper.yaml)')
    parser.add_argument('--calibrate', action='store_true',
                        help='also re-run the least-squares calibration of the wheel shaft radius')


def run(args):
    """Compute and print the table (or JSON); exit code 1 if a paper tolerance is missed."""
    start = time.perf_counter()
    result = collect(args.model, calibrate=args.calibrate)
    result['elapsed_s'] = time.perf_counter() - start
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write('\n')
    else:
        print(format_table(result))
    t5 = result['table5']
    ok = t5['5nm']['within_tolerance'] and t5['10nm']['within_tolerance'] and \
        t5['ratio_within_tolerance']
    return 0 if ok else 1

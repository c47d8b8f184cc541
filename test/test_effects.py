"""Effects catalogue: registry, validation, model YAML, and each effect's measurement signature."""
import math

import numpy as np
import pytest

from gear_model import effects
from gear_model.physics.dynamics import simulate
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError

PAPER = 'config/models/paper.yaml'
FS = 50_000
RPM = 600.0
F1 = RPM / 60.0                # pinion order [Hz]
F2 = F1 * 21 / 37              # wheel order [Hz]
FM = F1 * 21                   # mesh frequency [Hz]
WHEEL_REV_S = 37 / FM


def amplitude(x, f_hz, fs=FS):
    """Amplitude of the sinusoid at f_hz in x (Hann-windowed single-bin DFT, mean removed)."""
    x = np.asarray(x, float) - np.mean(x)
    t = np.arange(len(x)) / fs
    w = np.hanning(len(x))
    return 2.0 * abs(np.sum(w * x * np.exp(-2j * math.pi * f_hz * t))) / np.sum(w)


@pytest.fixture(scope='module')
def paper():
    return GearPairModel.from_yaml(PAPER)


@pytest.fixture(scope='module')
def base_run(paper):
    return simulate(paper, 6 * WHEEL_REV_S, RPM, 5.0)


# ---- catalogue and validation -------------------------------------------------

def test_catalogue_has_the_paper_and_bench_effects():
    assert set(effects.PAPER_EFFECTS) == {'temperature_softening', 'offline_meshing',
                                          'thermal_backlash', 'backlash',
                                          'static_transmission_error'}
    assert {'pinion_runout', 'wheel_runout', 'tooth_defect', 'sliding_friction',
            'profile_error', 'input_shaft_compliance'} <= set(effects.REGISTRY)


@pytest.mark.parametrize('name', list(effects.REGISTRY))
def test_every_effect_is_fully_described(name):
    d = effects.get(name).describe()
    assert d['enters'] in effects.ENTRY_KINDS
    assert d['equations'] and d['signature'] and d['signature_orders'] and d['physics']
    assert d['load_scaling'] in ('none', 'linear', 'superlinear', 'inverse', 'sublinear')
    for pname, p in d['parameters'].items():
        assert p['unit'] and p['range'][0] <= p['range'][1], pname
        # the name carries its unit (docs/design.md conventions)
        assert p['unit'] == '-' or pname.endswith(('_m', '_rad', '_kg_m2', '_n_m_per_rad')), pname


def test_unknown_effect_parameter_and_range_errors_name_the_field(paper):
    with pytest.raises(ParameterError, match='effects.bogus'):
        paper.with_effect('bogus')
    with pytest.raises(ParameterError, match='effects.pinion_runout.eccentricity'):
        paper.with_effect('pinion_runout', eccentricity=1e-5)
    with pytest.raises(ParameterError, match=r'effects.pinion_runout.eccentricity_m.*\[0, 0.0005\]'):
        paper.with_effect('pinion_runout', eccentricity_m=1.0)
    with pytest.raises(ParameterError, match='nan'):
        paper.with_effect('sliding_friction', friction_coefficient=float('nan'))
    with pytest.raises(ParameterError, match='integer'):
        paper.with_effect('tooth_defect', wheel_tooth=2.5)
    with pytest.raises(ParameterError, match='phases_rad'):
        paper.with_effect('profile_error', amplitudes_m=[1e-6, 1e-6], phases_rad=[0.0])
    model = paper.with_effect('tooth_defect', wheel_tooth=37)
    with pytest.raises(ParameterError, match=r'wheel_tooth.*\[0, 36\]'):
        model.build_spec(5.0, RPM)


def test_thermal_backlash_needs_backlash(paper):
    with pytest.raises(ParameterError, match='backlash'):
        paper.without_effect('backlash')


def test_model_yaml_round_trip_and_errors(paper, tmp_path):
    model = (paper.with_effect('pinion_runout', eccentricity_m=3e-5, phase_rad=0.5)
             .with_effect('profile_error', amplitudes_m=[1e-6, 2e-6], phases_rad=[0.1, 0.2])
             .with_overrides({'gear_pair.damping_ratio': np.float64(0.25)}))
    path = tmp_path / 'fitted.yaml'
    model.to_yaml(str(path))
    again = GearPairModel.from_yaml(str(path))
    assert again == model
    assert again.params.damping_ratio == 0.25
    assert again.effect('profile_error').params['amplitudes_m'] == [1e-6, 2e-6]
    bad = tmp_path / 'bad.yaml'
    bad.write_text('effects: {backlash: {}, warp_drive: {}}\n')
    with pytest.raises(ParameterError, match='warp_drive'):
        GearPairModel.from_yaml(str(bad))
    bad.write_text('overrides: {gear_pair.damping_rato: 0.3}\n')
    with pytest.raises(ParameterError, match='damping_rato'):
        GearPairModel.from_yaml(str(bad))
    bad.write_text('gear_pair: nowhere.yaml\n')
    with pytest.raises(ParameterError, match='gear_pair'):
        GearPairModel.from_yaml(str(bad))


@pytest.mark.parametrize('path', ['config/models/paper.yaml',
                                  'config/models/paper_without_offline_meshing.yaml',
                                  'config/models/bench_all_effects.yaml'])
def test_shipped_model_files_load_and_run(path):
    model = GearPairModel.from_yaml(path)
    res = simulate(model, 0.02, RPM, 5.0)
    assert np.all(np.isfinite(res.data))
    if path.endswith('paper.yaml'):
        assert set(model.effect_names) == set(effects.PAPER_EFFECTS)


def test_models_are_immutable(paper):
    runout = paper.with_effect('pinion_runout')
    assert 'pinion_runout' not in paper.effect_names
    assert 'pinion_runout' in runout.effect_names
    with pytest.raises(AttributeError):
        runout.effect('pinion_runout').eccentricity_m = 1.0
    spec = runout.build_spec(5.0, RPM)
    assert spec is runout.build_spec(5.0, RPM)            # cached
    with pytest.raises(ValueError):
        spec.pair_stiffness_n_m[0] = 0.0


# ---- signatures ------------------------------------------------------------------

def test_pinion_runout_puts_energy_at_the_pinion_order_and_mesh_sidebands(paper, base_run):
    ecc = 2e-5
    res = simulate(paper.with_effect('pinion_runout', eccentricity_m=ecc, phase_rad=0.3),
                   6 * WHEEL_REV_S, RPM, 5.0)
    # geometric error: the DTE carries e sin(theta1 + phase) at the pinion order, load independent
    assert amplitude(res['dte[m]'], F1) == pytest.approx(ecc, rel=0.05)
    assert amplitude(base_run['dte[m]'], F1) < 0.02 * ecc
    # acceleration sidebands fm +- f1 appear
    for f in (FM - F1, FM + F1):
        assert amplitude(res['dte_accel[m/s^2]'], f) > 10 * amplitude(base_run['dte_accel[m/s^2]'], f)
    # the back flank sees the mirrored projection: backlash modulated by 2 e sin(alpha_w)
    spec = res.spec
    th = np.linspace(0, 2 * math.pi, 1000)
    free_play = spec.transmission_error_m(th, 0 * th, 'drive') - spec.transmission_error_m(th, 0 * th, 'back')
    assert np.ptp(free_play) / 2 == pytest.approx(2 * ecc * math.sin(math.radians(20)), rel=1e-3)


def test_wheel_runout_puts_energy_at_the_wheel_order(paper, base_run):
    ecc = 3e-5
    res = simulate(paper.with_effect('wheel_runout', eccentricity_m=ecc), 6 * WHEEL_REV_S, RPM, 5.0)
    assert amplitude(res['dte[m]'], F2) == pytest.approx(ecc, rel=0.05)
    assert amplitude(res['dte[m]'], F1) < 0.05 * ecc
    for f in (FM - F2, FM + F2):
        assert amplitude(res['dte_accel[m/s^2]'], f) > 10 * amplitude(base_run['dte_accel[m/s^2]'], f)


def test_tooth_defect_is_a_once_per_wheel_revolution_event(paper, base_run):
    tooth = 5
    res = simulate(paper.with_effect('tooth_defect', wheel_tooth=tooth, stiffness_loss=0.4),
                   6 * WHEEL_REV_S, RPM, 5.0)
    extra = res.mesh_deflection_m() - base_run.mesh_deflection_m()
    # wheel-order comb
    for k in (1, 2, 3):
        assert amplitude(res['dte[m]'], k * F2) > 20 * amplitude(base_run['dte[m]'], k * F2)
    # the extra deflection happens while pairs using wheel tooth 5 mesh: once per wheel revolution
    spec = res.spec
    pitch = 2 * math.pi / 21
    th1 = res['pinion_angle[rad]']
    phi = th1 - spec.start_offset_rad
    j_new = np.floor(phi / pitch)
    uses_tooth = np.zeros(len(th1), bool)
    for back in (0, 1):
        j = j_new - back
        inside = (phi - j * pitch) < spec.engagement_rad
        uses_tooth |= inside & (np.mod(j, 37) == tooth)
    big = np.abs(extra) > 0.25 * np.abs(extra).max()
    assert np.mean(uses_tooth[big]) > 0.95
    events = np.flatnonzero(np.diff(uses_tooth.astype(int)) == 1)
    assert np.allclose(np.diff(events) / FS, WHEEL_REV_S, rtol=0.01)
    # load scaling: twice the load, about twice the event
    res10 = simulate(paper.with_effect('tooth_defect', wheel_tooth=tooth, stiffness_loss=0.4),
                     3 * WHEEL_REV_S, RPM, 10.0)
    base10 = simulate(paper, 3 * WHEEL_REV_S, RPM, 10.0)
    ratio = np.ptp(res10.mesh_deflection_m() - base10.mesh_deflection_m()) / np.ptp(extra)
    assert 1.6 < ratio < 2.4


def test_sliding_friction_reverses_at_the_pitch_point_and_costs_power(paper, base_run):
    mu = 0.2
    res = simulate(paper.with_effect('sliding_friction', friction_coefficient=mu),
                   6 * WHEEL_REV_S, RPM, 5.0)
    # power loss: the speed loop needs more input torque; the output torque is the brake's
    t_in = res['input_torque[N*m]'].mean()
    assert t_in > 5.0 * 1.01
    efficiency = res['output_torque[N*m]'].mean() * F2 / (t_in * F1)
    assert 0.85 < efficiency < 0.995
    # mesh harmonics change, no shaft orders appear
    for k in (1, 2):
        a, b = amplitude(res['dte[m]'], k * FM), amplitude(base_run['dte[m]'], k * FM)
        assert abs(a - b) > 0.05 * b
    assert amplitude(res['dte[m]'], F1) < 1e-8
    # reversal at the pitch point: the pinion-side friction torque changes sign there
    from gear_model.physics.reference import ReferenceRHS
    spec = res.spec
    rhs = ReferenceRHS(spec, 5.0, 5.0 * 37 / 21, None, 0.0)
    g = spec.geometry
    pitch_phi = (g.rb1 * math.tan(g.working_pressure_angle_rad) - g.start_of_contact_m) / g.rb1 \
        - spec.start_offset_rad
    w1 = RPM * math.pi / 30
    signs = []
    for dphi in (-0.01, 0.01):          # pair 0 alone just before/after the pitch point? use both pairs
        th1 = spec.start_offset_rad + pitch_phi + dphi
        th2 = (g.rb1 * th1 - spec.half_backlash_m - 2e-5) / g.rb2
        y = np.array([th1, th2, w1, w1 * 21 / 37, th1, w1])
        dy, diag = rhs.evaluate(0.0, y)
        dy0, _ = ReferenceRHS(paper.build_spec(5.0, RPM), 5.0, 5.0 * 37 / 21, None, 0.0).evaluate(0.0, y)
        signs.append(np.sign((dy[2] - dy0[2]) * spec.pinion_inertia_kg_m2))
    assert signs[0] == -signs[1]


def test_profile_error_adds_the_named_mesh_harmonics(paper, base_run):
    res = simulate(paper.with_effect('profile_error', amplitudes_m=[0.0, 2e-6, 0.0],
                                     phases_rad=[0.0, 0.5, 0.0]), 6 * WHEEL_REV_S, RPM, 5.0)
    assert res.spec.transmission_error[-1].multiplier == 2 * 21
    diff = res['dte[m]'] - base_run['dte[m]']
    a2 = amplitude(diff, 2 * FM)
    assert 0.5e-6 < a2 < 4e-6          # the named harmonic (geometric error + mesh response)
    for other in (1, 3, 4):
        assert amplitude(diff, other * FM) < 0.3 * a2
    assert amplitude(diff, F1) < 0.01 * a2


def test_static_transmission_error_is_at_the_mesh_order(paper, base_run):
    res = simulate(paper.with_effect('static_transmission_error', amplitude_m=2e-6),
                   6 * WHEEL_REV_S, RPM, 5.0)
    diff = res['dte[m]'] - base_run['dte[m]']
    a1 = amplitude(diff, FM)
    assert 0.5e-6 < a1 < 4e-6
    assert amplitude(diff, 2 * FM) < 0.3 * a1


def test_input_shaft_compliance_adds_a_resonance(paper):
    eff = effects.get('input_shaft_compliance')(shaft_stiffness_n_m_per_rad=2000.0,
                                                 motor_inertia_kg_m2=3e-3, damping_ratio=0.02)
    model = paper.with_effect('input_shaft_compliance', **eff.params)
    from gear_model.physics.dynamics import PlantStepper
    st = PlantStepper(model, FS, 5.0, RPM)
    st.advance(500, 5.0, 5.0 * 37 / 21)
    ring = st.advance(10_000, 6.0, 5.0 * 37 / 21)      # drive torque step, no speed loop
    t_in = ring[:, 10] - ring[:, 10].mean()
    spectrum = np.abs(np.fft.rfft(t_in * np.hanning(len(t_in))))
    freqs = np.fft.rfftfreq(len(t_in), 1 / FS)
    band = (freqs > 50) & (freqs < 2000)
    peak = freqs[band][np.argmax(spectrum[band])]
    f_s = eff.natural_frequency_hz(model.build_spec(5.0, RPM))
    assert peak == pytest.approx(f_s, rel=0.05)
    rigid = PlantStepper(paper, FS, 5.0, RPM)
    rigid.advance(500, 5.0, 5.0 * 37 / 21)
    flat = rigid.advance(10_000, 6.0, 5.0 * 37 / 21)[:, 10]
    assert np.ptp(flat) == 0.0                         # rigid shaft: input torque = drive torque


@pytest.mark.parametrize('drive_loop', ['motor', 'pinion'])
def test_the_speed_loop_s_share_of_the_shaft_mode_damping_matches_the_eigenvalues(paper, drive_loop):
    """The damping a speed loop adds to the input-shaft mode (what the fitted damping_ratio holds
    besides the shaft's own) against the eigenvalues of motor + pinion side on the shaft with the
    loop's gain on the motor, fed back from the motor's or the pinion's speed; and the form sd
    covers both places at the assumed highest bandwidth."""
    from gear_model.effects.input_shaft_compliance import SPEED_LOOP_BANDWIDTH_MAX_HZ
    eff = effects.get('input_shaft_compliance')(shaft_stiffness_n_m_per_rad=3000.0,
                                                 motor_inertia_kg_m2=3e-3, damping_ratio=0.05)
    model = paper.with_effect('input_shaft_compliance', **eff.params)
    spec = model.build_spec(5.0, RPM)
    i_m, i_p, k_s = 3e-3, eff.pinion_side_inertia_kg_m2(spec), 3000.0
    c_s = spec.shaft_damping_n_m_s_per_rad

    def mode_damping(gain):
        m = np.diag([i_m, i_p])
        k = k_s * np.array([[1.0, -1.0], [-1.0, 1.0]])
        c = c_s * np.array([[1.0, -1.0], [-1.0, 1.0]])
        c[0, 0 if drive_loop == 'motor' else 1] += gain
        a = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
        lam = max(np.linalg.eigvals(a), key=lambda v: v.imag)
        return -lam.real / abs(lam)

    assert mode_damping(0.0) == pytest.approx(0.05, rel=1e-3)
    for hz in (10.0, 40.0):
        gain = 2.0 * (2.0 * math.pi * hz) * (i_m + i_p)
        added = eff.loop_damping_ratio(spec, hz, drive_loop)
        assert added == pytest.approx(mode_damping(gain) - 0.05, rel=0.05)
        assert (added > 0.0) == (drive_loop == 'motor')
    sd = eff.form_uncertainty(spec)['damping_ratio']
    assert 2.0 * sd == pytest.approx(eff.loop_damping_ratio(spec, SPEED_LOOP_BANDWIDTH_MAX_HZ, 'motor')
                                     - eff.loop_damping_ratio(spec, SPEED_LOOP_BANDWIDTH_MAX_HZ, 'pinion'))


def test_backlash_and_thermal_backlash_shift_the_mean_dte(paper):
    spec = paper.build_spec(10.0, RPM)
    with_bl = simulate(paper, 0.1, RPM, 10.0)
    without = simulate(paper.without_effect('thermal_backlash').without_effect('backlash'),
                       0.1, RPM, 10.0)
    shift = with_bl['dte[m]'].mean() - without['dte[m]'].mean()
    assert shift == pytest.approx(spec.half_backlash_m, rel=0.02)
    assert spec.half_backlash_m == pytest.approx(
        0.5 * (spec.params.design_backlash_m + spec.thermal_backlash_m))
    assert spec.thermal_backlash_m < 0.0                # warm gears close the backlash


def test_temperature_softening_and_offline_meshing_act_on_the_stiffness(paper):
    hot = paper.build_spec(20.0, 800)
    cold = paper.without_effect('temperature_softening').build_spec(20.0, 800)
    assert hot.mean_stiffness_n_m < cold.mean_stiffness_n_m
    sharp = paper.without_effect('offline_meshing').build_spec(20.0, 800)
    assert hot.mesh.contact_ratio_real > sharp.mesh.contact_ratio_real
    assert sharp.mesh.contact_ratio_real == pytest.approx(hot.mesh.contact_ratio_theoretical)

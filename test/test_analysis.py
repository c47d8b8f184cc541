"""gear_model.analysis.signals: DTE from encoders, spectra, TSA, order split, floor, streaming."""
import numpy as np
import pytest

from gear_model.analysis import signals as an
from gear_model.analysis.streaming import StreamingAnalyzer
from gear_model.physics.parameters import ParameterError

Z1, Z2 = 21, 37
RB1, RB2 = 0.0315 * np.cos(np.radians(20)), 0.0555 * np.cos(np.radians(20))
FS = 50_000
COUNT = 2 * np.pi / an.ENCODER_COUNTS_PER_REV


def quantize(angle_rad):
    """Encoder reading: whole counts (floor) times the count angle."""
    return np.floor(angle_rad / COUNT) * COUNT


def bench_angles(dte_of_theta1, duration_s=4.0, rpm=600.0, seed=1):
    """True shaft angles with a DTE pattern (function of theta1, theta2) and a slow speed ripple."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * FS)) / FS
    w = rpm * 2 * np.pi / 60
    th1 = w * t + 0.002 * np.sin(2 * np.pi * 0.7 * t) + rng.uniform(0, 0.01)
    th2_rigid = th1 * RB1 / RB2
    dte = dte_of_theta1(th1, th2_rigid)
    th2 = (RB1 * th1 - dte) / RB2
    return t, th1, th2, dte


def test_dte_sign_positive_when_pinion_leads():
    th1 = np.array([0.0, 1.0])
    th2 = th1 * RB1 / RB2 - np.array([0.0, 1e-3])
    np.testing.assert_allclose(an.dte_from_angles(th1, th2, RB1, RB2), [0.0, RB2 * 1e-3])


def test_encoder_count_on_line_of_action():
    assert an.encoder_count_loa_m(RB1) == pytest.approx(1.29e-5, rel=0.01)
    assert an.encoder_count_loa_m(RB2) == pytest.approx(2.28e-5, rel=0.01)


def test_amplitude_spectrum_reads_the_sinusoid_amplitude():
    t = np.arange(FS) / FS
    f, a = an.amplitude_spectrum(3.0 * np.sin(2 * np.pi * 210 * t) + 0.5, FS)
    assert f[np.argmax(a[1:]) + 1] == 210
    assert a[f == 210][0] == pytest.approx(3.0, rel=1e-6)
    assert a[0] == pytest.approx(0.5, rel=1e-3)
    np.testing.assert_allclose(an.order_axis([210.0], 10.0), [21.0])


def test_mesh_frequency_estimate_between_bins():
    t = np.arange(FS // 2) / FS          # 2 Hz bins
    f, a = an.amplitude_spectrum(np.sin(2 * np.pi * 210.6 * t), FS)
    assert an.mesh_frequency_estimate(f, a, 200.0) == pytest.approx(210.6, abs=0.2)
    k, amp = an.dominant_mesh_harmonic(f, a + (np.abs(f - 421.2) < 3) * 2.0, 210.6, 4)
    assert k == 2


def test_order_spectrum_amplitude_and_phase():
    phi = np.arange(1344) * 2 * np.pi / 1344
    orders, c = an.order_spectrum(0.2 + 1.5 * np.cos(3 * phi + 0.4))
    assert c[0].real == pytest.approx(0.2)
    assert abs(c[3]) == pytest.approx(1.5)
    assert np.angle(c[3]) == pytest.approx(0.4)


def test_tsa_recovers_mesh_and_runout_through_quantized_encoders():
    a_mesh, a_run = 4e-6, 6e-6

    def pattern(th1, th2):
        return 3e-5 + a_mesh * np.cos(Z1 * th1) + a_run * np.cos(th1 + 0.3)

    t, th1, th2, _ = bench_angles(pattern)
    dte_meas = an.dte_from_encoders(quantize(th1), quantize(th2), RB1, RB2)
    st = an.shaft_tsa(t, quantize(th1), quantize(th2), dte_meas, FS, Z1, Z2)
    c1 = st.pinion_orders
    floor = an.measurement_floor(RB1, RB2, FS, st.cutoff_hz, st.pinion.n_revolutions,
                                 st.wheel.n_revolutions)
    # raw sample error is the size of the signal; the TSA brings it well below
    assert floor.sample_rms_m > a_mesh
    assert abs(c1[Z1]) == pytest.approx(a_mesh, abs=3 * floor.pinion_tsa_rms_m)
    assert abs(c1[1]) == pytest.approx(a_run, abs=3 * floor.pinion_tsa_rms_m)
    assert np.angle(c1[1]) == pytest.approx(0.3, abs=0.1)
    assert st.band_mean == pytest.approx(3e-5, abs=1e-6)   # half-count bias removed
    # the white-noise band floor is an upper estimate of what is left after removing the
    # synchronous part; the wheel TSA alone leaves the pinion runout in its asynchronous part
    assert 0.1 < st.asynchronous_rms / floor.band_rms_m < 1.0
    assert st.wheel.asynchronous_rms > 5 * st.asynchronous_rms
    assert st.synchronous_max == pytest.approx(3e-5 + a_mesh + a_run, abs=1e-6)
    # a component the signal does not have reads at the floor
    assert abs(c1[5]) < 4 * floor.pinion_tsa_rms_m


def test_order_split_names_pinion_order_one_family():
    phi1 = np.arange(Z1 * 64) * 2 * np.pi / (Z1 * 64)
    phi2 = np.arange(Z2 * 64) * 2 * np.pi / (Z2 * 64)
    pin = 1.0 * np.cos(phi1) + 0.5 * np.cos((Z1 + 1) * phi1) + 0.6 * np.cos(Z1 * phi1)
    whl = 0.6 * np.cos(Z2 * phi2) + 0.2 * np.cos(2 * phi2)
    split = an.split_energy_by_order(pin, whl, Z1, Z2)
    total = 0.5 * (1 + 0.25 + 0.36 + 0.04)
    assert split.energy_total == pytest.approx(total)
    assert split.families[0] == ('pinion order 1', pytest.approx(1.25 * 0.5 / total))
    assert split.fractions['mesh'] == pytest.approx(0.18 / total)
    assert split.fractions['wheel_order'] == pytest.approx(0.02 / total)
    words = an.describe_order_split(split)
    assert words.startswith("the residual's energy is 76 % at pinion order 1 and its sidebands around fm")
    assert split.sideband_share['pinion order 1'] == pytest.approx(0.25 / 1.25)
    only_order = an.split_energy_by_order(np.cos(phi1), 0 * whl, Z1, Z2)
    assert an.describe_order_split(only_order).startswith("the residual's energy is 100 % at pinion order 1,")
    only_sidebands = an.split_energy_by_order(np.cos((2 * Z1 - 2) * phi1), 0 * whl, Z1, Z2)
    assert 'at the sidebands fm +- 2 fp' in an.describe_order_split(only_sidebands)
    comps = {c.label: c for c in an.order_components(an.order_spectrum(pin)[1], an.order_spectrum(whl)[1], Z1, Z2)}
    assert abs(comps['fm+1 fp'].complex_amplitude) == pytest.approx(0.5)
    assert abs(comps['1fp'].complex_amplitude) == pytest.approx(1.0)
    assert abs(comps['2fw'].complex_amplitude) == pytest.approx(0.2)


def test_split_by_tooth_finds_the_odd_tooth():
    n = 64
    phi = np.arange(Z2 * n) * 2 * np.pi / (Z2 * n)
    x = np.cos(Z2 * phi)
    x[7 * n:8 * n] += 0.5 * np.hanning(n)
    rms = an.split_by_tooth(x, Z2)
    assert np.argmax(rms) == 7
    assert rms[7] > 5 * np.delete(rms, 7).max()
    sectors = an.split_by_sector(np.where(phi > np.pi, 1.0, 0.0) * np.sin(8 * phi), 8)
    assert np.all(sectors[:4] < 0.3) and np.all(sectors[4:] > 0.5)


@pytest.mark.parametrize('call, field', [
    (lambda: an.dte_from_angles([0.0, np.nan], [0.0, 0.0], RB1, RB2), 'pinion_angle_rad'),
    (lambda: an.dte_from_angles([0.0], [0.0], -1.0, RB2), 'rb1_m'),
    (lambda: an.resample_to_angle([0.0, 1.0, 0.5], [0, 0, 0], 100), 'angle_rad'),
    (lambda: an.time_synchronous_average(np.linspace(0, 3, 50), np.zeros(50), 64), 'angle_rad'),
    (lambda: an.lowpass_zero_phase(np.zeros(100), 1000, 600), 'cutoff_hz'),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(ParameterError) as err:
        call()
    assert err.value.field == field


def test_streaming_analyzer_on_known_blocks():
    dte_true = lambda th1, th2: 3e-5 + 4e-6 * np.cos(Z1 * th1)   # noqa: E731
    t, th1, th2, dte = bench_angles(dte_true, duration_s=1.5)
    accel = 2.0 * np.sin(Z1 * th1)
    sa = StreamingAnalyzer(RB1, RB2, Z1, Z2, FS, window_s=1.0)
    q1, q2 = quantize(th1), quantize(th2)
    for i in range(0, t.size, 500):
        t0 = 10**9 + i * 20_000
        sa.push_encoders(t0, q1[i:i + 500], q2[i:i + 500])
        sa.push_accel(t0, accel[i:i + 500])
        sa.push_prediction(t0, dte[i:i + 500] + 1e-6, th1[i:i + 500], th2[i:i + 500])
    m = sa.metrics()
    assert sa.newest_sample_ns == 10**9 + (t.size - 1) * 20_000
    assert m['window_s'] == pytest.approx(1.0)
    assert m['dte_mean_m'] == pytest.approx(3e-5, abs=1e-6)
    assert m['dte_rms_m'] == pytest.approx(4e-6 / np.sqrt(2), rel=0.25)
    assert m['mesh_frequency_hz'] == pytest.approx(210.0, abs=1.0)
    assert m['dominant_mesh_harmonic'] == 1
    assert m['accel_rms_m_s2'] == pytest.approx(np.sqrt(2), rel=0.02)
    assert m['residual_mean_m'] == pytest.approx(-1e-6, abs=2e-7)
    assert m['residual_rms_m'] < 3e-7
    spectra = sa.spectra(max_frequency_hz=1000.0)
    f, a = spectra['accel']
    assert f[np.argmax(a)] == pytest.approx(210.0, abs=1.0)
    # a dropped block restarts the window: no metric spans the gap
    sa.push_encoders(10**9 + (t.size + 500) * 20_000, q1[:500], q2[:500])
    assert sa.metrics()['window_s'] == pytest.approx(0.01)


def test_streaming_speed_change_from_rest_and_in_a_run_up():
    """A window whose first half stood still gives no speed change (it used to divide by zero and stop
    the analyzer at a start from rest); a run-up 300 -> 600 rpm over the window is measured as such."""
    t = np.arange(FS) / FS
    w = 2 * np.pi * 10.0
    for th1, expected in ((np.where(t < 0.5, 0.0, w * (t - 0.5)), None),
                          (2 * np.pi * (5.0 * t + 2.5 * t ** 2), 100.0 * (8.75 / 6.25 - 1.0))):
        sa = StreamingAnalyzer(RB1, RB2, Z1, Z2, FS, window_s=1.0)
        q1, q2 = quantize(th1), quantize(th1 * RB1 / RB2)
        for i in range(0, t.size, 500):
            sa.push_encoders(i * 20_000, q1[i:i + 500], q2[i:i + 500])
        change = sa.metrics()['speed_change_pct']
        if expected is None:
            assert np.isnan(change)
        else:
            assert change == pytest.approx(expected, abs=1.0)


def test_streaming_residual_names_what_the_prediction_lacks():
    def measured(th1, th2):
        return 3e-5 + 4e-6 * np.cos(Z1 * th1) + 3e-6 * np.cos(th1 + 1.0)

    t, th1, th2, dte = bench_angles(measured, duration_s=2.0)
    # the predictor runs on its own angles: started 3.7 teeth later, no runout in its DTE
    p1 = th1 - 3.7 * 2 * np.pi / Z1
    p_dte = 3e-5 + 4e-6 * np.cos(Z1 * p1)
    p2 = (RB1 * p1 - p_dte) / RB2
    sa = StreamingAnalyzer(RB1, RB2, Z1, Z2, FS, window_s=2.0)
    q1, q2 = quantize(th1), quantize(th2)
    for i in range(0, t.size, 500):
        sa.push_encoders(i * 20_000, q1[i:i + 500], q2[i:i + 500])
        sa.push_prediction(i * 20_000, p_dte[i:i + 500], p1[i:i + 500], p2[i:i + 500])
    m = sa.metrics()
    assert m['residual_rms_m'] == pytest.approx(3e-6 / np.sqrt(2), rel=0.1)
    assert "% at pinion order 1," in m["residual_summary"]

"""Dynamics kernel (Eq. 25): channels, equilibrium start, RK4 vs solve_ivp, convergence, stepper."""
import math

import numpy as np
import pytest

from gear_model.physics.dynamics import CHANNELS, PlantStepper, simulate, substeps_for
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError
from gear_model.physics.reference import reference_simulate

PAPER = 'config/models/paper.yaml'


@pytest.fixture(scope='module')
def paper():
    return GearPairModel.from_yaml(PAPER)


def test_channels_are_the_design_contract():
    assert CHANNELS == ('pinion_angle[rad]', 'wheel_angle[rad]', 'pinion_speed[rad/s]',
                        'wheel_speed[rad/s]', 'motor_angle[rad]', 'dte[m]', 'dte_accel[m/s^2]',
                        'mesh_force[N]', 'mesh_stiffness[N/m]', 'contact_state[-]',
                        'input_torque[N*m]', 'output_torque[N*m]', 'deflection_accel[m/s^2]',
                        'dte_accel_point[m/s^2]')


def test_deflection_acceleration_leaves_out_the_transmission_errors_own_motion(paper):
    """deflection_accel = dte_accel without d^2e/dt^2: equal with no TE; with a profile error of a_1 at
    the mesh order (210 Hz, far below the mesh mode) dte_accel carries ~(2 pi fm)^2 a_1 at fm and the
    deflection only the small dynamic part (fm / f_mesh_mode)^2 of it."""
    res = simulate(paper, 0.2, 600, 5.0)
    assert np.array_equal(res['deflection_accel[m/s^2]'], res['dte_accel[m/s^2]'])
    amplitude = 3e-6
    with_error = simulate(paper.with_effect('profile_error', amplitudes_m=(amplitude,), phases_rad=(0.0,)),
                          0.2, 600, 5.0)
    fm = 600 / 60 * 21
    t = with_error.time_s
    def at_mesh(x):
        return 2 * np.mean((x - x.mean()) * np.exp(-2j * np.pi * fm * t))
    extra_dte = abs(at_mesh(with_error['dte_accel[m/s^2]']) - at_mesh(res['dte_accel[m/s^2]']))
    extra_deflection = abs(at_mesh(with_error['deflection_accel[m/s^2]']) - at_mesh(res['deflection_accel[m/s^2]']))
    kinematic = (2 * np.pi * fm) ** 2 * amplitude
    assert extra_dte == pytest.approx(kinematic, rel=0.15)
    assert extra_deflection < 0.15 * kinematic


def test_starts_in_static_equilibrium_of_steady_rolling(paper):
    res = simulate(paper, 0.2, 600, 5.0)
    rb1 = res.spec.geometry.rb1
    force = res['mesh_force[N]']
    # mean mesh force = T/rb1 (Eq. 27 F_m) in the first mesh periods already: no start transient
    first = force[: int(5 * 50_000 / 210)]
    assert abs(first.mean() / (5.0 / rb1) - 1.0) < 0.02
    assert abs(force.mean() / (5.0 / rb1) - 1.0) < 0.005
    assert np.all(res['contact_state[-]'] == 1.0)       # loaded: always drive-flank contact
    w1 = res['pinion_speed[rad/s]']
    assert abs(w1.mean() - 600 * math.pi / 30) < 1e-3 * 600 * math.pi / 30
    # the wheel carries the brake load input_torque * z2/z1
    assert np.allclose(res['output_torque[N*m]'], 5.0 * 37 / 21)


def test_mesh_stiffness_channel_is_the_spec_stiffness(paper):
    res = simulate(paper, 0.02, 600, 5.0)
    k = res.spec.mesh_stiffness(res['pinion_angle[rad]'])
    assert np.allclose(res['mesh_stiffness[N/m]'], k, rtol=1e-6)


def test_rk4_agrees_with_solve_ivp_within_half_percent_rms(paper):
    rk4 = simulate(paper, 0.04, 600, 5.0)
    ref = reference_simulate(paper, 0.04, 600, 5.0, rtol=1e-9)
    dte_ref = ref['dte[m]']
    err = np.sqrt(np.mean((rk4['dte[m]'] - dte_ref) ** 2))
    # relative to the fluctuating part of the DTE (stricter than relative to the DTE itself)
    assert err / np.sqrt(np.mean((dte_ref - dte_ref.mean()) ** 2)) < 0.005
    acc_ref = ref['dte_accel[m/s^2]']
    acc_err = np.sqrt(np.mean((rk4['dte_accel[m/s^2]'] - acc_ref) ** 2))
    assert acc_err / np.sqrt(np.mean(acc_ref ** 2)) < 0.02


def test_rk4_agrees_with_solve_ivp_with_every_effect(paper):
    model = (paper.with_effect('sliding_friction', friction_coefficient=0.2)
             .with_effect('pinion_runout', eccentricity_m=2e-5, phase_rad=0.4)
             .with_effect('wheel_runout', eccentricity_m=1e-5, phase_rad=-1.0)
             .with_effect('tooth_defect', wheel_tooth=0, stiffness_loss=0.3)
             .with_effect('profile_error', amplitudes_m=[1e-6, 5e-7], phases_rad=[0.0, 1.0])
             .with_effect('input_shaft_compliance'))
    rk4 = simulate(model, 0.03, 600, 5.0)
    ref = reference_simulate(model, 0.03, 600, 5.0, rtol=1e-9)
    for channel in ('dte[m]', 'input_torque[N*m]', 'motor_angle[rad]'):
        x, r = rk4[channel], ref[channel]
        err = np.sqrt(np.mean((x - r) ** 2)) / np.sqrt(np.mean((r - r.mean()) ** 2))
        assert err < 0.005, channel


def test_halving_the_rk4_step_changes_max_dte_below_0p1_percent(paper):
    coarse = simulate(paper, 0.3, 600, 10.0)
    fine = simulate(paper, 0.3, 600, 10.0, substeps=2 * coarse.substeps)
    a, b = coarse.mesh_deflection_m().max(), fine.mesh_deflection_m().max()
    assert abs(a / b - 1.0) < 1e-3
    assert abs(coarse['dte[m]'].max() / fine['dte[m]'].max() - 1.0) < 1e-3


def test_substeps_follow_the_mesh_natural_frequency(paper):
    spec = paper.build_spec(5.0, 600)
    omega = spec.mesh_natural_frequency_rad_s
    for rate in (50_000, 5_000, 1_000):
        n = substeps_for(spec, rate)
        assert omega / rate / n <= 0.3                     # omega h <= OMEGA_H_MAX
        assert n == 1 or omega / rate / (n - 1) > 0.3     # and the fewest such steps


@pytest.mark.parametrize('effect', [None, 'pinion_runout', 'profile_error'])
def test_stepper_in_500_sample_blocks_equals_one_batch(paper, effect):
    """Blocks of 500 samples give the batch's samples bit for bit, also with a transmission error,
    whose sines and cosines the kernel rotates on between calls (``PlantStepper._trig``)."""
    model = paper if effect is None else paper.with_effect(effect)
    one = PlantStepper(model, 50_000, 5.0, 600)
    blocks = PlantStepper(model, 50_000, 5.0, 600)
    load = 5.0 * 37 / 21
    full = one.advance(2000, 5.0, load)
    parts = np.vstack([blocks.advance(n, 5.0, load) for n in (500, 37, 463, 1000)])
    assert np.array_equal(full, parts)
    assert blocks.time_s == pytest.approx(2000 / 50_000)
    assert full.shape == (2000, len(CHANNELS))


def test_rotated_sines_and_cosines_match_math_within_rounding():
    """The kernel's rotation by a small angle (each Taylor tier, and sin and cos beyond them) is the
    rotation with math's sin and cos of the angle to within 3e-16, also at a large angle (where
    math.sin(x + d) itself is off by the rounding of x + d)."""
    from gear_model.physics.dynamics import ROTATION_MAX_RAD, SMALL_ROTATION_RAD, _rotated
    for x in (0.3, -2.0, 1234.5678):
        s0, c0 = math.sin(x), math.cos(x)
        for d in (0.0, 1e-9, -3e-5, SMALL_ROTATION_RAD, 2e-3, -0.05, ROTATION_MAX_RAD, 0.7):
            s, c = _rotated(s0, c0, x, d)
            if abs(d) > ROTATION_MAX_RAD:
                want = math.sin(x + d), math.cos(x + d)
            else:
                want = s0 * math.cos(d) + c0 * math.sin(d), c0 * math.cos(d) - s0 * math.sin(d)
            assert abs(s - want[0]) < 3e-16 and abs(c - want[1]) < 3e-16, (x, d)


def test_transmission_error_angles_rotated_on_stay_at_rounding():
    """Rotated on step by step for TE_EXACT_EVERY_STEPS steps of 600 rpm, the cached sines and cosines
    of a shaft-order group and of a mesh-order group are still math's of the cached angle within
    1e-15; the midpoint and end columns are those of the step's predicted angles (within the
    rounding of those angles)."""
    from gear_model.physics.dynamics import TE_EXACT_EVERY_STEPS, _te_angles
    te = np.zeros((2, 11))
    te[0, 1], te[0, 10] = 1.0, 1.0                   # shaft order 1 of the pinion
    te[1, 0], te[1, 1], te[1, 10] = 1.0, 37.0, 1.0   # order 37 of the wheel (its mesh order)
    trig = np.zeros((2, 9))
    th1, w1, w2, hh = 100.0, 62.83, 62.83 * 21 / 37, 1e-5
    _te_angles(th1, 0.4, w1, w2, hh, te, trig, True)
    for _ in range(TE_EXACT_EVERY_STEPS):
        th1 += 2 * hh * w1 * 1.0003
        _te_angles(th1, 0.4 + th1 * 21 / 37, w1, w2, hh, te, trig, False)
    for n, angle, speed in ((0, th1, w1), (1, 37.0 * (0.4 + th1 * 21 / 37), 37.0 * w2)):
        assert trig[n, 0] == angle
        for col, steps in ((0, 0.0), (3, 1.0), (6, 2.0)):
            exact = trig[n, 0] + steps * hh * speed
            tol = 1e-15 + 2 * np.spacing(exact)
            assert trig[n, col] == pytest.approx(exact, abs=tol)
            assert abs(trig[n, col + 1] - math.sin(exact)) < tol and abs(trig[n, col + 2] - math.cos(exact)) < tol


_CACHE_PROBE = """
import json
from gear_model.physics import dynamics
from gear_model.physics.model import GearPairModel
from gear_model.analysis.compare import default_model_path
model = GearPairModel.from_yaml(default_model_path())
window = model.with_effect('tooth_defect', wheel_tooth=3, stiffness_loss=0.3, loss_zone=1)
for m in (model, window, model.with_effect('sliding_friction'), window.with_effect('sliding_friction')):
    dynamics.PlantStepper(m).warm_up()
print(json.dumps({f.__name__: [len(f.stats.cache_hits), len(f.stats.cache_misses)]
                  for f in dynamics._ADVANCE.values()}))
"""


def test_a_new_process_loads_every_kernel_build_from_numbas_cache():
    """Each kernel build is compiled once and cached: a second process loads it (a cache hit, no
    miss), so a command or a node does not spend seconds compiling before its first sample."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    repo = Path(__file__).resolve().parents[1]
    runs = [subprocess.run([sys.executable, '-c', _CACHE_PROBE], cwd=repo, capture_output=True, text=True,
                           check=True) for _ in range(2)]
    stats = json.loads(runs[1].stdout)
    assert stats == {name: [1, 0] for name in ('_advance_whole_engagement', '_advance_tooth_window',
                                               '_advance_whole_engagement_friction',
                                               '_advance_tooth_window_friction')}, stats


def test_warm_up_leaves_the_state_alone(paper):
    warm, cold = PlantStepper(paper, 50_000, 5.0, 600), PlantStepper(paper, 50_000, 5.0, 600)
    before = warm.get_state()
    warm.warm_up()
    assert warm.get_state() == before
    assert np.array_equal(warm.advance(500, 5.0, 8.8, speed_reference_rad_s=62.8),
                          cold.advance(500, 5.0, 8.8, speed_reference_rad_s=62.8))


def test_state_get_set_reproduces_the_continuation(paper):
    st = PlantStepper(paper, 50_000, 5.0, 600)
    st.advance(300, 5.0, 8.0)
    saved = st.get_state()
    a = st.advance(400, 5.0, 8.0)
    st.set_state(saved)
    b = st.advance(400, 5.0, 8.0)
    assert np.array_equal(a, b)
    with pytest.raises(ParameterError, match='state.bogus'):
        st.set_state({'bogus': 1.0})


def test_set_operating_point_rebuilds_stiffness_and_keeps_state(paper):
    st = PlantStepper(paper, 50_000, 5.0, 600)
    st.advance(500, 5.0, 5.0 * 37 / 21)
    before = st.get_state()
    k_before = st.spec.mean_stiffness_n_m
    st.set_operating_point(20.0, 600)
    assert st.get_state() == before
    assert st.spec.mean_stiffness_n_m < k_before          # warmer POM, softer mesh (Eq. 1-2)
    block = st.advance(500, 20.0, 20.0 * 37 / 21)
    assert np.all(np.isfinite(block))


def test_torque_driven_pair_accelerates_by_newton(paper):
    """Without speed loop: net torque / reflected inertia gives the mean acceleration."""
    st = PlantStepper(paper, 50_000, 5.0, 600)
    spec = st.spec
    z = 37 / 21
    out = st.advance(5000, 6.0, 5.0 * z)     # 1 N m surplus on the pinion
    i_eq = spec.pinion_inertia_kg_m2 + spec.wheel_inertia_kg_m2 / z ** 2
    w1 = out[:, CHANNELS.index('pinion_speed[rad/s]')]
    t = np.arange(len(w1)) / 50_000
    slope = np.polyfit(t, w1, 1)[0]
    assert slope == pytest.approx(1.0 / i_eq, rel=0.02)


def test_speed_reference_replay_follows_the_measured_speed(paper):
    """The virtual speed loop makes theta1 follow a varying reference (replay mode)."""
    st = PlantStepper(paper, 50_000, 5.0, 600)
    n = 25_000
    t = np.arange(n) / 50_000
    w_ref = 600 * math.pi / 30 * (1.0 + 0.02 * np.sin(2 * math.pi * 2.0 * t))
    th0 = st.get_state()['pinion_angle_rad']
    out = st.advance(n, 5.0, 5.0 * 37 / 21, speed_reference_rad_s=w_ref)
    th_ref = th0 + np.concatenate([[0.0], np.cumsum(w_ref[:-1]) / 50_000])
    th1 = out[:, CHANNELS.index('pinion_angle[rad]')]
    assert np.max(np.abs(th1 - th_ref)[5000:]) < 2e-3          # rad, after the loop settles
    w1 = out[:, CHANNELS.index('pinion_speed[rad/s]')]
    assert np.sqrt(np.mean((w1 - w_ref)[5000:] ** 2)) < 0.01 * w_ref.mean()


def test_brake_never_drives_the_wheel(paper):
    st = PlantStepper(paper, 50_000, 5.0, 600)
    state = st.get_state()
    st.set_state({**state, 'pinion_speed_rad_s': 0.0, 'wheel_speed_rad_s': 0.0,
                  'motor_speed_rad_s': 0.0})
    out = st.advance(5000, 0.0, 50.0)          # large brake setpoint, no drive, preloaded mesh
    w2 = out[:, CHANNELS.index('wheel_speed[rad/s]')]
    brake = out[:, CHANNELS.index('output_torque[N*m]')]
    assert np.all(brake * w2 >= 0.0)          # the brake only absorbs power
    assert np.all(np.abs(brake) <= 50.0)
    assert np.mean(np.abs(w2[-2000:])) < 1e-3   # holds the wheel between rattle impacts


def test_backlash_dead_zone_separates_the_teeth_at_light_load(paper):
    """Large excitation at light load: contact is lost (state 0) and the force is zero then."""
    model = paper.with_effect('static_transmission_error', amplitude_m=1e-4)
    res = simulate(model, 0.1, 800, 0.2)
    state = res['contact_state[-]']
    assert np.any(state == 0.0)
    assert np.all(res['mesh_force[N]'][state == 0.0] == 0.0)
    assert np.all(res['mesh_force[N]'] >= -1e-12) or np.any(state == -1.0)


def test_deterministic(paper):
    a = simulate(paper, 0.05, 600, 5.0).data
    b = simulate(paper, 0.05, 600, 5.0).data
    assert np.array_equal(a, b)


@pytest.mark.parametrize('kwargs, field', [
    ({'duration_s': -1.0}, 'duration_s'),
    ({'input_torque_nm': float('nan')}, 'input_torque_nm'),
    ({'pinion_speed_rpm': 0.0}, 'pinion_speed_rpm'),
    ({'load_torque_nm': np.full(10, -1.0)}, 'load_torque_nm'),
    ({'drive_torque_nm': np.ones(3)}, 'drive_torque_nm'),
])
def test_bad_simulation_inputs_raise_parameter_error(paper, kwargs, field):
    args = dict(duration_s=0.0002, pinion_speed_rpm=600, input_torque_nm=5.0)
    args.update(kwargs)
    with pytest.raises(ParameterError, match=field):
        simulate(paper, **args)

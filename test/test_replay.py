"""gear_model.analysis.replay: the replayed pinion stays on the encoder angle whatever the torque balance."""
import pytest

from gear_bench.bags.reader import load_measurement
from gear_bench.bags.synthesis import synthesize_bag
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel
from gear_model.analysis.replay import ANGLE_LOCK_LIMIT_RAD, replay

MODEL = GearPairModel.from_yaml(default_model_path())


@pytest.fixture(scope='module')
def friction_bag(tmp_path_factory):
    """A plant losing ~4 % to sliding friction, which the replayed model does not have."""
    path = tmp_path_factory.mktemp('replay') / 'bag'
    synthesize_bag(path, MODEL.with_effect('sliding_friction', friction_coefficient=0.3), [(600, 10.0, 3.0)],
                   seed=4, start='rolling', initial_pinion_angle_rad=0.4)
    return load_measurement(path)


@pytest.mark.parametrize('meters', [
    {}, {'input_offset_n_m': 0.3}, {'input_offset_n_m': -0.3}, {'input_gain': 1.03}, {'input_gain': 0.97},
    {'output_offset_n_m': 0.3, 'output_gain': 0.97},
], ids=['friction only', 'offset +0.3', 'offset -0.3', 'gain +3%', 'gain -3%', 'output meter off'])
def test_replay_holds_the_encoder_angle_under_a_torque_imbalance(friction_bag, meters):
    """Friction loss plus a torque meter read wrong: up to ~10 % imbalance, locked within 1 % of a pitch."""
    chain = MeasurementChain.from_mapping({'torque_meters': meters})
    seg = friction_bag.segments[0]
    rep = replay(MODEL, friction_bag, seg, chain)
    assert rep.angle_error_rms_rad < ANGLE_LOCK_LIMIT_RAD
    assert rep.angle_locked
    # the model is frictionless: whatever the meters say, its steady loss stays ~0
    assert abs(rep.loss_torque_nm) < 0.01


def test_a_replay_without_the_lock_drifts(friction_bag):
    """Why the lock: the virtual speed loop without integral action sits off the angle by the imbalance."""
    from gear_model.analysis import signals as an
    from gear_model.physics.dynamics import PlantStepper
    import numpy as np
    m = friction_bag
    sl = m.segment_slice(m.segments[0])
    fs = m.sample_rate_hz
    theta = an.smooth_encoder_angle(m.pinion_angle_rad[sl], fs, 2.0, m.counts_per_rev)
    stepper = PlantStepper(MODEL, fs, input_torque_nm=10.0, pinion_speed_rpm=600.0,
                           initial_pinion_angle_rad=float(theta[0]))
    out = stepper.advance(theta.size, an.lowpass_zero_phase(m.input_torque_nm[sl], fs, 2.0),
                          an.lowpass_zero_phase(m.output_torque_nm[sl], fs, 2.0), np.gradient(theta) * fs)
    drift = np.sqrt(np.mean((out[:, 0] - theta)[theta.size // 2:] ** 2))
    assert drift > 10 * ANGLE_LOCK_LIMIT_RAD

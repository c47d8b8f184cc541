"""Tests of the user effect ``wheel_ovality`` (written by gear-bench new-effect; extend them)."""
import os

import numpy as np

from gear_model import effects
from gear_model.physics.model import GearPairModel
from gear_model.analysis.compare import default_model_path

HERE = os.path.dirname(os.path.abspath(__file__))


def _model():
    """The paper's model with this directory's effect registered."""
    effects.load_file(os.path.join(HERE, 'wheel_ovality.py'))
    return GearPairModel.from_yaml(default_model_path())


def _spec_arrays(spec):
    return (spec.pair_stiffness_n_m, spec.pinion_tooth_factor, spec.wheel_tooth_factor,
            spec.friction_coefficient, spec.half_backlash_m, spec.motor_inertia_kg_m2,
            [(t.angle, t.multiplier, t.amplitude_drive_m) for t in spec.transmission_error])


def test_defaults_change_nothing():
    base = _model()
    spec = base.with_effect('wheel_ovality').build_spec(5.0, 600.0)
    ref = base.build_spec(5.0, 600.0)
    for a, b in zip(_spec_arrays(spec), _spec_arrays(ref)):
        np.testing.assert_array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))


def test_a_nonzero_value_changes_the_plant():
    base = _model()
    ref = base.build_spec(5.0, 600.0)
    name, decl = next(iter(effects.get('wheel_ovality').parameters.items()))
    value = decl.search[0] if decl.search else decl.high
    spec = base.with_effect('wheel_ovality', **{name: value}).build_spec(5.0, 600.0)
    changed = [not np.array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))
               for a, b in zip(_spec_arrays(spec), _spec_arrays(ref))]
    assert any(changed)

"""Parameters: YAML loading, validation errors naming field/value/range, overrides."""
import math

import pytest

from gear_model.physics.parameters import (ParameterError, default_config_path, load_parameters,
                                           parameters_from_dict)


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def test_default_config_loads_paper_pair(params):
    assert default_config_path().endswith('config/gear_pair.yaml')
    assert (params.pinion.teeth, params.wheel.teeth) == (21, 37)
    assert params.module_m == 0.003 and params.face_width_m == 0.020
    assert params.pinion_material.youngs_modulus_pa(20.0) == 206e9
    assert params.wheel_material.youngs_modulus_pa(20.0) == pytest.approx(3.002e9)
    assert params.wheel_material.poisson_ratio == 0.385
    assert params.damping_ratio == 0.3
    assert math.isclose(params.pressure_angle_rad, math.radians(20.0))


def test_parameters_are_frozen_and_hashable(params):
    with pytest.raises(AttributeError):
        params.module_m = 0.004
    assert hash(params) == hash(load_parameters())


def test_with_overrides_returns_new_validated_object(params):
    q = params.with_overrides({'gear_pair.damping_ratio': 0.35,
                               'materials.pom.modulus_at_0c_pa': 3.0e9})
    assert q.damping_ratio == 0.35 and params.damping_ratio == 0.3
    assert q.wheel_material.modulus_at_0c_pa == 3.0e9
    assert q.source != params.source


@pytest.mark.parametrize('path, value, fragment', [
    ('gear_pair.module_m', -0.003, '(0, 0.05]'),
    ('gear_pair.module_m', 0.0, '(0, 0.05]'),
    ('gear_pair.pinion.teeth', 11, 'undercut'),
    ('gear_pair.pinion.teeth', 17, 'undercut'),
    ('gear_pair.wheel.teeth', 21.5, 'integer'),
    ('gear_pair.face_width_m', float('nan'), 'finite'),
    ('gear_pair.face_width_m', float('inf'), 'finite'),
    ('gear_pair.pressure_angle_deg', 50.0, '[10, 35]'),
    ('materials.pom.poisson_ratio', 0.5, '(0, 0.5)'),
    ('materials.steel.poisson_ratio', 0.0, '(0, 0.5)'),
    ('gear_pair.damping_ratio', 'high', 'number'),
    ('gear_pair.pinion.shaft_radius_m', 0.03, 'root radius'),
    ('gear_pair.dedendum_coefficient', 1.0, 'tip clearance'),
    ('gear_pair.wheel.material', 'nylon', 'materials'),
])
def test_bad_values_name_field_value_and_range(params, path, value, fragment):
    with pytest.raises(ParameterError) as err:
        params.with_overrides({path: value})
    assert err.value.field == path
    assert repr(value) in str(err.value) or str(value) in str(err.value)
    assert fragment in str(err.value)


def test_undercut_limit_accepts_18_teeth(params):
    assert params.with_overrides({'gear_pair.pinion.teeth': 18}).pinion.teeth == 18


def test_unknown_key_suggests_close_match(params):
    tree = params.to_dict()
    tree['gear_pair']['dampng_ratio'] = 0.3
    with pytest.raises(ParameterError, match="did you mean 'damping_ratio'") as err:
        parameters_from_dict(tree)
    assert err.value.field == 'gear_pair.dampng_ratio'
    with pytest.raises(ParameterError, match='unknown parameter path'):
        params.with_overrides({'gear_pair.moduel_m': 0.003})


def test_missing_key_is_named(params):
    tree = params.to_dict()
    del tree['temperature']['ambient_c']
    with pytest.raises(ParameterError, match='missing key') as err:
        parameters_from_dict(tree)
    assert err.value.field == 'temperature.ambient_c'


def test_material_needs_exactly_one_modulus_form(params):
    tree = params.to_dict()
    tree['materials']['pom']['youngs_modulus_pa'] = 3e9
    with pytest.raises(ParameterError, match='either youngs_modulus_pa'):
        parameters_from_dict(tree)


def test_yaml_exponent_without_sign_reads_as_float(tmp_path, params):
    text = open(default_config_path()).read().replace('206.0e9', '207e9')
    path = tmp_path / 'pair.yaml'
    path.write_text(text)
    assert load_parameters(path).pinion_material.youngs_modulus_pa(20.0) == 207e9


def test_parameter_error_is_value_error():
    err = ParameterError('gear_pair.module_m', -1, 'must be > 0')
    assert isinstance(err, ValueError)
    assert str(err) == "gear_pair.module_m = -1 is invalid: must be > 0"


def test_default_config_path_falls_back_to_ament_share(monkeypatch):
    import os
    import sys

    import gear_model.physics.parameters as parameters
    share = os.path.join(sys.prefix, 'share', 'gear_bench', 'config', 'gear_pair.yaml')
    monkeypatch.setattr(parameters.os.path, 'isfile', lambda path: path == share)
    assert parameters.default_config_path() == share
    monkeypatch.setattr(parameters.os.path, 'isfile', lambda path: False)
    with pytest.raises(FileNotFoundError, match='gear_pair.yaml'):
        parameters.default_config_path()


def test_overrides_are_fast_enough_for_calibration(params):
    import time
    start = time.perf_counter()
    for i in range(50):
        params.with_overrides({'gear_pair.damping_ratio': 0.2 + i * 1e-3})
    assert (time.perf_counter() - start) / 50 < 5e-3

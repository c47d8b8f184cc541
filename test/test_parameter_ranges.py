"""Node parameter ranges (ParamSpec) agree with the physics classes' own checks.

Each bench node declares its ROS parameters from the ``RANGES`` of the gear_model
class it builds (gear_bench.node_support.common.physics_param), which the class
checks its fields against: the range is stated once. This pins the result: every
bound a node accepts, the physics accepts, and a value just beyond it is refused
by both, with a ParameterError naming the field.
"""
import dataclasses
import importlib
import inspect

import pytest

from gear_model.bench.actuators import BrakeParameters, ServoDriveParameters
from gear_model.physics.parameters import ParameterError
from gear_model.bench.sensors import AccelerometerModel, EncoderModel, TorqueMeterModel

FS_HZ = 50_000
#: bounds the physics states relative to another field, so a node can only give a loose absolute one
RELATIVE = {('brake', 'hysteresis_current_a', 'max'): 'the physics allows 0.2 x rated_current_a'}
PHYSICS = {
    'servo_drive': (ServoDriveParameters, ServoDriveParameters.from_mapping),
    'brake': (BrakeParameters, BrakeParameters.from_mapping),
    'encoders': (EncoderModel, EncoderModel.from_mapping),
    'torque_meters': (TorqueMeterModel, lambda m: TorqueMeterModel.from_mapping(m, sample_rate_hz=FS_HZ)),
    'accelerometer': (AccelerometerModel, lambda m: AccelerometerModel.from_mapping(m, sample_rate_hz=FS_HZ)),
}


def _fields(cls):
    if dataclasses.is_dataclass(cls):
        return {f.name for f in dataclasses.fields(cls)}
    return set(inspect.signature(cls.__init__).parameters) - {'self'}


def _bounds():
    for node, (cls, _) in PHYSICS.items():
        specs = importlib.import_module('gear_bench.nodes.' + node).PARAMETERS
        for spec in specs:
            if spec.name in _fields(cls) and not spec.choices and isinstance(spec.default, (int, float)) \
                    and not isinstance(spec.default, bool):
                for side, bound in (('min', spec.min_value), ('max', spec.max_value)):
                    if bound is not None:
                        yield pytest.param(node, spec, side, bound, id='%s.%s.%s' % (node, spec.name, side))


def _beyond(spec, side, bound):
    if isinstance(spec.default, int):
        step = 1
    else:
        step = max(abs(bound) * 1e-6, 1e-12)
    return bound - step if side == 'min' else bound + step


@pytest.mark.parametrize('node, spec, side, bound', list(_bounds()))
def test_node_bound_is_the_physics_bound(node, spec, side, bound):
    if (node, spec.name, side) in RELATIVE:
        pytest.skip(RELATIVE[node, spec.name, side])
    specs = importlib.import_module('gear_bench.nodes.' + node).PARAMETERS
    defaults = {s.name: s.default for s in specs}
    build = PHYSICS[node][1]
    build(dict(defaults, **{spec.name: type(spec.default)(bound)}))          # the node's bound: accepted
    with pytest.raises(ParameterError, match=spec.name):
        build(dict(defaults, **{spec.name: _beyond(spec, side, bound)}))     # just beyond: refused


@pytest.mark.parametrize('node, owner', [(n, cls) for n, (cls, _) in PHYSICS.items()])
def test_every_range_a_class_checks_is_a_node_parameter(node, owner):
    specs = {s.name: s for s in importlib.import_module('gear_bench.nodes.' + node).PARAMETERS}
    for name, valid in owner.RANGES.items():
        assert (specs[name].min_value, specs[name].max_value) == (valid.low, valid.high), name
        assert specs[name].description == valid.label

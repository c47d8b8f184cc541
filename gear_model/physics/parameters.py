"""Gear-pair parameters: YAML -> frozen, validated dataclasses.

One source of truth: ``config/gear_pair.yaml`` (Table 1 of the paper as
reconstructed in ``shared/seeds/README.md`` plus the stated assumptions of
``docs/assumptions.md``). Every key names its unit; every value is checked
on load and a bad one raises :class:`ParameterError` naming the dotted YAML
path, the value and the valid range.

Examples
--------
>>> from gear_model.physics.parameters import load_parameters
>>> p = load_parameters()
>>> p.pinion.teeth, p.wheel.teeth
(21, 37)
>>> q = p.with_overrides({'gear_pair.damping_ratio': 0.35})
>>> q.damping_ratio
0.35
"""
from __future__ import annotations

import copy
import difflib
import math
import numbers
import os
import sys
from dataclasses import dataclass
from functools import lru_cache

import re

import yaml

__all__ = [
    'ParameterError', 'GearParameters', 'MaterialParameters', 'TemperatureModel',
    'GearPairParameters', 'load_parameters', 'parameters_from_dict',
    'default_config_path', 'undercut_limit_teeth', 'node_parameters', 'SENSOR_NODES', 'ParameterRange',
]

#: The sensor nodes whose parameters make the measurement chain (gear_model.bench.chain): the sections of
#: a ROS params file a model file's ``sensors`` may name.
SENSOR_NODES = ('encoders', 'torque_meters', 'accelerometer')

CONFIG_RELATIVE_PATH = os.path.join('config', 'gear_pair.yaml')


class ParameterError(ValueError):
    """A parameter outside its valid range.

    Parameters
    ----------
    field : str
        Dotted YAML path (e.g. ``gear_pair.module_m``) or argument name
        (e.g. ``input_torque_nm``).
    value : object
        The offending value.
    valid : str
        The valid range and how to fix it.
    """

    def __init__(self, field, value, valid):
        self.field = field
        self.value = value
        self.valid = valid
        super().__init__(f'{field} = {value!r} is invalid: {valid}')

    def __reduce__(self):
        return (type(self), (self.field, self.value, self.valid))


@dataclass(frozen=True)
class ParameterRange:
    """The valid range of one numeric parameter of the bench: the one statement of it.

    The bench classes check their fields with it, and a node declares its ROS
    parameter from it (range and description, ``ros2 param describe``).

    Parameters
    ----------
    low, high : float
        Inclusive bounds, in ``unit``.
    unit : str
    description : str
        What the parameter is (one line, without the unit).
    note : str
        What bounds it besides (another field, the DAQ rate); the check is given that bound.
    integer : bool
        An integer parameter.

    >>> ParameterRange(1.0, 6000.0, 'rpm', 'interlock: highest setpoint').check('max_speed_rpm', 900.0)
    900.0
    >>> ParameterRange(1.0, 6000.0, 'rpm', 'interlock').check('max_speed_rpm', 7000.0)
    Traceback (most recent call last):
    ...
    gear_model.physics.parameters.ParameterError: max_speed_rpm = 7000.0 is invalid: a number in [1, 6000] rpm
    """

    low: float
    high: float
    unit: str
    description: str
    note: str = ''
    integer: bool = False

    def check(self, name, value, high=None):
        """``value`` if it is a number in [low, min(high, self.high)], else ParameterError naming ``name``."""
        top = self.high if high is None else min(high, self.high)
        kinds = numbers.Integral if self.integer else numbers.Real
        if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value) \
                or not self.low <= value <= top:
            what = 'an integer' if self.integer else 'a number'
            raise ParameterError(name, value, f'{what} in [{self.low:g}, {top:g}] {self.unit}'
                                 + (f' ({self.note})' if self.note else ''))
        return value

    @property
    def label(self):
        """The node parameter's description: what it is, its unit and any further bound."""
        return f'{self.description} [{self.unit}]' + (f', {self.note}' if self.note else '')


def undercut_limit_teeth(addendum_coefficient, pressure_angle_rad):
    """Smallest tooth count without rack-generation undercut, z_min = 2 h_a*/sin^2(alpha).

    The gear model has no profile shift and describes the tooth below the
    base circle by a radial line (docs/physics.md), which is only valid
    for teeth that are not undercut; 17.1 for h_a* = 1 and 20 deg, so the
    smallest allowed integer tooth count is 18.
    """
    return 2.0 * addendum_coefficient / math.sin(pressure_angle_rad) ** 2


@dataclass(frozen=True)
class GearParameters:
    """One gear of the pair (``gear_pair.pinion`` / ``gear_pair.wheel``)."""

    teeth: int
    material: str
    shaft_radius_m: float
    moment_of_inertia_kg_m2: float


@dataclass(frozen=True)
class MaterialParameters:
    """Elastic and thermal constants of one material (``materials.<name>``).

    The Young's modulus is linear in temperature, Eq. (2):
    ``E(T) = modulus_at_0c_pa + modulus_slope_pa_per_k * T[degC]``; a constant
    modulus (``youngs_modulus_pa`` in the YAML) has a zero slope.
    """

    name: str
    modulus_at_0c_pa: float
    modulus_slope_pa_per_k: float
    poisson_ratio: float
    density_kg_m3: float
    thermal_expansion_1_k: float

    def youngs_modulus_pa(self, temperature_c):
        """Young's modulus [Pa] at ``temperature_c`` [degC], Eq. (2).

        Raises
        ------
        ParameterError
            If the linear law gives a modulus <= 0 at that temperature.
        """
        modulus_pa = self.modulus_at_0c_pa + self.modulus_slope_pa_per_k * temperature_c
        if not modulus_pa > 0.0:
            raise ParameterError(
                f'materials.{self.name} modulus at {temperature_c:.1f} degC', modulus_pa,
                'the linear modulus law E(T) (Eq. 2) must stay > 0 Pa; lower the load '
                'or the temperature')
        return modulus_pa

    def shear_modulus_pa(self, temperature_c):
        """Shear modulus G = E / (2 (1 + nu)) [Pa] at ``temperature_c`` [degC]."""
        return self.youngs_modulus_pa(temperature_c) / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class TemperatureModel:
    """Constants of the VDI 2736 tooth-root temperature, Eq. (1) (``temperature``)."""

    ambient_c: float
    friction_coefficient: float
    loss_factor_hv: float
    heat_transfer_k_fu: float
    housing_resistance_k_m2_w: float
    housing_area_m2: float
    relative_contact_time: float
    max_root_temperature_c: float


@dataclass(frozen=True)
class GearPairParameters:
    """The validated, immutable gear pair (``config/gear_pair.yaml``).

    Attributes mirror the YAML (``gear_pair.*``) with the materials resolved:
    ``pinion_material`` / ``wheel_material`` are the
    :class:`MaterialParameters` the gears name; ``source`` says where the
    values came from. Build a modified copy with :meth:`with_overrides`.
    """

    pinion: GearParameters
    wheel: GearParameters
    module_m: float
    face_width_m: float
    pressure_angle_deg: float
    addendum_coefficient: float
    dedendum_coefficient: float
    design_backlash_m: float
    damping_ratio: float
    static_transmission_error_m: float
    pinion_material: MaterialParameters
    wheel_material: MaterialParameters
    materials: tuple
    temperature: TemperatureModel
    source: str
    raw: tuple  # the validated YAML tree as nested (key, value) tuples (hashable)

    @property
    def pressure_angle_rad(self):
        """Pressure angle alpha [rad]."""
        return math.radians(self.pressure_angle_deg)

    @property
    def gear_ratio(self):
        """Gear ratio i = z2 / z1 [-]."""
        return self.wheel.teeth / self.pinion.teeth

    def to_dict(self):
        """The YAML tree (nested dicts) these parameters were built from."""
        return _untuple(self.raw)

    def with_overrides(self, overrides, source=None):
        """A new validated object with dotted-path overrides.

        Parameters
        ----------
        overrides : mapping
            ``{'gear_pair.damping_ratio': 0.35, 'materials.pom.modulus_at_0c_pa': 3.0e9}``;
            every path must exist in the YAML tree.
        source : str, optional
            Description of the new object's origin (default: this source + overrides).

        Raises
        ------
        ParameterError
            Unknown path or invalid value.
        """
        if not overrides:
            return self
        key = tuple(sorted((str(k), _freeze(v)) for k, v in dict(overrides).items()))
        return _with_overrides_cached(self, key, source)


def _freeze(value):
    if isinstance(value, dict):
        return tuple((k, _freeze(v)) for k, v in value.items())
    if isinstance(value, list):
        return ('__list__',) + tuple(_freeze(v) for v in value)
    return value


def _untuple(tree):
    if isinstance(tree, tuple) and tree and tree[0] == '__list__':
        return [_untuple(v) for v in tree[1:]]
    if isinstance(tree, tuple):
        return {k: _untuple(v) for k, v in tree}
    return tree


@lru_cache(maxsize=512)
def _with_overrides_cached(params, key, source):
    tree = params.to_dict()
    for path, value in key:
        node = tree
        parts = path.split('.')
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                known = sorted(node) if isinstance(node, dict) else []
                raise ParameterError(
                    path, _untuple(value) if isinstance(value, tuple) else value,
                    f'unknown parameter path (no key {part!r} under '
                    f'{".".join(parts[:depth]) or "the top level"}){_suggest(part, known)}')
            if depth == len(parts) - 1:
                node[part] = _untuple(value) if isinstance(value, tuple) else value
            else:
                node = node[part]
    desc = source or params.source + ' + overrides ' + ', '.join(
        f'{k}={v!r}' for k, v in key)
    return parameters_from_dict(tree, source=desc)


# --------------------------------------------------------------------------
# Schema: key -> (kind, lower, upper, lower_open, upper_open, hint)
# --------------------------------------------------------------------------

def _num(lo, hi, lo_open=False, hi_open=False, hint=''):
    return ('number', lo, hi, lo_open, hi_open, hint)


GEAR_SCHEMA = {
    'teeth': ('teeth',),
    'material': ('material',),
    'shaft_radius_m': _num(0.0, 1.0, True, False, 'bore/shaft radius in metres, e.g. 0.010; '
                           'must be below the root radius'),
    'moment_of_inertia_kg_m2': _num(0.0, 10.0, True, False,
                                    'rotational inertia in kg m^2, e.g. 3e-4'),
}

GEAR_PAIR_SCHEMA = {
    'pinion': GEAR_SCHEMA,
    'wheel': GEAR_SCHEMA,
    'module_m': _num(0.0, 0.05, True, False, 'module in metres, e.g. 0.003 for 3 mm'),
    'face_width_m': _num(0.0, 0.5, True, False, 'face width in metres, e.g. 0.020'),
    'pressure_angle_deg': _num(10.0, 35.0, False, False,
                               'standard pressure angle in degrees, e.g. 20'),
    'addendum_coefficient': _num(0.5, 1.5, False, False, 'h_a*, standard 1.0'),
    'dedendum_coefficient': _num(0.5, 2.0, False, False,
                                 'h_f* = h_a* + c*, standard 1.25'),
    'design_backlash_m': _num(0.0, 1e-3, False, False,
                              'backlash on the line of action in metres, e.g. 1e-4'),
    'damping_ratio': _num(0.0, 1.0, False, False, 'mesh damping ratio xi, paper: 0.3'),
    'static_transmission_error_m': _num(0.0, 1e-3, False, False,
                                        'amplitude of e(t) in metres, >= 0'),
}

MATERIAL_SCHEMA = {
    'youngs_modulus_pa': _num(0.0, 1e12, True, False,
                              'constant Young\'s modulus in Pa, e.g. 206e9 for steel'),
    'modulus_at_0c_pa': _num(0.0, 1e12, True, False,
                             'Young\'s modulus extrapolated to 0 degC in Pa (Eq. 2: 3.494e9)'),
    'modulus_slope_pa_per_k': _num(-1e10, 0.0, False, False,
                                   'dE/dT in Pa/K, <= 0 (Eq. 2: -0.0246e9)'),
    'poisson_ratio': _num(0.0, 0.5, True, True, 'Poisson\'s ratio, 0 < nu < 0.5'),
    'density_kg_m3': _num(0.0, 3e4, True, False, 'density in kg/m^3'),
    'thermal_expansion_1_k': _num(0.0, 1e-3, False, False,
                                  'linear thermal expansion coefficient in 1/K'),
}

TEMPERATURE_SCHEMA = {
    'ambient_c': _num(-50.0, 100.0, False, False, 'ambient temperature in degC'),
    'friction_coefficient': _num(0.0, 1.0, False, False, 'mu, VDI 2736 dry: 0.2'),
    'loss_factor_hv': _num(0.0, 1.0, True, False, 'H_V, paper: 0.1494'),
    'heat_transfer_k_fu': _num(0.0, 1e5, True, False,
                               'k_theta,Fu in K (m/s)^0.75 mm^1.75 / W, paper: 900'),
    'housing_resistance_k_m2_w': _num(0.0, 10.0, False, False,
                                      'R_lambda,G in K m^2/W, 0 for an open bench'),
    'housing_area_m2': _num(0.0, 100.0, True, False, 'A_G in m^2'),
    'relative_contact_time': _num(0.0, 1.0, True, False, 'E_D, 0 < E_D <= 1'),
    'max_root_temperature_c': _num(0.0, 200.0, True, False,
                                   'highest root temperature the model accepts in degC '
                                   '(POM service limit, range of Eq. 2)'),
}

TOP_SCHEMA = {
    'gear_pair': GEAR_PAIR_SCHEMA,
    'materials': 'materials',
    'temperature': TEMPERATURE_SCHEMA,
}


def _suggest(key, known):
    close = difflib.get_close_matches(str(key), list(known), n=3, cutoff=0.5)
    if close:
        return '; did you mean ' + ' or '.join(repr(c) for c in close) + '?'
    return '; valid keys: ' + ', '.join(sorted(known))


def _check_keys(node, schema_keys, path, required):
    if not isinstance(node, dict):
        raise ParameterError(path or '<top level>', node,
                             'must be a mapping of ' + ', '.join(sorted(schema_keys)))
    for key in node:
        if key not in schema_keys:
            raise ParameterError(_join(path, key), node[key],
                                 'unknown key' + _suggest(key, schema_keys))
    for key in required:
        if key not in node:
            raise ParameterError(_join(path, key), None,
                                 'missing key; add it to the YAML (see config/gear_pair.yaml)')


def _join(path, key):
    return f'{path}.{key}' if path else str(key)


def _check_number(value, spec, path):
    _, lo, hi, lo_open, hi_open, hint = spec
    rng = f'{"(" if lo_open else "["}{lo:g}, {hi:g}{")" if hi_open else "]"}'
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(path, value, f'must be a number in {rng} ({hint})')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(path, value, f'must be finite, in {rng} ({hint})')
    if value < lo or value > hi or (lo_open and value == lo) or (hi_open and value == hi):
        raise ParameterError(path, value, f'must be in {rng} ({hint})')
    return value


def _parse_section(node, schema, path):
    _check_keys(node, schema, path, required=list(schema))
    out = {}
    for key, spec in schema.items():
        sub = _join(path, key)
        if isinstance(spec, dict):
            out[key] = _parse_section(node[key], spec, sub)
        elif spec[0] == 'number':
            out[key] = _check_number(node[key], spec, sub)
        else:
            out[key] = node[key]
    return out


def _parse_material(name, node, path):
    _check_keys(node, MATERIAL_SCHEMA, path,
                required=['poisson_ratio', 'density_kg_m3', 'thermal_expansion_1_k'])
    values = {k: _check_number(v, MATERIAL_SCHEMA[k], _join(path, k)) for k, v in node.items()}
    constant = 'youngs_modulus_pa' in values
    linear = 'modulus_at_0c_pa' in values or 'modulus_slope_pa_per_k' in values
    if constant == linear or (linear and not ('modulus_at_0c_pa' in values
                                              and 'modulus_slope_pa_per_k' in values)):
        raise ParameterError(
            _join(path, 'youngs_modulus_pa'), values.get('youngs_modulus_pa'),
            'give either youngs_modulus_pa (constant) or both modulus_at_0c_pa and '
            'modulus_slope_pa_per_k (Eq. 2), not both forms')
    return MaterialParameters(
        name=name,
        modulus_at_0c_pa=values.get('youngs_modulus_pa', values.get('modulus_at_0c_pa')),
        modulus_slope_pa_per_k=values.get('modulus_slope_pa_per_k', 0.0),
        poisson_ratio=values['poisson_ratio'],
        density_kg_m3=values['density_kg_m3'],
        thermal_expansion_1_k=values['thermal_expansion_1_k'],
    )


def _parse_gear(node, path, materials, addendum, dedendum, alpha_rad, module_m):
    _check_keys(node, GEAR_SCHEMA, path, required=list(GEAR_SCHEMA))
    teeth = node['teeth']
    z_min = undercut_limit_teeth(addendum, alpha_rad)
    if isinstance(teeth, bool) or not isinstance(teeth, numbers.Integral):
        raise ParameterError(_join(path, 'teeth'), teeth,
                             f'must be an integer tooth count >= {math.ceil(z_min)}')
    if teeth < z_min or teeth > 1000:
        raise ParameterError(
            _join(path, 'teeth'), teeth,
            f'must be in [{math.ceil(z_min)}, 1000]: below z_min = 2 h_a*/sin^2(alpha) = '
            f'{z_min:.2f} a standard (unshifted) rack-cut gear is undercut, which this '
            'tooth model does not describe; use more teeth')
    material = node['material']
    if not isinstance(material, str) or material not in materials:
        raise ParameterError(_join(path, 'material'), material,
                             'must name a key of materials' + _suggest(material, materials))
    shaft = _check_number(node['shaft_radius_m'], GEAR_SCHEMA['shaft_radius_m'],
                          _join(path, 'shaft_radius_m'))
    root_radius_m = module_m * (teeth / 2.0 - dedendum)
    if shaft >= root_radius_m:
        raise ParameterError(_join(path, 'shaft_radius_m'), shaft,
                             f'must be below the root radius {root_radius_m:.6g} m')
    inertia = _check_number(node['moment_of_inertia_kg_m2'],
                            GEAR_SCHEMA['moment_of_inertia_kg_m2'],
                            _join(path, 'moment_of_inertia_kg_m2'))
    return GearParameters(teeth=int(teeth), material=material, shaft_radius_m=shaft,
                          moment_of_inertia_kg_m2=inertia)


def parameters_from_dict(tree, source='<dict>'):
    """Validate a YAML tree (nested dicts) and build :class:`GearPairParameters`.

    Parameters
    ----------
    tree : mapping
        Same layout as ``config/gear_pair.yaml``.
    source : str
        Where the values came from (kept in ``.source``).

    Raises
    ------
    ParameterError
        Unknown or missing key, wrong type, NaN/inf, value out of range,
        undercut tooth count, inconsistent dedendum.
    """
    _check_keys(tree, TOP_SCHEMA, '', required=list(TOP_SCHEMA))
    materials_node = tree['materials']
    if not isinstance(materials_node, dict) or not materials_node:
        raise ParameterError('materials', materials_node,
                             'must map material names (e.g. steel, pom) to their constants')
    materials = {name: _parse_material(name, node, f'materials.{name}')
                 for name, node in materials_node.items()}
    temperature = TemperatureModel(**_parse_section(tree['temperature'], TEMPERATURE_SCHEMA,
                                                    'temperature'))
    if temperature.max_root_temperature_c <= temperature.ambient_c:
        raise ParameterError('temperature.max_root_temperature_c',
                             temperature.max_root_temperature_c,
                             f'must exceed temperature.ambient_c = {temperature.ambient_c}')
    gp = tree['gear_pair']
    scalar_keys = [k for k, spec in GEAR_PAIR_SCHEMA.items() if not isinstance(spec, dict)]
    _check_keys(gp, GEAR_PAIR_SCHEMA, 'gear_pair', required=list(GEAR_PAIR_SCHEMA))
    scalars = {k: _check_number(gp[k], GEAR_PAIR_SCHEMA[k], f'gear_pair.{k}')
               for k in scalar_keys}
    if scalars['dedendum_coefficient'] <= scalars['addendum_coefficient']:
        raise ParameterError('gear_pair.dedendum_coefficient', scalars['dedendum_coefficient'],
                             'must exceed gear_pair.addendum_coefficient = '
                             f'{scalars["addendum_coefficient"]} (tip clearance c* > 0)')
    alpha = math.radians(scalars['pressure_angle_deg'])
    gears = {name: _parse_gear(gp[name], f'gear_pair.{name}', materials,
                               scalars['addendum_coefficient'],
                               scalars['dedendum_coefficient'], alpha, scalars['module_m'])
             for name in ('pinion', 'wheel')}
    return GearPairParameters(
        pinion=gears['pinion'], wheel=gears['wheel'],
        pinion_material=materials[gears['pinion'].material],
        wheel_material=materials[gears['wheel'].material],
        materials=tuple(materials.values()),
        temperature=temperature, source=str(source), raw=_freeze(copy.deepcopy(dict(tree))),
        **scalars)


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``206.0e9`` / ``1e-4`` as floats (YAML 1.2 rule)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def default_config_path():
    """Path of ``config/gear_pair.yaml``: next to the package in the repo, else ament share.

    Raises
    ------
    FileNotFoundError
        Neither ``<repo>/config/gear_pair.yaml`` nor
        ``<sys.prefix>/share/gear_bench/config/gear_pair.yaml`` exists.
    """
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    candidates = [os.path.join(here, CONFIG_RELATIVE_PATH),
                  os.path.join(sys.prefix, 'share', 'gear_bench', CONFIG_RELATIVE_PATH)]
    for path in candidates:
        if os.path.isfile(path):
            return path
    raise FileNotFoundError('gear_pair.yaml not found in: ' + ', '.join(candidates))


def load_parameters(path=None):
    """Load and validate a gear-pair YAML file.

    Parameters
    ----------
    path : str or os.PathLike, optional
        YAML file; default :func:`default_config_path`.

    Returns
    -------
    GearPairParameters
    """
    path = os.fspath(path) if path is not None else default_config_path()
    with open(path, encoding='utf-8') as fh:
        tree = yaml.load(fh, Loader=_Loader)
    return parameters_from_dict(tree, source=path)


def node_parameters(path, node_name):
    """ROS parameters of ``node_name`` in a ``--params-file`` YAML (``/**`` then the node's keys).

    Parameters
    ----------
    path : str
        E.g. config/bench.yaml.
    node_name : str
        Node name without namespace (``torque_meters``).

    Returns
    -------
    dict
        ``ros__parameters`` merged from ``/**`` and every key whose last
        component is ``node_name`` (``/bench/torque_meters``, ``/**/torque_meters``).
    """
    with open(path, encoding='utf-8') as fh:
        tree = yaml.safe_load(fh) or {}
    merged = dict((tree.get('/**') or {}).get('ros__parameters') or {})
    for key, value in tree.items():
        if key != '/**' and key.rstrip('/').split('/')[-1] == node_name:
            merged.update((value or {}).get('ros__parameters') or {})
    return merged

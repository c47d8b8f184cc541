"""GearPairModel: gear-pair parameters + switched-on effects -> PlantSpec for the kernel.

A model is immutable. ``build_spec(input_torque_nm, pinion_speed_rpm)`` builds
(and caches) the :class:`PlantSpec` the dynamics kernel integrates: the tooth-pair
stiffness table of :func:`gear_model.physics.mesh.build_mesh_stiffness` (Eqs. 11-24),
backlash (Eqs. 26, 29), mesh damping (Eq. 27), transmission-error terms and
the extra terms of the effects of :mod:`gear_model.effects`.

Examples
--------
>>> from gear_model.physics.model import GearPairModel
>>> model = GearPairModel.from_yaml('config/models/paper.yaml')
>>> runout = model.with_effect('pinion_runout', eccentricity_m=2e-5, phase_rad=0.3)
>>> spec = runout.build_spec(input_torque_nm=5.0, pinion_speed_rpm=600.0)
"""
from __future__ import annotations

import math
import os
import traceback
from dataclasses import dataclass, field

import numpy as np
import yaml

from gear_model import effects as effects_registry
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError, default_config_path, load_parameters

__all__ = ['PlantSpec', 'TransmissionErrorTerm', 'EffectSurface', 'GearPairModel', 'PAIR_TABLE_POINTS',
           'TOOTH_WINDOW_RAMP', 'tooth_window']

#: Points of the uniform grid a non-uniform pair-stiffness table is resampled to (O(1) lookup).
PAIR_TABLE_POINTS = 4096


#: Width of the ramps at the edges of a tooth-factor window, as a share of the engagement.
TOOTH_WINDOW_RAMP = 0.05


def tooth_window(u, start, end):
    """Weight of the tooth factors at engagement share ``u`` (0 at the start of contact, 1 at its end):
    1 inside ``[start, end]``, ramped linearly over ``TOOTH_WINDOW_RAMP`` around each inner edge.

    >>> float(tooth_window(0.25, 0.0, 0.5)), float(tooth_window(0.5, 0.0, 0.5)), float(tooth_window(0.75, 0.0, 0.5))
    (1.0, 0.5, 0.0)
    """
    u = np.asarray(u, dtype=float)
    rise = 1.0 if start <= 0.0 else np.clip((u - start) / TOOTH_WINDOW_RAMP + 0.5, 0.0, 1.0)
    fall = 1.0 if end >= 1.0 else np.clip((end - u) / TOOTH_WINDOW_RAMP + 0.5, 0.0, 1.0)
    return rise * fall


@dataclass(frozen=True)
class TransmissionErrorTerm:
    """One harmonic of the transmission error e(t) (Eq. 27), per flank.

    ``e_drive = amplitude_drive_m * sin(multiplier * angle + phase_drive_rad)`` on the
    driving flank and the same with ``*_back`` on the back (coast) flank, where
    ``angle`` is ``theta1`` (``angle='pinion'``) or ``theta2`` (``angle='wheel'``).
    A mesh harmonic k is ``angle='pinion', multiplier=k*z1``.
    ``shifts_contact`` marks a rigid displacement of a gear (runout): it also moves
    the contact geometry along the line of action, so the kernel evaluates the
    stiffness at the pair phase ``theta1 - e_drive / rb1`` (phase modulation of k).
    """

    angle: str
    multiplier: float
    amplitude_drive_m: float
    phase_drive_rad: float
    amplitude_back_m: float
    phase_back_rad: float
    source: str
    shifts_contact: bool = False


@dataclass
class PlantSpec:
    """Everything the dynamics kernel needs for one operating point (SI units).

    Built by :meth:`GearPairModel.build_spec`; effects modify it in their
    ``apply(spec)`` while it is built, then it is frozen (arrays read-only).

    Attributes
    ----------
    params : GearPairParameters
    geometry : GearGeometry
    mesh : MeshStiffness
        Output of ``build_mesh_stiffness`` (temperature, moduli, compliance terms).
    input_torque_nm, pinion_speed_rpm : float
        Operating point the stiffness was built for.
    pair_angle_rad, pair_stiffness_n_m : ndarray
        Uniform grid (PAIR_TABLE_POINTS) of one tooth pair's stiffness vs pinion
        angle from the pair's real start of contact, 0..engagement_rad.
    engagement_rad, start_offset_rad : float
        Pair engagement length and real start of contact relative to A [rad of pinion].
    pinion_tooth_factor, wheel_tooth_factor : ndarray
        Multipliers (z1,), (z2,) of the stiffness of pairs using that tooth.
    tooth_factor_window : tuple
        ``(start, end)`` share of a pair's engagement over which its tooth factors
        act (``(0, 1)``: the whole engagement), edges ramped over
        ``TOOTH_WINDOW_RAMP`` of the engagement.
    mean_stiffness_n_m : float
        k_m: mean total mesh stiffness over a mesh period (healthy teeth).
    damping_ratio : float
        xi of Eq. 27.
    design_backlash_m, thermal_backlash_m : float
        b and delta_b of Eq. 26 (0 when the backlash effects are off).
    backlash_enabled : bool
        False -> no dead zone (f(q) = q, Eq. 29 with b_act = 0).
    transmission_error : list of TransmissionErrorTerm
    friction_coefficient : float
        mu of the sliding friction on the driving flank (0 = frictionless, paper).
    motor_inertia_kg_m2, shaft_stiffness_n_m_per_rad, shaft_damping_n_m_s_per_rad : float
        Input-shaft torsional DOF (motor_inertia 0 -> rigid input shaft, paper).
    effects : tuple of str
        Names of the applied effects, in application order.
    """

    params: object
    geometry: GearGeometry
    mesh: object
    input_torque_nm: float
    pinion_speed_rpm: float
    pair_angle_rad: np.ndarray
    pair_stiffness_n_m: np.ndarray
    engagement_rad: float
    start_offset_rad: float
    pinion_tooth_factor: np.ndarray
    wheel_tooth_factor: np.ndarray
    mean_stiffness_n_m: float
    damping_ratio: float
    design_backlash_m: float = 0.0
    thermal_backlash_m: float = 0.0
    backlash_enabled: bool = False
    transmission_error: list = field(default_factory=list)
    friction_coefficient: float = 0.0
    motor_inertia_kg_m2: float = 0.0
    shaft_stiffness_n_m_per_rad: float = 0.0
    shaft_damping_n_m_s_per_rad: float = 0.0
    effects: tuple = ()
    tooth_factor_window: tuple = (0.0, 1.0)

    # ---- derived quantities -------------------------------------------------
    @property
    def pinion_inertia_kg_m2(self):
        """I1 [kg m^2]."""
        return self.params.pinion.moment_of_inertia_kg_m2

    @property
    def wheel_inertia_kg_m2(self):
        """I2 [kg m^2]."""
        return self.params.wheel.moment_of_inertia_kg_m2

    @property
    def equivalent_mass_kg(self):
        """m_e = I1 I2 / (I2 rb1^2 + I1 rb2^2) [kg] (Eq. 27)."""
        i1, i2 = self.pinion_inertia_kg_m2, self.wheel_inertia_kg_m2
        rb1, rb2 = self.geometry.rb1, self.geometry.rb2
        return i1 * i2 / (i2 * rb1 ** 2 + i1 * rb2 ** 2)

    @property
    def mesh_damping_n_s_m(self):
        """c_m = 2 xi sqrt(k_m m_e) [N s/m] (Eq. 27, the printed sqrt(k_m c_m) is a typo)."""
        return 2.0 * self.damping_ratio * math.sqrt(self.mean_stiffness_n_m * self.equivalent_mass_kg)

    @property
    def half_backlash_m(self):
        """b_act / 2 = (b + delta_b) / 2 [m]: half-width of the dead zone, Eq. 29."""
        if not self.backlash_enabled:
            return 0.0
        return 0.5 * (self.design_backlash_m + self.thermal_backlash_m)

    @property
    def mesh_natural_frequency_rad_s(self):
        """sqrt(k_max / m_e) [rad/s] with the largest total mesh stiffness."""
        return math.sqrt(self.max_mesh_stiffness_n_m / self.equivalent_mass_kg)

    @property
    def max_mesh_stiffness_n_m(self):
        """Upper bound of the total mesh stiffness (two pairs at their stiffest) [N/m]."""
        factor = float(np.max(self.pinion_tooth_factor) * np.max(self.wheel_tooth_factor))
        return 2.0 * float(np.max(self.pair_stiffness_n_m)) * factor

    def mesh_stiffness(self, theta1_rad):
        """Total mesh stiffness k(theta1) [N/m] with the tooth factors (vectorised).

        Pair j (pinion tooth j mod z1, wheel tooth j mod z2) is in contact when
        ``0 <= theta1 - start_offset - j*2pi/z1 < engagement``.
        """
        theta = np.asarray(theta1_rad, float)
        pitch = 2.0 * math.pi / self.geometry.z1
        j_hi = np.floor((theta - self.start_offset_rad) / pitch)
        total = np.zeros_like(theta)
        for back in range(int(math.ceil(self.engagement_rad / pitch)) + 1):
            j = j_hi - back
            phi = theta - self.start_offset_rad - j * pitch
            inside = (phi >= 0.0) & (phi < self.engagement_rad)
            k = np.interp(phi, self.pair_angle_rad, self.pair_stiffness_n_m)
            ji = j.astype(np.int64)
            factor = self.pinion_tooth_factor[ji % self.geometry.z1] * self.wheel_tooth_factor[ji % self.geometry.z2]
            k = k * (1.0 - (1.0 - factor) * tooth_window(phi / self.engagement_rad, *self.tooth_factor_window))
            total += np.where(inside, k, 0.0)
        return total

    def add_transmission_error(self, angle, multiplier, amplitude_drive_m, phase_drive_rad,
                               amplitude_back_m=None, phase_back_rad=None, source='',
                               shifts_contact=False):
        """Append a transmission-error harmonic (same on both flanks unless given)."""
        if angle not in ('pinion', 'wheel'):
            raise ParameterError('transmission_error.angle', angle, "'pinion' or 'wheel'")
        self.transmission_error.append(TransmissionErrorTerm(
            angle, float(multiplier), float(amplitude_drive_m), float(phase_drive_rad),
            float(amplitude_drive_m if amplitude_back_m is None else amplitude_back_m),
            float(phase_drive_rad if phase_back_rad is None else phase_back_rad), source,
            bool(shifts_contact)))

    def contact_shift_m(self, theta1_rad, theta2_rad):
        """Shift of the contact geometry along the line of action by the runout terms [m]."""
        th1, th2 = np.asarray(theta1_rad, float), np.asarray(theta2_rad, float)
        shift = np.zeros(np.broadcast(th1, th2).shape)
        for term in self.transmission_error:
            if term.shifts_contact:
                ang = th1 if term.angle == 'pinion' else th2
                shift = shift + term.amplitude_drive_m * np.sin(term.multiplier * ang
                                                                + term.phase_drive_rad)
        return shift

    def transmission_error_m(self, theta1_rad, theta2_rad, flank='drive'):
        """e(theta1, theta2) [m] on the driving (``'drive'``) or back flank (vectorised)."""
        th1, th2 = np.asarray(theta1_rad, float), np.asarray(theta2_rad, float)
        e = np.zeros(np.broadcast(th1, th2).shape)
        for term in self.transmission_error:
            ang = th1 if term.angle == 'pinion' else th2
            if flank == 'drive':
                e = e + term.amplitude_drive_m * np.sin(term.multiplier * ang + term.phase_drive_rad)
            else:
                e = e + term.amplitude_back_m * np.sin(term.multiplier * ang + term.phase_back_rad)
        return e

    def contact_position_m(self, pair_angle_rad):
        """Distance |N1 C| of a pair's contact point from N1 on the line of action [m]."""
        return self.geometry.start_of_contact_m + self.geometry.rb1 * (
            np.asarray(pair_angle_rad, float) + self.start_offset_rad)

    def freeze(self):
        """Make the arrays read-only (called once all effects are applied)."""
        for arr in (self.pair_angle_rad, self.pair_stiffness_n_m,
                    self.pinion_tooth_factor, self.wheel_tooth_factor):
            arr.setflags(write=False)
        self.transmission_error = tuple(self.transmission_error)
        return self


def _array_check(shape_of):
    def check(spec, value):
        arr = np.array(value, dtype=float)
        shape = getattr(spec, shape_of).shape
        if arr.shape != shape:
            return 'an array of shape %s (as the spec\'s), got shape %s' % (shape, arr.shape)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
            return 'finite values >= 0'
        return arr
    return check


def _number_check(low, high, unit):
    def check(spec, value):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            return 'a number in [%g, %g] %s' % (low, high, unit)
        value = float(value)
        if not (math.isfinite(value) and low <= value <= high):
            return 'a finite number in [%g, %g] %s' % (low, high, unit)
        return value
    return check


def _bool_check(spec, value):
    return bool(value) if isinstance(value, (bool, np.bool_)) else 'True or False'


def _window_check(spec, value):
    try:
        start, end = (float(v) for v in value)
    except (TypeError, ValueError):
        return '(start, end): shares of the engagement, 0 <= start < end <= 1'
    if not 0.0 <= start < end <= 1.0:
        return '(start, end): shares of the engagement, 0 <= start < end <= 1'
    return (start, end)


class EffectSurface:
    """What an effect's ``apply(spec)`` may read and change of the PlantSpec being built.

    Every effect, catalogue or user, gets this view instead of the PlantSpec
    (docs/effects.md, "What apply(spec) may change"). It reads ``READABLE``,
    assigns ``WRITABLE`` (each assignment validated: shape, finite, range, so a
    bad value is an error naming the effect and the field, never a fault in
    the kernel) and calls ``METHODS``. Arrays read through it are read-only
    views: assign a modified copy. Anything else is an AttributeError naming
    what is allowed; such a need is a change to the kernel.
    """

    READABLE = ('params', 'geometry', 'mesh', 'input_torque_nm', 'pinion_speed_rpm', 'pair_angle_rad',
                'engagement_rad', 'start_offset_rad', 'mean_stiffness_n_m', 'transmission_error',
                'pinion_inertia_kg_m2', 'wheel_inertia_kg_m2', 'equivalent_mass_kg', 'mesh_damping_n_s_m',
                'half_backlash_m', 'effects')
    WRITABLE = {
        'pair_stiffness_n_m': _array_check('pair_angle_rad'),
        'pinion_tooth_factor': _array_check('pinion_tooth_factor'),
        'wheel_tooth_factor': _array_check('wheel_tooth_factor'),
        'damping_ratio': _number_check(0.0, 2.0, '-'),
        'design_backlash_m': _number_check(0.0, 1e-2, 'm'),
        'thermal_backlash_m': _number_check(-1e-2, 1e-2, 'm'),
        'backlash_enabled': _bool_check,
        'friction_coefficient': _number_check(0.0, 1.0, '-'),
        'motor_inertia_kg_m2': _number_check(0.0, 10.0, 'kg m^2'),
        'shaft_stiffness_n_m_per_rad': _number_check(0.0, 1e9, 'N m/rad'),
        'shaft_damping_n_m_s_per_rad': _number_check(0.0, 1e6, 'N m s/rad'),
        'tooth_factor_window': _window_check,
    }
    METHODS = ('add_transmission_error', 'mesh_stiffness', 'transmission_error_m', 'contact_shift_m',
               'contact_position_m')

    def __init__(self, spec, effect_name):
        object.__setattr__(self, '_spec', spec)
        object.__setattr__(self, '_effect', effect_name)

    def __getattr__(self, key):
        spec = object.__getattribute__(self, '_spec')
        if key in self.READABLE or key in self.WRITABLE:
            value = getattr(spec, key)
            if isinstance(value, np.ndarray):
                value = value.view()
                value.setflags(write=False)
            elif isinstance(value, list):
                value = tuple(value)
            return value
        if key == 'add_transmission_error':
            return self._add_transmission_error
        if key in self.METHODS:
            return getattr(spec, key)
        raise AttributeError('effect %s: spec.%s is not part of the effect surface; apply() may read %s, assign %s '
                             'and call %s (docs/effects.md; anything else needs a change to the kernel)' % (
                                 self._effect, key, ', '.join(self.READABLE), ', '.join(self.WRITABLE),
                                 ', '.join(self.METHODS)))

    def __setattr__(self, key, value):
        check = self.WRITABLE.get(key)
        if check is None:
            raise AttributeError('effect %s: spec.%s cannot be assigned; apply() may assign %s (docs/effects.md)'
                                 % (self._effect, key, ', '.join(self.WRITABLE)))
        checked = check(self._spec, value)
        if isinstance(checked, str):
            raise ParameterError('effect %s: spec.%s' % (self._effect, key), value, checked)
        setattr(self._spec, key, checked)

    def _add_transmission_error(self, angle, multiplier, amplitude_drive_m, phase_drive_rad,
                                amplitude_back_m=None, phase_back_rad=None, shifts_contact=False):
        """PlantSpec.add_transmission_error with finite values checked and the effect as its source."""
        values = {'multiplier': multiplier, 'amplitude_drive_m': amplitude_drive_m,
                  'phase_drive_rad': phase_drive_rad, 'amplitude_back_m': amplitude_back_m,
                  'phase_back_rad': phase_back_rad}
        for key, value in values.items():
            if value is None and key.endswith('back_m') or value is None and key.endswith('back_rad'):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value) or (key == 'multiplier' and value < 0):
                raise ParameterError('effect %s: add_transmission_error(%s)' % (self._effect, key), value,
                                     'a finite number%s' % (' >= 0 (shaft order)' if key == 'multiplier' else ''))
        self._spec.add_transmission_error(angle, multiplier, amplitude_drive_m, phase_drive_rad, amplitude_back_m,
                                          phase_back_rad, source=self._effect, shifts_contact=shifts_contact)


def _resolve_effects(effects):
    """Validate ``{name: {param: value}}`` into a tuple of Effect instances (registry order)."""
    if effects is None:
        return ()
    if not isinstance(effects, dict):
        raise ParameterError('effects', effects, 'a mapping {effect_name: {parameter: value}}')
    built = []
    for name, params in effects.items():
        if isinstance(params, effects_registry.Effect):
            built.append(params)
            continue
        cls = effects_registry.get(name)
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise ParameterError('effects.' + str(name), params,
                                 'a mapping of parameter: value (use {} for the defaults)')
        built.append(cls(**params))
    names = [e.name for e in built]
    for eff in built:
        for req in eff.requires:
            if req not in names:
                raise ParameterError('effects.' + eff.name, eff.params,
                                     'needs the effect {!r} as well (add it)'.format(req))
    order = list(effects_registry.registered())
    return tuple(sorted(built, key=lambda e: order.index(e.name)))


class GearPairModel:
    """Immutable gear-pair model: parameters + effects.

    Parameters
    ----------
    params : GearPairParameters, optional
        Default: ``load_parameters()`` (config/gear_pair.yaml).
    effects : dict, optional
        ``{effect_name: {parameter: value}}`` or ``{name: Effect}``.
    gear_pair_path : str, optional
        The gear-pair YAML the parameters came from (written back by to_dict).
    overrides : dict, optional
        Dotted-path overrides already applied to ``params`` (kept for to_dict).
    sensors : dict or str, optional
        The measurement chain ``{encoders|torque_meters|accelerometer: {parameter: value}}``
        the model is compared through, or the absolute path of a ROS params file that holds
        it; None: the bag's. Carried, not read: the bench layer validates and reads it
        (:func:`gear_model.bench.chain.read_model_sensors`).
    calibration : dict, optional
        The record of the calibration that set the values (:mod:`gear_model.analysis.calibration`).
    """

    def __init__(self, params=None, effects=None, gear_pair_path=None, overrides=None, sensors=None,
                 calibration=None, effect_files=()):
        if params is None:
            gear_pair_path = gear_pair_path or default_config_path()
            params = load_parameters(gear_pair_path)
        self._params = params
        for path in effect_files:
            effects_registry.load_file(path)
        self._effects = _resolve_effects(effects)
        self._gear_pair_path = gear_pair_path
        self._overrides = dict(overrides or {})
        if isinstance(sensors, dict):
            sensors = {node: dict(values or {}) if isinstance(values, dict) else values
                       for node, values in sensors.items()}
        self.sensors = sensors
        self.calibration = None if calibration is None else dict(calibration)
        self.effect_files = tuple(os.path.abspath(f) for f in effect_files)
        self._spec_cache = {}

    def __getstate__(self):
        """Pickled without the cache of built PlantSpecs (rebuilt on demand; a process pool's results)."""
        state = dict(self.__dict__)
        state['_spec_cache'] = {}
        return state

    def _derived(self, params, effects, overrides):
        """A new model with other physics, the same chain and calibration record (already validated)."""
        model = GearPairModel(params, effects, self._gear_pair_path, overrides, effect_files=self.effect_files)
        model.sensors, model.calibration = self.sensors, self.calibration
        return model

    # ---- construction --------------------------------------------------------
    @classmethod
    def from_yaml(cls, path):
        """Load a model file (``gear_pair``, ``overrides``, ``effect_files``, ``effects``, ``sensors``,
        ``calibration``).

        ``gear_pair`` is relative to the model file; omitted -> config/gear_pair.yaml.
        ``effect_files`` lists Python files of effects from outside the catalogue, relative to
        the model file (docs/effects.md); they are loaded before ``effects`` is read.
        ``sensors`` is a mapping or the path of a ROS params file (e.g. ``../bench.yaml``)
        whose ``encoders``, ``torque_meters`` and ``accelerometer`` sections are read.
        """
        with open(path, encoding='utf-8') as fh:
            tree = yaml.safe_load(fh) or {}
        return cls.from_dict(tree, base_dir=os.path.dirname(os.path.abspath(path)))

    @classmethod
    def from_dict(cls, tree, base_dir='.'):
        """Build from the dict layout of a model YAML file (see from_yaml)."""
        if not isinstance(tree, dict):
            raise ParameterError('<model file>', tree, 'a mapping with keys gear_pair, overrides, effects')
        valid = ('gear_pair', 'overrides', 'effect_files', 'effects', 'sensors', 'calibration', 'description')
        unknown = sorted(set(tree) - set(valid))
        if unknown:
            raise ParameterError(unknown[0], tree[unknown[0]], 'unknown model key; valid: ' + ', '.join(valid))
        gp = tree.get('gear_pair')
        path = default_config_path() if gp is None else os.path.normpath(os.path.join(base_dir, gp))
        if not os.path.isfile(path):
            raise ParameterError('gear_pair', gp, 'path of an existing gear-pair YAML relative to '
                                 'the model file (no file at {})'.format(path))
        overrides = tree.get('overrides') or {}
        if not isinstance(overrides, dict):
            raise ParameterError('overrides', overrides, 'a mapping {dotted.path: value}')
        params = load_parameters(path).with_overrides(overrides)
        calibration = tree.get('calibration')
        if calibration is not None and not isinstance(calibration, dict):
            raise ParameterError('calibration', calibration, 'a mapping (as gear-bench calibrate writes it)')
        return cls(params, tree.get('effects') or {}, gear_pair_path=path, overrides=overrides,
                   sensors=_sensors(tree.get('sensors'), base_dir), calibration=calibration,
                   effect_files=_effect_files(tree.get('effect_files'), base_dir))

    def with_effect(self, name, **params):
        """A new model with effect ``name`` added (or replaced) with ``params``."""
        current = {e.name: e for e in self._effects}
        current[name] = effects_registry.get(name)(**params)
        return self._derived(self._params, current, self._overrides)

    def without_effect(self, name):
        """A new model without effect ``name`` (ParameterError if it is not on)."""
        if name not in self.effect_names:
            raise ParameterError('effects.' + str(name), None,
                                 'not in this model; effects on: {}'.format(list(self.effect_names)))
        rest = {e.name: e for e in self._effects if e.name != name}
        return self._derived(self._params, rest, self._overrides)

    def with_overrides(self, overrides):
        """A new model with dotted-path gear-pair overrides (validated by the parameters API)."""
        merged = dict(self._overrides)
        merged.update(overrides)
        return self._derived(self._params.with_overrides(overrides), {e.name: e for e in self._effects}, merged)

    def with_sensors(self, sensors, calibration=None):
        """The same physics with another measurement chain (and calibration record)."""
        return GearPairModel(self._params, {e.name: e for e in self._effects}, self._gear_pair_path,
                             self._overrides, sensors, calibration, self.effect_files)

    # ---- introspection -------------------------------------------------------
    @property
    def params(self):
        """GearPairParameters."""
        return self._params

    @property
    def effects(self):
        """Tuple of the Effect instances switched on (registry order)."""
        return self._effects

    @property
    def effect_names(self):
        """Tuple of the names of the effects switched on."""
        return tuple(e.name for e in self._effects)

    def effect(self, name):
        """The Effect instance ``name`` (ParameterError if it is off)."""
        for eff in self._effects:
            if eff.name == name:
                return eff
        raise ParameterError('effects.' + str(name), None,
                             'not in this model; effects on: {}'.format(list(self.effect_names)))

    def to_dict(self, base_dir=None):
        """The model-file layout: ``{'gear_pair', 'overrides', 'effects'}`` (+ ``sensors``, ``calibration``).

        ``gear_pair`` is written relative to ``base_dir`` when given (where the
        YAML will be saved), else absolute.
        """
        path = self._gear_pair_path or default_config_path()
        if base_dir is not None:
            path = os.path.relpath(path, base_dir)
        tree = {'gear_pair': path,
                'overrides': {str(k): _plain(v) for k, v in self._overrides.items()}}
        files = list(self.effect_files)
        for eff in self._effects:
            source = effects_registry.source_file(eff.name)
            if source is not None and source not in files:
                files.append(source)
        if files:
            tree['effect_files'] = [f if base_dir is None else os.path.relpath(f, base_dir) for f in files]
        tree['effects'] = {e.name: e.params for e in self._effects}
        if isinstance(self.sensors, str):
            tree['sensors'] = self.sensors if base_dir is None else os.path.relpath(self.sensors, base_dir)
        elif self.sensors is not None:
            tree['sensors'] = _plain(self.sensors)
        if self.calibration is not None:
            tree['calibration'] = _plain(self.calibration)
        return tree

    def to_yaml(self, path=None):
        """YAML text of :meth:`to_dict`; also written to ``path`` when given."""
        base = os.path.dirname(os.path.abspath(path)) if path else None
        text = yaml.safe_dump(self.to_dict(base_dir=base), sort_keys=False)
        if path:
            with open(path, 'w', encoding='utf-8') as fh:
                fh.write(text)
        return text

    def __eq__(self, other):
        return (isinstance(other, GearPairModel) and self._params == other._params
                and self._effects == other._effects)

    def __hash__(self):
        return hash((self._params, self._effects))

    def __repr__(self):
        return 'GearPairModel(effects={})'.format(list(self.effect_names))

    # ---- the plant -----------------------------------------------------------
    def build_spec(self, input_torque_nm, pinion_speed_rpm):
        """PlantSpec at an operating point (cached per (torque, speed)).

        Parameters
        ----------
        input_torque_nm : float
            Torque on the pinion shaft, > 0 [N m] (sets temperature, Eq. 1, and Δs, Eq. 5-6).
        pinion_speed_rpm : float
            Pinion speed, > 0 [rpm].
        """
        torque = _positive('input_torque_nm', input_torque_nm, 'N m, e.g. 5.0')
        speed = _positive('pinion_speed_rpm', pinion_speed_rpm, 'rpm, e.g. 600')
        key = (torque, speed)
        spec = self._spec_cache.get(key)
        if spec is None:
            spec = self._build_spec(torque, speed)
            self._spec_cache[key] = spec
        return spec

    def _build_spec(self, torque, speed):
        from gear_model.physics.mesh import build_mesh_stiffness
        switches = {cls.mesh_switch: False for cls in effects_registry.REGISTRY.values()
                    if cls.mesh_switch}
        for eff in self._effects:
            if eff.mesh_switch:
                switches[eff.mesh_switch] = True
        mesh = build_mesh_stiffness(self._params, torque, speed, **switches)
        geometry = GearGeometry.from_parameters(self._params)
        grid = np.asarray(mesh.pair_angle_rad, float)
        table = np.asarray(mesh.pair_stiffness_n_m, float)
        step = np.diff(grid)
        if not np.allclose(step, step[0], rtol=1e-9, atol=0.0):   # kernel needs a uniform grid
            uniform = np.linspace(0.0, mesh.engagement_rad, PAIR_TABLE_POINTS)
            grid, table = uniform, np.interp(uniform, grid, table)
        grid, table = grid.copy(), table.copy()
        pitch = 2.0 * math.pi / geometry.z1
        if not mesh.engagement_rad < 2.0 * pitch:
            raise ParameterError('real contact ratio', mesh.engagement_rad / pitch,
                                 '< 2 (the stiffness superposition Eq. 13 needs at most two pairs)')
        spec = PlantSpec(
            params=self._params, geometry=geometry, mesh=mesh, input_torque_nm=torque,
            pinion_speed_rpm=speed, pair_angle_rad=grid, pair_stiffness_n_m=table,
            engagement_rad=float(mesh.engagement_rad), start_offset_rad=float(mesh.start_offset_rad),
            pinion_tooth_factor=np.ones(geometry.z1), wheel_tooth_factor=np.ones(geometry.z2),
            mean_stiffness_n_m=float(mesh.mean_stiffness_n_m),
            damping_ratio=self._params.damping_ratio)
        for eff in self._effects:
            _apply(eff, spec)
        spec.effects = self.effect_names
        return spec.freeze()


def _apply(effect, spec):
    """``effect.apply`` on the spec's EffectSurface; a failure of an effect from outside the
    catalogue is an EffectError at the line of its file where it failed."""
    try:
        effect.apply(EffectSurface(spec, effect.name))
    except ParameterError:
        raise
    except Exception as exc:    # foreign code: named, never a traceback from inside the model
        source = effects_registry.source_file(effect.name)
        if source is None:
            raise
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if os.path.abspath(f.filename) == source]
        where = '%s:%d' % (source, frames[-1].lineno) if frames else source
        hint = ' (arrays read from spec are read-only: assign a modified copy)' if 'read-only' in str(exc) else ''
        raise effects_registry.EffectError(where, effect.name, 'apply(spec) failed: %s: %s%s' % (
            type(exc).__name__, exc, hint)) from None


def _plain(value):
    """numpy scalars/arrays -> Python numbers/lists (YAML-safe), recursively through dicts."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (np.ndarray, list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _effect_files(value, base_dir):
    """A model file's ``effect_files``: paths relative to it -> absolute paths of existing files."""
    if value is None:
        return ()
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ParameterError('effect_files', value, 'a list of Python files of effects, relative to the model file')
    paths = []
    for i, item in enumerate(value):
        path = os.path.normpath(os.path.join(base_dir, item))
        if not os.path.isfile(path):
            raise ParameterError('effect_files[%d]' % i, item, 'the path of an existing effect file relative to the '
                                 'model file (no file at %s)' % path)
        paths.append(path)
    return tuple(paths)


def _sensors(value, base_dir):
    """A model file's ``sensors``: a mapping, or a ROS params file (its absolute path: read by the bench layer)."""
    if value is None or isinstance(value, dict):
        return value
    if not isinstance(value, str):
        raise ParameterError('sensors', value, 'a mapping {encoders|torque_meters|accelerometer: {...}} or the '
                             'path of a ROS params file such as ../bench.yaml')
    path = os.path.normpath(os.path.join(base_dir, value))
    if not os.path.isfile(path):
        raise ParameterError('sensors', value, 'the path of an existing ROS params file relative to the model '
                             'file (no file at {})'.format(path))
    return path


def _positive(name, value, unit_hint):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(name, value, 'a number > 0 ' + unit_hint)
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(name, value, 'a finite number > 0 ' + unit_hint)
    return value

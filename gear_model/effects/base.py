"""Base class of the effects catalogue: one physical effect = one ``Effect`` subclass.

An effect declares its parameters (unit, default, valid range), the paper
equations it implements, how it enters the model and the signature it leaves in
measurements; ``apply(spec)`` writes it into the :class:`gear_model.physics.model.PlantSpec`
that the dynamics kernel integrates.
"""
import math
import numbers
from dataclasses import dataclass
from typing import ClassVar, Optional, Tuple

import numpy as np

from gear_model.physics.parameters import ParameterError

__all__ = ['EffectParameter', 'Effect', 'ENTRY_KINDS', 'LOAD_SCALINGS', 'SIGNATURE_KINDS', 'unit_suffix',
           'contract_problems']

#: Ways an effect can enter the model.
ENTRY_KINDS = ('stiffness', 'excitation', 'force', 'dof', 'backlash')
#: How an effect's signature scales with the transmitted load.
LOAD_SCALINGS = ('none', 'linear', 'inverse', 'sublinear', 'superlinear')
#: First element of a ``signature_orders`` entry -> what the rest of the entry is.
SIGNATURE_KINDS = {
    'pinion_order': 'a multiple n >= 1 of the pinion speed',
    'wheel_order': 'a multiple n >= 1 of the wheel speed',
    'mesh_order': 'a mesh harmonic k >= 0 (0 = the mean)',
    'mesh_sideband': "a shaft ('pinion' or 'wheel') and a multiple n >= 1: fm*k +- n*f_shaft",
    'resonance': 'the name of the mode, e.g. input_shaft',
    'torque': "a torque the meters see: 'loss' (the mean loss torque T_in - T_out z1/z2)",
}


@dataclass(frozen=True)
class EffectParameter:
    """One parameter of an effect.

    Attributes
    ----------
    unit : str
        SI unit (also the suffix of the parameter name, ``-`` if dimensionless).
    default : float or None
        Value used when the model YAML omits the parameter. ``None`` means
        "taken from config/gear_pair.yaml" (see the effect's docstring).
    low, high : float
        Valid closed range; ``math.inf`` for unbounded.
    description : str
        What the parameter is.
    integer : bool
        True for an index (e.g. a tooth number).
    max_length : int
        0 for a scalar; else the parameter is a list of 1..max_length numbers,
        each in [low, high] (e.g. harmonic amplitudes).
    search : tuple of float or None
        Realistic (low, high) range the diagnosis searches when it fits the
        effect to a measurement; None = the valid range.
    form : bool
        True for a choice between the effect's *forms* (an integer 0..high, each
        value one way the effect may enter a real bench where the physics leaves it
        open, e.g. whether a runout moves the contact along the profile). The
        diagnosis tries every form and reports the one that fits; a form is not
        counted as a fitted parameter (a choice among a few costs at most ln(n) of
        evidence, below the verdict's threshold).
    prior : tuple of float or None
        ``(value, relative sd)``: what is known of the value before any bag (a
        datasheet), for a parameter a bag cannot identify on its own; the diagnosis
        fits it with a Gaussian prior on its log. None: no prior (the search range).
    """

    unit: str
    default: object
    low: float
    high: float
    description: str
    integer: bool = False
    max_length: int = 0
    search: tuple = None
    form: bool = False
    prior: tuple = None

    def validate(self, field: str, value):
        """Return ``value`` as float/int (tuple for lists) or raise ParameterError naming ``field``."""
        if self.max_length:
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                value = [value]
            if isinstance(value, np.ndarray):
                value = value.tolist()
            if not isinstance(value, (list, tuple)) or not 1 <= len(value) <= self.max_length:
                raise ParameterError(field, value, 'a list of 1 to {} numbers in [{:g}, {:g}] {}'.format(
                    self.max_length, self.low, self.high, self.unit))
            return tuple(self._scalar('{}[{}]'.format(field, i), v) for i, v in enumerate(value))
        return self._scalar(field, value)

    def _scalar(self, field, value):
        valid = '[{:g}, {:g}] {}'.format(self.low, self.high, self.unit)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ParameterError(field, value, 'a number in ' + valid)
        value = float(value)
        if not math.isfinite(value) or not self.low <= value <= self.high:
            raise ParameterError(field, value, valid)
        if self.integer:
            if value != int(value):
                raise ParameterError(field, value, 'an integer in ' + valid)
            return int(value)
        return value


class Effect:
    """A physical effect of the gear pair model.

    Subclasses set the class attributes below and implement :meth:`apply`.
    Instances are immutable: ``params`` holds the validated parameter values.

    Class attributes
    ----------------
    name : str
        Registry key used in model YAML files.
    parameters : dict[str, EffectParameter]
        Parameter name (with unit suffix) -> declaration.
    equations : tuple of str
        Paper equation numbers or literature references it implements.
    enters : str
        One of ENTRY_KINDS.
    signature : str
        The trace it leaves in measurements, in words.
    signature_orders : tuple of tuple
        Machine-readable signature: ``('pinion_order', 1)``, ``('wheel_order', 1)``,
        ``('mesh_order', k)``, ``('mesh_sideband', 'pinion', 1)`` (sidebands
        fm*k +- n*f_pinion), ``('resonance', None)`` ...
    load_scaling : str
        How the signature scales with the transmitted load: 'none' (amplitude
        independent of load), 'linear', 'inverse', 'sublinear'.
    mesh_switch : str or None
        Keyword of :func:`gear_model.physics.mesh.build_mesh_stiffness` the effect
        switches on (the model passes False for every switch of an inactive effect).
    paper : bool
        True for the effects of the paper's own model.
    requires : tuple of str
        Effects that must be on as well (e.g. thermal_backlash needs backlash).
    """

    name: ClassVar[str] = ''
    parameters: ClassVar[dict] = {}
    equations: ClassVar[Tuple[str, ...]] = ()
    enters: ClassVar[str] = ''
    signature: ClassVar[str] = ''
    signature_orders: ClassVar[tuple] = ()
    load_scaling: ClassVar[str] = 'none'
    mesh_switch: ClassVar[Optional[str]] = None
    paper: ClassVar[bool] = False
    requires: ClassVar[Tuple[str, ...]] = ()

    def __init__(self, **params):
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            raise ParameterError('effects.{}.{}'.format(self.name, unknown[0]), params[unknown[0]],
                                 'one of {} (parameters of {})'.format(
                                     sorted(self.parameters) or '[] (no parameters)', self.name))
        values = {}
        for key, decl in self.parameters.items():
            value = params.get(key, decl.default)
            if value is not None:
                value = decl.validate('effects.{}.{}'.format(self.name, key), value)
            values[key] = value
        object.__setattr__(self, '_params', values)
        self.check(values)

    def check(self, values) -> None:
        """Cross-parameter validation (override; raise ParameterError)."""

    def __setattr__(self, key, value):
        raise AttributeError('effects are immutable: use GearPairModel.with_effect()')

    @property
    def params(self) -> dict:
        """Validated parameter values (a copy), name -> value in the named unit (lists as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self._params.items()}

    def apply(self, spec) -> None:
        """Write this effect into ``spec`` (a PlantSpec being built).

        Effects that act only through ``mesh_switch`` (the stiffness table is built
        with it) leave the spec as built; every other effect overrides this.
        """
        if self.mesh_switch is None:
            raise NotImplementedError('effect {} must implement apply(spec)'.format(self.name))

    def form_uncertainty(self, spec) -> dict:
        """``{parameter: sd}`` [its unit] a fitted value carries from forms of the bench that the DAQ
        cannot tell apart (``spec``: a PlantSpec built with this effect). The diagnosis adds it to
        the fit's sd. Override where such a form exists; default: none."""
        return {}

    def __eq__(self, other):
        return type(self) is type(other) and self._params == other._params

    def __hash__(self):
        return hash((self.name, tuple(sorted(self._params.items()))))

    def __repr__(self):
        args = ', '.join('{}={!r}'.format(k, v) for k, v in self._params.items())
        return '{}({})'.format(type(self).__name__, args)

    @classmethod
    def describe(cls) -> dict:
        """Machine-readable catalogue entry (for docs, diagnosis and --json)."""
        return {
            'name': cls.name,
            'paper': cls.paper,
            'enters': cls.enters,
            'equations': list(cls.equations),
            'parameters': {k: {'unit': p.unit, 'default': p.default, 'range': [p.low, p.high],
                               'description': p.description, 'integer': p.integer,
                               'max_length': p.max_length, 'form': p.form,
                               'prior': None if p.prior is None else list(p.prior),
                               'search': None if p.search is None else list(p.search)}
                           for k, p in cls.parameters.items()},
            'signature': cls.signature,
            'signature_orders': [list(o) for o in cls.signature_orders],
            'load_scaling': cls.load_scaling,
            'physics': (cls.__doc__ or '').strip(),
        }


def unit_suffix(unit):
    """Suffix a parameter name carries for ``unit``: ``'N m/rad'`` -> ``'_n_m_per_rad'`` (``''`` for ``'-'``)."""
    if unit == '-':
        return ''
    return '_' + '_'.join(unit.lower().replace('^', '').replace('/', ' per ').split())


def _signature_problem(entry):
    if not isinstance(entry, tuple) or not entry or entry[0] not in SIGNATURE_KINDS:
        return 'signature_orders entry %r: a tuple whose first element is one of %s' % (
            entry, ', '.join(SIGNATURE_KINDS))
    kind, rest = entry[0], entry[1:]
    if kind in ('pinion_order', 'wheel_order', 'mesh_order'):
        low = 0 if kind == 'mesh_order' else 1
        if len(rest) != 1 or isinstance(rest[0], bool) or not isinstance(rest[0], int) or rest[0] < low:
            return 'signature_orders entry %r: (%r, n) with n %s' % (entry, kind, SIGNATURE_KINDS[kind])
    elif kind == 'mesh_sideband':
        if len(rest) != 2 or rest[0] not in ('pinion', 'wheel') or not isinstance(rest[1], int) or rest[1] < 1:
            return 'signature_orders entry %r: (%r, shaft, n) with %s' % (entry, kind, SIGNATURE_KINDS[kind])
    elif len(rest) != 1 or not isinstance(rest[0], str):
        return 'signature_orders entry %r: (%r, name) with %s' % (entry, kind, SIGNATURE_KINDS[kind])
    return None


def contract_problems(cls, catalogue=False):
    """What ``cls`` breaks of the Effect contract (empty list: none).

    The contract: a non-empty identifier ``name``; parameters declared as
    EffectParameter with the unit as the name's suffix (``unit_suffix``), a
    default inside the valid range and a search range inside it; at least one
    equation or literature reference; ``enters`` in ENTRY_KINDS;
    a ``signature`` in words and machine-readable ``signature_orders``
    (SIGNATURE_KINDS); ``load_scaling`` in LOAD_SCALINGS; its own ``apply``.
    ``mesh_switch`` (a keyword of the stiffness builder) is the catalogue's
    only: an effect from outside changes the PlantSpec through ``apply``.
    """
    if not (isinstance(cls, type) and issubclass(cls, Effect)):
        return ['%r is not a subclass of gear_model.effects.Effect' % (cls,)]
    problems = []
    if not isinstance(cls.name, str) or not cls.name.isidentifier() or cls.name != cls.name.lower():
        problems.append('name %r: a lower-case Python identifier, e.g. wheel_ovality' % (cls.name,))
    if not isinstance(cls.parameters, dict):
        problems.append('parameters: a dict {name_with_unit_suffix: EffectParameter(...)}')
    else:
        for key, decl in cls.parameters.items():
            if not isinstance(decl, EffectParameter):
                problems.append('parameter %r: an EffectParameter(unit, default, low, high, description)' % key)
                continue
            suffix = unit_suffix(decl.unit) if isinstance(decl.unit, str) else None
            if suffix is None or not str(key).endswith(suffix):
                problems.append('parameter %r: its name must end in %r for unit %r (SI units in every name)'
                                % (key, suffix, decl.unit))
            if not (isinstance(decl.low, numbers.Real) and isinstance(decl.high, numbers.Real)
                    and decl.low <= decl.high):
                problems.append('parameter %r: low <= high, got [%r, %r]' % (key, decl.low, decl.high))
                continue
            if decl.default is not None:
                try:
                    decl.validate(key, decl.default)
                except ParameterError as exc:
                    problems.append('parameter %r: default %r outside its declaration (%s)'
                                    % (key, decl.default, exc.valid))
            if decl.form and not (decl.integer and decl.low == 0 and 1 <= decl.high <= 8 and not decl.max_length):
                problems.append('parameter %r: a form is an integer index 0..n-1 (n 2..9), '
                                'EffectParameter(\'-\', 0, 0, n - 1, ..., integer=True, form=True)' % key)
            if decl.prior is not None:
                ok = (isinstance(decl.prior, tuple) and len(decl.prior) == 2
                      and all(isinstance(v, numbers.Real) for v in decl.prior)
                      and decl.low < decl.prior[0] <= decl.high and decl.prior[1] > 0)
                if not ok:
                    problems.append('parameter %r: prior %r must be (value, relative sd > 0), the value in '
                                    '(%g, %g]' % (key, decl.prior, decl.low, decl.high))
            if decl.search is not None:
                ok = (isinstance(decl.search, tuple) and len(decl.search) == 2
                      and all(isinstance(v, numbers.Real) for v in decl.search)
                      and decl.low <= decl.search[0] < decl.search[1] <= decl.high)
                if not ok:
                    problems.append('parameter %r: search %r must be (low, high) inside [%g, %g]'
                                    % (key, decl.search, decl.low, decl.high))
    if not (isinstance(cls.equations, tuple) and cls.equations and all(isinstance(e, str) for e in cls.equations)):
        problems.append('equations: a non-empty tuple of paper equations or literature references')
    if cls.enters not in ENTRY_KINDS:
        problems.append('enters %r: one of %s' % (cls.enters, ', '.join(ENTRY_KINDS)))
    if not isinstance(cls.signature, str) or not cls.signature.strip():
        problems.append('signature: the trace the effect leaves in measurements, in words')
    if not isinstance(cls.signature_orders, tuple) or not cls.signature_orders:
        problems.append('signature_orders: a non-empty tuple, e.g. ((\'wheel_order\', 2),)')
    else:
        problems.extend(p for p in map(_signature_problem, cls.signature_orders) if p)
    if cls.load_scaling not in LOAD_SCALINGS:
        problems.append('load_scaling %r: one of %s' % (cls.load_scaling, ', '.join(LOAD_SCALINGS)))
    if not catalogue:
        if cls.mesh_switch is not None:
            problems.append('mesh_switch %r: only catalogue effects switch the stiffness builder; '
                            'change spec.pair_stiffness_n_m in apply() instead' % (cls.mesh_switch,))
        if cls.paper:
            problems.append('paper = True: only the paper\'s own effects (the catalogue) are paper effects')
    if cls.apply is Effect.apply and cls.mesh_switch is None:
        problems.append('apply(self, spec): not implemented (write the effect into the spec)')
    if not isinstance(cls.requires, tuple) or not all(isinstance(r, str) for r in cls.requires):
        problems.append('requires: a tuple of effect names')
    return problems

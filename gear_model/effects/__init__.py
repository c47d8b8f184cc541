"""Registry of physical effects: name -> Effect class (one file per effect).

The catalogue is the modules named in ``CATALOGUE`` below (one module per
effect, in application order). Effects from outside the package join it with
:func:`load_file` / :func:`load_dir` (a model YAML's ``effect_files``, the
``--effects-dir`` option) or through the entry-point group
``gear_bench.effects`` (an effect shipped as a pip package); they are
applied after the catalogue's, in the order they were registered. Every
class is checked against the Effect contract
(:func:`gear_model.effects.base.contract_problems`) when it registers; a file
that does not import, a name that clashes, a class that breaks the contract
is an :class:`EffectError` naming the file and line.

``registered()`` is the registry with the entry points loaded;
``catalogue()`` the machine-readable descriptions used by the diagnosis and
``gear-bench effects``.
"""
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import sys
import traceback
import types

from gear_model.effects.base import (ENTRY_KINDS, LOAD_SCALINGS, SIGNATURE_KINDS, Effect, EffectParameter,
                                     contract_problems)
from gear_model.physics.parameters import ParameterError

__all__ = ['Effect', 'EffectParameter', 'EffectError', 'ENTRY_KINDS', 'LOAD_SCALINGS', 'SIGNATURE_KINDS',
           'REGISTRY', 'CATALOGUE', 'ENTRY_POINT_GROUP', 'PAPER_EFFECTS', 'registered', 'get', 'origin',
           'source_file', 'catalogue', 'load_file', 'load_dir', 'load_entry_points']

#: module name (= effect name) of every catalogue effect, in application order
CATALOGUE = (
    'temperature_softening', 'offline_meshing', 'backlash', 'thermal_backlash',
    'static_transmission_error', 'pinion_runout', 'wheel_runout', 'tooth_defect',
    'sliding_friction', 'profile_error', 'input_shaft_compliance',
)
#: Entry-point group of effects shipped as pip packages (the value: a module or an Effect subclass).
ENTRY_POINT_GROUP = 'gear_bench.effects'
#: The package the modules of effect files are registered under (``<package>.<file>_<hash>``).
USER_PACKAGE = 'gear_bench_user_effects'


class EffectError(ParameterError):
    """An effect from outside the catalogue that cannot be used: ``field`` names the file (and line)."""


def _catalogue():
    registry, origins = {}, {}
    for module in CATALOGUE:
        mod = importlib.import_module('gear_model.effects.' + module)
        cls = mod.EFFECT
        problems = contract_problems(cls, catalogue=True)
        if cls.name != module or problems:
            raise RuntimeError('catalogue effect module {}: {}'.format(module, problems or 'registers ' + cls.name))
        registry[cls.name] = cls
        origins[cls.name] = 'catalogue: gear_model/effects/%s.py' % module
    return registry, origins


#: name -> Effect subclass, in application order (catalogue, then effects from outside as registered)
REGISTRY, _ORIGINS = _catalogue()

#: The paper's own model (Xiong et al. 2024): config/models/paper.yaml switches these on.
PAPER_EFFECTS = tuple(name for name, cls in REGISTRY.items() if cls.paper)

_FILES = {}                 # absolute path of a loaded effect file -> names it registered
_entry_points_loaded = False


def _where(cls):
    """``file:line`` of a class definition (best effort)."""
    try:
        return '%s:%d' % (inspect.getsourcefile(cls), inspect.getsourcelines(cls)[1])
    except (OSError, TypeError):
        return getattr(cls, '__module__', '?')


def _register(cls, source):
    """Add a class from outside the catalogue after checking the contract; EffectError naming ``source``."""
    where = _where(cls) if isinstance(cls, type) else source
    problems = contract_problems(cls)
    if problems:
        raise EffectError(where, getattr(cls, '__name__', cls), 'breaks the Effect contract (docs/effects.md): '
                          + '; '.join(problems))
    known = REGISTRY.get(cls.name)
    if known is not None and known is not cls:
        raise EffectError(where, cls.name, 'the effect name is taken by %s; rename the effect (name = ...)'
                          % _ORIGINS[cls.name])
    missing = [r for r in cls.requires if r not in REGISTRY]
    if missing:
        raise EffectError(where, cls.requires, 'requires unknown effect(s) %s; register them first' % missing)
    REGISTRY[cls.name] = cls
    _ORIGINS[cls.name] = 'file ' + where if source.startswith('file ') else '%s (%s)' % (source, where)
    return cls.name


def _classes_of(module):
    """The module's ``EFFECT`` (a class or tuple of classes), else every Effect subclass defined in it."""
    declared = getattr(module, 'EFFECT', None)
    if declared is not None:
        return list(declared) if isinstance(declared, (tuple, list)) else [declared]
    return [obj for obj in vars(module).values()
            if isinstance(obj, type) and issubclass(obj, Effect) and obj is not Effect
            and obj.__module__ == module.__name__]


def _import_error(path, exc):
    """EffectError at the line of ``path`` where importing it failed."""
    if isinstance(exc, SyntaxError) and exc.filename and os.path.abspath(exc.filename) == path:
        line = exc.lineno
    else:
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if os.path.abspath(f.filename) == path]
        line = frames[-1].lineno if frames else None
    field = path if line is None else '%s:%d' % (path, line)
    return EffectError(field, type(exc).__name__, 'the effect file does not import: %s' % exc)


def load_file(path):
    """Import one effect file and register the Effect subclasses it defines; their names.

    A file loaded before is not imported again. EffectError naming the file
    (and line) when it does not exist, does not import, defines no Effect
    subclass, or defines one that breaks the contract or clashes.
    """
    path = os.path.abspath(os.fspath(path))
    if path in _FILES:
        return _FILES[path]
    if not os.path.isfile(path) or not path.endswith('.py'):
        raise EffectError('effect file', path, 'the path of an existing Python file (.py) with an Effect subclass')
    digest = hashlib.sha1(path.encode()).hexdigest()[:10]
    module_name = '%s.%s_%s' % (USER_PACKAGE, os.path.splitext(os.path.basename(path))[0], digest)
    # the namespace the file's module lives in, so that its classes pickle by name (a diagnosis' workers)
    sys.modules.setdefault(USER_PACKAGE, types.ModuleType(USER_PACKAGE))
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:    # any failure of foreign code is reported as the file's error
        del sys.modules[module_name]
        raise _import_error(path, exc) from None
    classes = _classes_of(module)
    if not classes:
        raise EffectError(path, None, 'defines no subclass of gear_model.effects.Effect (see gear-bench new-effect)')
    names = tuple(_register(cls, 'file ' + path) for cls in classes)
    _FILES[path] = names
    return names


def load_dir(directory):
    """Load every ``*.py`` in ``directory`` (not ``_*.py`` nor ``test_*.py``), sorted; the names registered."""
    directory = os.path.abspath(os.fspath(directory))
    if not os.path.isdir(directory):
        raise EffectError('--effects-dir', directory, 'an existing directory of effect files (*.py)')
    names = []
    for entry in sorted(os.listdir(directory)):
        if entry.endswith('.py') and not entry.startswith(('_', 'test_')):
            names.extend(load_file(os.path.join(directory, entry)))
    return tuple(names)


def load_entry_points():
    """Register the effects of the ``gear_bench.effects`` entry points (once); the names registered."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return ()
    _entry_points_loaded = True
    names = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        source = 'entry point %s = %s' % (ep.name, ep.value)
        try:
            obj = ep.load()
        except Exception as exc:    # a broken plug-in is named, never a traceback
            frames = traceback.extract_tb(exc.__traceback__)
            where = '%s:%d' % (frames[-1].filename, frames[-1].lineno) if frames else ep.value
            raise EffectError(where, ep.name, '%s does not import: %s: %s' % (source, type(exc).__name__, exc)) \
                from None
        classes = [obj] if isinstance(obj, type) else _classes_of(obj)
        names.extend(_register(cls, source) for cls in classes if REGISTRY.get(cls.name) is not cls)
    return tuple(names)


def registered():
    """The registry (name -> Effect subclass, application order) with the entry points loaded."""
    load_entry_points()
    return REGISTRY


def get(name):
    """The Effect class registered as ``name``; ParameterError naming the valid names."""
    registry = registered()
    try:
        return registry[name]
    except (KeyError, TypeError):
        raise ParameterError('effects.' + str(name), name,
                             'unknown effect; valid: %s (an effect from outside the catalogue: name its file in '
                             'the model\'s effect_files or pass --effects-dir)' % ', '.join(registry)) from None


def origin(name):
    """Where effect ``name`` comes from (catalogue module, file and line, or entry point)."""
    get(name)
    return _ORIGINS[name]


def source_file(name):
    """Absolute path of the file that defines effect ``name`` if it comes from outside the catalogue, else None."""
    cls = get(name)
    if _ORIGINS[name].startswith('catalogue'):
        return None
    try:
        return os.path.abspath(inspect.getsourcefile(cls))
    except TypeError:
        return None


def catalogue():
    """``Effect.describe()`` of every registered effect, with its ``origin``."""
    return [dict(cls.describe(), origin=_ORIGINS[name]) for name, cls in registered().items()]

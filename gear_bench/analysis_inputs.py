"""What compare, calibrate and diagnose read: the bag, the model file and the measurement chain.

The chain is the model file's ``sensors`` (a calibration writes the fitted
values there), else what the bench recorded in the bag
(``daq/sensor_parameters``), else the documented defaults with a warning
(:func:`gear_model.bench.chain.resolve_chain`). Every failure is one line naming
the file or field and the fix (:class:`InputError`).
"""
import os

import yaml

from gear_bench.bags.reader import BagError, load_measurement
from gear_model import effects
from gear_model.bench.chain import MeasurementChain, read_model_sensors, resolve_chain
from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError

__all__ = ['InputError', 'load_effects', 'load_model', 'load_inputs', 'check_output', 'add_window_argument',
           'add_effects_dir_argument', 'parse_window']


class InputError(ValueError):
    """A bag or model file the analysis cannot use; the message is the one line to print."""


def add_effects_dir_argument(parser):
    """The ``--effects-dir DIR`` option (repeatable): effects from outside the catalogue."""
    parser.add_argument('--effects-dir', metavar='DIR', action='append', default=[],
                        help='load the effect files (*.py) in DIR besides the catalogue (repeatable; '
                             'docs/effects.md)')


def load_effects(directories):
    """Register the effects of every ``--effects-dir``; their names (InputError naming file and line)."""
    names = []
    for directory in directories or ():
        try:
            names.extend(effects.load_dir(directory))
        except ParameterError as exc:
            raise InputError(str(exc)) from None
    return tuple(names)


def load_model(model_path=None, effects_dirs=()):
    """``(GearPairModel, path)`` of a model file (default config/models/paper.yaml), after the
    effects of ``effects_dirs`` are registered."""
    load_effects(effects_dirs)
    path = model_path or default_model_path()
    try:
        return GearPairModel.from_yaml(path), path
    except yaml.YAMLError as exc:
        raise InputError('model file %s is not valid YAML (%s); fix the file or pass --model '
                         'config/models/paper.yaml' % (path, str(exc).replace('\n', ' '))) from None
    except ParameterError as exc:
        raise InputError('model file %s: %s' % (path, exc)) from None
    except OSError as exc:
        raise InputError('model file %s cannot be read (%s); pass --model with an existing file'
                         % (path, exc.strerror or exc)) from None


def parse_window(text):
    """``--window START:END`` [s] -> (start, end); InputError naming the fix."""
    if text is None:
        return None
    try:
        start, end = (float(x) for x in text.split(':'))
    except ValueError:
        raise InputError('--window %r: give START:END in seconds from the bag\'s start, e.g. 0:60' % text) from None
    return start, end


def add_window_argument(parser):
    """The ``--window START:END`` option of compare, calibrate and diagnose."""
    parser.add_argument('--window', metavar='START:END', default=None,
                        help='analyse only the messages stamped START..END s after the bag\'s first one '
                             '(a bag too long to read whole)')


def load_inputs(bag_path, model_path=None, window=None, effects_dirs=()):
    """``(measurement, model, chain, model_path)`` for an analysis of ``bag_path``
    (``window``: the ``--window`` text, or None for the whole bag; ``effects_dirs``: the
    ``--effects-dir`` directories).

    The chain's source and any fallback are appended to ``measurement.warnings``.
    """
    model, path = load_model(model_path, effects_dirs)
    try:
        MeasurementChain.from_mapping(read_model_sensors(model.sensors), field='sensors')
    except ParameterError as exc:
        raise InputError('%s: %s' % (path, exc)) from None
    try:
        measurement = load_measurement(bag_path, window_s=parse_window(window))
    except (BagError, ParameterError) as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError('bag %s cannot be read (%s)' % (bag_path, exc.strerror or exc)) from None
    try:
        chain, warnings = resolve_chain(model.sensors, os.path.abspath(path), measurement.sensor_parameters)
    except ParameterError as exc:
        raise InputError('%s: %s' % (bag_path, exc)) from None
    measurement.warnings.extend(warnings)
    return measurement, model, chain, path


def check_output(path, option, directory=False):
    """InputError before any work if ``path`` (a file, or with ``directory`` a directory to
    create or fill) cannot be written: its parent must be an existing, writable directory."""
    path = os.path.abspath(path)
    if directory and os.path.isdir(path):
        parent = path
    elif os.path.isdir(path):
        raise InputError('%s %s is a directory: give a file name' % (option, path))
    else:
        parent = os.path.dirname(path)
    if not os.path.isdir(parent):
        raise InputError('%s %s: the directory %s does not exist; create it or give another path'
                         % (option, path, parent))
    if not os.access(parent, os.W_OK):
        raise InputError('%s %s: the directory %s is not writable' % (option, path, parent))

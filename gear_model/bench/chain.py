"""The measurement chain: what the bench's sensors do to the signals a model predicts.

A model predicts shaft angles, torques and the mesh acceleration; the bench
measures them through its encoders, torque-speed meters and accelerometer.
:class:`MeasurementChain` holds the parameters of those sensors that an
analysis needs to compare like with like (the ``encoders``,
``torque_meters`` and ``accelerometer`` node parameters of
``config/bench.yaml``, validated by the sensor models of
:mod:`gear_model.bench.sensors`):

* encoders: counts per revolution (quantization floor);
* torque meters: zero offset and span (gain), ``T_meas = gain T + offset``;
* accelerometer: the transmissibility of the path gear -> bearing seat
  (``loa_path_gain``), its structural mode (``loa_resonance_hz``,
  ``loa_damping_ratio``), and what the seat responds to (``response``: the
  gears' relative acceleration, or the mesh deflection's; a form, not a
  value: :data:`gear_model.bench.sensors.AccelerometerModel.RESPONSES`).

Where it comes from (:func:`resolve_chain`): the model file's ``sensors``
section (a calibration writes the fitted values there), else the values the
bench recorded in the bag (topic ``daq/sensor_parameters``, published by the
sensor nodes), else the documented defaults of the sensor models
(docs/nodes.md) with a warning.
"""
import functools
import inspect
import json
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from gear_model.physics.parameters import SENSOR_NODES, ParameterError, node_parameters
from gear_model.bench.sensors import AccelerometerModel, EncoderModel, TorqueMeterModel

__all__ = ['MeasurementChain', 'SENSOR_NODES', 'SENSOR_PARAMETERS_TOPIC', 'sensor_parameters_json',
           'parse_sensor_parameters', 'read_model_sensors', 'resolve_chain']

#: Sensor node (gear_model.physics.parameters.SENSOR_NODES) -> the sensor model class that validates its parameters.
_MODELS = dict(zip(SENSOR_NODES, (EncoderModel, TorqueMeterModel, AccelerometerModel)))
#: Topic (relative to the bench namespace) on which each sensor node publishes its parameters
#: (std_msgs/String, JSON ``{"node": name, "parameters": {...}}``, transient local).
SENSOR_PARAMETERS_TOPIC = 'daq/sensor_parameters'


def _keys(node):
    cls = _MODELS[node]
    return tuple(getattr(cls, 'KEYS', ('pulses_per_rev', 'quadrature_factor')))


def _defaults(node):
    """The sensor model's own defaults (documented in docs/nodes.md)."""
    sig = inspect.signature(_MODELS[node].__init__)
    return {k: sig.parameters[k].default for k in _keys(node)}


def sensor_parameters_json(node, mapping):
    """JSON text of one sensor node's parameters, as published on :data:`SENSOR_PARAMETERS_TOPIC`."""
    if node not in _MODELS:
        raise ParameterError('node', node, 'one of ' + ', '.join(SENSOR_NODES))
    values = dict(_defaults(node))
    values.update({k: v for k, v in mapping.items() if k in values})
    return json.dumps({'node': node, 'parameters': values}, sort_keys=True)


def parse_sensor_parameters(texts):
    """``{node: parameters}`` from the JSON texts of :data:`SENSOR_PARAMETERS_TOPIC` messages.

    Raises ParameterError naming the message when one is not such a JSON document.
    """
    out = {}
    for i, text in enumerate(texts):
        try:
            doc = json.loads(text)
            node, params = doc['node'], doc['parameters']
        except (ValueError, KeyError, TypeError):
            raise ParameterError('%s message %d' % (SENSOR_PARAMETERS_TOPIC, i), text[:80],
                                 'JSON {"node": name, "parameters": {...}} as the sensor nodes publish it') from None
        if node in _MODELS and isinstance(params, dict):
            out[node] = params
    return out


@dataclass(frozen=True)
class MeasurementChain:
    """Validated sensor parameters of one bench (SI units, names as the node parameters).

    Attributes
    ----------
    encoders, torque_meters, accelerometer : tuple of (name, value)
        Every parameter of that sensor model (defaults filled in).
    source : str
        Where the values came from (model file, bag, defaults).
    """

    encoders: tuple
    torque_meters: tuple
    accelerometer: tuple
    source: str = 'defaults'

    @classmethod
    def from_mapping(cls, mapping, source='defaults', field='sensors'):
        """From ``{node: {parameter: value}}``; missing nodes/parameters get the defaults.

        Unknown nodes or parameters and invalid values raise ParameterError
        naming ``<field>.<node>.<parameter>``.
        """
        if mapping is None:
            mapping = {}
        if not isinstance(mapping, dict):
            raise ParameterError(field, mapping, 'a mapping {encoders|torque_meters|accelerometer: {...}}')
        unknown = sorted(set(mapping) - set(_MODELS))
        if unknown:
            raise ParameterError('%s.%s' % (field, unknown[0]), mapping[unknown[0]],
                                 'unknown sensor; valid: ' + ', '.join(SENSOR_NODES))
        nodes = {}
        for node in SENSOR_NODES:
            given = mapping.get(node) or {}
            if not isinstance(given, dict):
                raise ParameterError('%s.%s' % (field, node), given, 'a mapping {parameter: value}')
            values = _defaults(node)
            bad = sorted(set(given) - set(values))
            if bad:
                raise ParameterError('%s.%s.%s' % (field, node, bad[0]), given[bad[0]],
                                     'unknown parameter; valid: ' + ', '.join(values))
            values.update(given)
            try:
                _MODELS[node](**values)
            except ParameterError as exc:
                raise ParameterError('%s.%s.%s' % (field, node, exc.field), exc.value, exc.valid) from None
            except TypeError as exc:
                raise ParameterError('%s.%s' % (field, node), given, str(exc)) from None
            nodes[node] = tuple(values.items())
        return cls(source=source, **nodes)

    def node(self, name):
        """Parameters of one sensor node as a dict."""
        return dict(getattr(self, name))

    def to_dict(self):
        """``{node: {parameter: value}}`` (the model file's ``sensors`` section)."""
        return {node: self.node(node) for node in SENSOR_NODES}

    def with_values(self, values, source=None):
        """A new chain with ``{'<node>.<parameter>': value}`` changed (validated)."""
        tree = self.to_dict()
        for key, value in values.items():
            node, _, name = key.partition('.')
            if node not in tree or name not in tree[node]:
                raise ParameterError('sensors.' + key, value, 'a parameter of ' + ', '.join(SENSOR_NODES))
            tree[node][name] = value
        return MeasurementChain.from_mapping(tree, source or self.source)

    def value(self, key):
        """One parameter by ``'<node>.<parameter>'``."""
        node, _, name = key.partition('.')
        return self.node(node)[name]

    @property
    def counts_per_rev(self):
        """Encoder counts per revolution (lines x quadrature factor)."""
        e = self.node('encoders')
        return int(e['pulses_per_rev']) * int(e['quadrature_factor'])

    def true_torques(self, input_measured_nm, output_measured_nm):
        """Shaft torques behind the meters: ``(T_meas - offset) / gain`` for input and output [N m]."""
        t = self.node('torque_meters')
        return ((np.asarray(input_measured_nm) - t['input_offset_n_m']) / t['input_gain'],
                (np.asarray(output_measured_nm) - t['output_offset_n_m']) / t['output_gain'])

    def torque_response(self, frequency_hz, sample_rate_hz):
        """Complex gain of the input torque meter at ``frequency_hz`` (measured / shaft torque): its span
        times its signal conditioner's first-order low-pass, as the bench's meter model discretises it."""
        t = self.node('torque_meters')
        return t['input_gain'] * _first_order_response(float(t['input_bandwidth_hz']), float(sample_rate_hz),
                                                       frequency_hz)

    @property
    def accel_source(self):
        """The model spectrum the accelerometer is compared with, by its forms: ``'accel'`` (the relative
        acceleration dte'' averaged over +-1 sample), ``'accel_deflection'`` (the mesh deflection's,
        response ``mesh_deflection``), each with ``_point`` when the DAQ samples the instant (sampling
        ``point``)."""
        a = self.node('accelerometer')
        key = 'accel_deflection' if a['response'] == 'mesh_deflection' else 'accel'
        return key + '_point' if a['sampling'] == 'point' else key

    def accel_response(self, frequency_hz, sample_rate_hz):
        """Complex gain of the line-of-action path at ``frequency_hz`` (measured / mesh acceleration).

        ``loa_path_gain`` times the structural mode ``w^2 / (s^2 + 2 zeta w s + w^2)``
        as the bench's accelerometer model discretises it (zero-order hold at
        the DAQ rate), so that the order-domain prediction equals filtering the
        replayed acceleration sample by sample.
        """
        a = self.node('accelerometer')
        return a['loa_path_gain'] * _mode_response(float(a['loa_resonance_hz']), float(a['loa_damping_ratio']),
                                                   float(sample_rate_hz), np.asarray(frequency_hz, dtype=float))


def _first_order_response(cutoff_hz, sample_rate_hz, frequency_hz):
    """Response of the exact discrete first-order low-pass of the torque meters (sensors._FirstOrderLowPass)."""
    a = math.exp(-2.0 * math.pi * cutoff_hz / sample_rate_hz)
    z = np.exp(-2j * math.pi * np.asarray(frequency_hz, dtype=float) / sample_rate_hz)
    return (1.0 - a) / (1.0 - a * z)


@functools.lru_cache(maxsize=256)
def _discrete_mode(resonance_hz, damping_ratio, sample_rate_hz):
    """ZOH discretisation (b, a) of the mount mode (a matrix exponential: cached per mode)."""
    w = 2.0 * math.pi * resonance_hz
    num, den, _ = signal.cont2discrete(([w * w], [1.0, 2.0 * damping_ratio * w, w * w]),
                                       1.0 / sample_rate_hz, method='zoh')
    return np.ravel(num), np.ravel(den)


def _mode_response(resonance_hz, damping_ratio, sample_rate_hz, frequency_hz):
    b, a = _discrete_mode(resonance_hz, damping_ratio, sample_rate_hz)
    _, h = signal.freqz(b, a, worN=np.atleast_1d(frequency_hz), fs=sample_rate_hz)
    return h.reshape(np.shape(frequency_hz))


def read_model_sensors(value):
    """A model's ``sensors`` as ``{node: {parameter: value}}``: a mapping as it is, or the sensor nodes' sections
    of the ROS params file it names (only the chain's parameters of them), or None."""
    if not isinstance(value, str):
        return value
    return {node: {k: v for k, v in node_parameters(value, node).items() if k in _defaults(node)}
            for node in SENSOR_NODES}


def resolve_chain(model_sensors=None, model_path=None, bag_sensors=None):
    """The chain an analysis uses, and the warnings that say where it came from.

    Parameters
    ----------
    model_sensors : dict or str, optional
        The model file's ``sensors`` section (wins, per parameter): a mapping, or a params
        file's path (:func:`read_model_sensors`).
    model_path : str, optional
        The model file (named in ``source``).
    bag_sensors : dict, optional
        ``{node: parameters}`` the bench recorded in the bag.

    Returns
    -------
    (MeasurementChain, list of str)
    """
    warnings = []
    tree = {node: {k: v for k, v in values.items() if k in _defaults(node)}
            for node, values in (bag_sensors or {}).items() if node in _MODELS}
    # (a bag recorded by another version may carry keys this one does not know: they are skipped)
    parts = ['bag'] if tree else []
    model_sensors = read_model_sensors(model_sensors)
    if model_sensors:
        given = MeasurementChain.from_mapping(model_sensors, field='sensors')   # the user's file: strict
        for node, values in model_sensors.items():
            tree.setdefault(node, {}).update({k: given.node(node)[k] for k in (values or {})})
        parts.insert(0, 'model file %s' % (model_path or ''))
    missing = [n for n in SENSOR_NODES if n not in tree]
    if missing:
        warnings.append('the bag records no sensor parameters of %s and the model file names none: '
                        'using the documented defaults of docs/nodes.md (run `gear-bench calibrate` '
                        'on a healthy run to fit them)' % ', '.join(missing))
        parts.append('defaults for ' + ', '.join(missing))
    return MeasurementChain.from_mapping(tree, source=' + '.join(parts)), warnings

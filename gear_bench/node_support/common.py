"""Helpers shared by every bench node: parameters, status messages, clean shutdown.

Usage in a node file (ros2/demos style)::

    PARAMETERS = (
        ParamSpec('ramp_rate_rpm_per_s', 600.0, 'setpoint ramp [rpm/s]', min_value=1.0),
        ParamSpec('mode', 'plant', 'plant or predictor', choices=('plant', 'predictor')),
    )

    class ServoDrive(BenchNode):
        def __init__(self):
            super().__init__('servo_drive')
            self.params = declare_parameters(self, PARAMETERS)   # SimpleNamespace

    def main(args=None):
        return run_node(ServoDrive, args)

``declare_parameters`` declares every parameter up front, checks the type and
range of each override (``--params-file`` or ``-p``) and refuses overrides of
parameters the node does not have, raising :class:`NodeParameterError` whose
message names the parameter, the value and the valid range. ``run_node`` turns
that into a one-line error on stderr and exit code 2, and turns SIGINT/SIGTERM
into a clean shutdown with exit code 0 (no traceback), a second signal during the
shutdown included.
"""
import dataclasses
import faulthandler
import inspect
import math
import os
import re
import signal
import sys
import threading
from types import SimpleNamespace

import numpy as np
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray, String

from gear_bench.nodes import BENCH_NODES
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_model.bench.chain import SENSOR_PARAMETERS_TOPIC, sensor_parameters_json

__all__ = ['BenchNode', 'ParamSpec', 'NodeParameterError', 'declare_parameters', 'run_node', 'ignore_stop_signals',
           'resolve_config_path', 'time_msg', 'diagnostic_array', 'diagnostic_array_of', 'topic_publishers', 'OK', 'WARN', 'ERROR',
           'EXIT_PARAMETER_ERROR', 'TEARDOWN_DEADLINE_SIGNAL', 'TYPED_QOS', 'BENCH_NODES', 'build_physics', 'SensorNode', 'last_sample_ns']

#: 50 Hz typed topics: reliable like DEFAULT_QOS but a history of 100 (2 s at 50 Hz), so a
#: lockstep run at full speed-up does not overwrite messages a recorder has not taken yet.
TYPED_QOS = QoSProfile(reliability=DEFAULT_QOS.reliability, history=DEFAULT_QOS.history, depth=100,
                       durability=DEFAULT_QOS.durability)

#: Latched topics (the sensor parameters): reliable, transient local, the last message kept.
LATCHED_QOS = QoSProfile(reliability=DEFAULT_QOS.reliability, history=DEFAULT_QOS.history, depth=1,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Exit code of a node refusing its parameters.
EXIT_PARAMETER_ERROR = 2

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR

#: Parameters rclpy itself declares on every node (always accepted as overrides).
_RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
#: Override prefixes rclpy handles itself.
_RCLPY_PREFIXES = ('qos_overrides.',)

_TYPES = {
    bool: (ParameterType.PARAMETER_BOOL, 'a bool (true/false)'),
    int: (ParameterType.PARAMETER_INTEGER, 'an integer'),
    float: (ParameterType.PARAMETER_DOUBLE, 'a double (e.g. 1.0)'),
    str: (ParameterType.PARAMETER_STRING, 'a string'),
    'str[]': (ParameterType.PARAMETER_STRING_ARRAY, 'a list of strings'),
    'float[]': (ParameterType.PARAMETER_DOUBLE_ARRAY, 'a list of doubles'),
}


class NodeParameterError(ValueError):
    """A node parameter with a wrong name, type or value.

    Parameters
    ----------
    node : str
        Node name.
    name : str
        Parameter name.
    value : object
        Offending value.
    valid : str
        What is valid and how to fix it.
    """

    def __init__(self, node, name, value, valid):
        self.node, self.name, self.value, self.valid = node, name, value, valid
        super().__init__(f'{node}: parameter {name!r} = {value!r} is invalid: {valid}')


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """Declaration of one node parameter.

    Parameters
    ----------
    name : str
        Parameter name; names its unit (``_rpm``, ``_n_m``, ``_s`` ...).
    default : bool, int, float, str or list
        Default value; its Python type is the parameter type (a float
        parameter also accepts an integer override, e.g. ``speed_up: 1``).
    description : str
        One line with the unit, shown by ``ros2 param describe``.
    min_value, max_value : float, optional
        Inclusive numeric range (each element for lists).
    choices : tuple, optional
        Allowed values of a string parameter.
    kind : str, optional
        ``'str[]'`` or ``'float[]'`` for list parameters (inferred from a
        non-empty default).
    runtime : bool
        Settable while the node runs (``ros2 param set``; the node checks the new value with
        its own callback); every other parameter is read-only after the start.
    """

    name: str
    default: object
    description: str
    min_value: float = None
    max_value: float = None
    choices: tuple = None
    kind: object = None
    runtime: bool = False

    @property
    def type_key(self):
        if self.kind is not None:
            return self.kind
        if isinstance(self.default, (list, tuple)):
            if not self.default:
                raise ValueError(f'{self.name}: give kind= for an empty list default')
            return 'str[]' if isinstance(self.default[0], str) else 'float[]'
        return type(self.default)

    def valid_text(self):
        """Human-readable valid range."""
        parts = [_TYPES[self.type_key][1]]
        if self.choices is not None:
            parts.append('one of ' + ', '.join(repr(c) for c in self.choices))
        if self.min_value is not None and self.max_value is not None:
            parts.append(f'in [{self.min_value:g}, {self.max_value:g}]')
        elif self.min_value is not None:
            parts.append(f'>= {self.min_value:g}')
        elif self.max_value is not None:
            parts.append(f'<= {self.max_value:g}')
        return 'expected ' + ' '.join(parts) + f' ({self.description})'

    def check(self, node_name, value):
        """Return ``value`` coerced to the parameter type, or raise NodeParameterError."""
        key = self.type_key
        if key is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if key in ('str[]', 'float[]') and value is None:
            value = []          # '-p name:=[]' arrives untyped
        if key == 'float[]':
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value] if isinstance(value, (list, tuple)) else value
        ok_type = {
            bool: isinstance(value, bool),
            int: isinstance(value, int) and not isinstance(value, bool),
            float: isinstance(value, float),
            str: isinstance(value, str),
            'str[]': isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value),
            'float[]': isinstance(value, (list, tuple)) and all(isinstance(v, float) for v in value),
        }[key]
        if not ok_type:
            raise NodeParameterError(node_name, self.name, value, self.valid_text())
        numbers = value if key == 'float[]' else [value] if key in (int, float) else []
        for v in numbers:
            if (math.isnan(v) or (self.min_value is not None and v < self.min_value)
                    or (self.max_value is not None and v > self.max_value)):
                raise NodeParameterError(node_name, self.name, value, self.valid_text())
        if self.choices is not None and value not in self.choices:
            raise NodeParameterError(node_name, self.name, value, self.valid_text())
        return list(value) if isinstance(value, tuple) else value


def physics_default(owner, name):
    """The default of ``name`` in gear_model bench class ``owner`` (a dataclass field or an
    ``__init__`` argument): one default for the class and the node that builds it."""
    if dataclasses.is_dataclass(owner):
        return next(f.default for f in dataclasses.fields(owner) if f.name == name)
    return inspect.signature(owner.__init__).parameters[name].default


def physics_param(owner, name):
    """The ParamSpec of a numeric parameter that gear_model bench class ``owner`` checks:
    its range, description and unit from ``owner.RANGES`` (the one statement of them) and its
    default from the class (:func:`physics_default`)."""
    valid = owner.RANGES[name]
    return ParamSpec(name, physics_default(owner, name), valid.label, min_value=valid.low, max_value=valid.high)


def _overrides(node):
    """Parameter overrides addressed to ``node`` (params files and ``-p``), name -> value.

    rclpy keeps them in ``Node._parameter_overrides`` (filled by rcl from the
    node's ``--ros-args``, matching ``/**``, node-name and namespace keys of
    every ``--params-file``); there is no public getter in this rclpy.
    """
    return {name: p.value for name, p in node._parameter_overrides.items()}




def _warn_unknown_sections(node, argv):
    """Log params-file sections that can match no bench node (a typo there is silently ignored by rcl)."""
    files = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == '--params-file']
    for path in files:
        try:
            with open(path, encoding='utf-8') as fh:
                tree = yaml.safe_load(fh) or {}
        except (OSError, yaml.YAMLError):
            continue      # rcl has already parsed the file; nothing to add
        for key in tree if isinstance(tree, dict) else ():
            last = str(key).rstrip('/').split('/')[-1]
            if last and '*' not in last and last not in BENCH_NODES:
                node.get_logger().warning(
                    f'params file {path}: section {key!r} matches no bench node '
                    f'({", ".join(BENCH_NODES)}); its parameters are not used')


def _set_range(descriptor, spec):
    """The spec's numeric range as the descriptor's ``floating_point_range`` / ``integer_range`` (what
    ``ros2 param describe`` shows); an open end is the type's largest value."""
    if spec.min_value is None and spec.max_value is None:
        return
    if spec.type_key is int:
        low = -2**63 if spec.min_value is None else int(math.ceil(spec.min_value))
        high = 2**63 - 1 if spec.max_value is None else int(math.floor(spec.max_value))
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    elif spec.type_key is float:
        low = -sys.float_info.max if spec.min_value is None else float(spec.min_value)
        high = sys.float_info.max if spec.max_value is None else float(spec.max_value)
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


def declare_parameters(node, specs):
    """Declare ``specs`` on ``node``, validate overrides, return the values.

    Parameters
    ----------
    node : rclpy.node.Node
        Node created with the default ``allow_undeclared_parameters=False`` and
        ``automatically_declare_parameters_from_overrides=False``.
    specs : sequence of ParamSpec
        Every parameter of the node.

    Returns
    -------
    types.SimpleNamespace
        ``values.<name>`` for every spec.

    Raises
    ------
    NodeParameterError
        An override names an undeclared parameter, has the wrong type or is
        out of range.
    """
    node_name = node.get_name()
    _warn_unknown_sections(node, sys.argv)
    overrides = _overrides(node)
    known = {s.name for s in specs}
    unknown = sorted(n for n in overrides if n not in known and n not in _RCLPY_PARAMETERS
                     and not n.startswith(_RCLPY_PREFIXES))
    if unknown:
        raise NodeParameterError(
            node_name, unknown[0], overrides[unknown[0]],
            'no such parameter on this node; known parameters: ' + ', '.join(sorted(known)))
    values = {}
    for spec in specs:
        value = spec.check(node_name, overrides.get(spec.name, spec.default))
        descriptor = ParameterDescriptor(name=spec.name, type=_TYPES[spec.type_key][0],
                                         description=spec.description, read_only=not spec.runtime,
                                         additional_constraints=spec.valid_text())
        _set_range(descriptor, spec)
        node.declare_parameter(spec.name, Parameter(spec.name, value=value).value,
                               descriptor, ignore_override=True)
        values[spec.name] = value
    return SimpleNamespace(**values)


def resolve_config_path(node_name, parameter, path):
    """Absolute path of a config file given as node parameter ``parameter``.

    A relative path is looked up in the working directory, then in the source
    tree (next to ``gear_bench/``), then in ``<sys.prefix>/share/gear_bench``.

    Raises
    ------
    NodeParameterError
        The file is in none of these places.
    """
    if os.path.isabs(path):
        candidates = [path]
    else:
        repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        candidates = [os.path.abspath(path), os.path.join(repo, path),
                      os.path.join(sys.prefix, 'share', 'gear_bench', path)]
    for c in candidates:
        if os.path.isfile(c):
            return c
    raise NodeParameterError(node_name, parameter, path,
                             'file not found (looked in %s)' % ', '.join(candidates))


def time_msg(t_ns):
    """builtin_interfaces/Time of an integer time in ns."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)


UNKNOWN_GRAPH_NODE_NAME = '_NODE_NAME_UNKNOWN_'
"""What the DDS graph reports as a publisher's node name before the node's own announcement arrived."""
UNNAMED_PUBLISHER = 'unnamed (not yet in the ROS graph)'
"""How a status lists such a publisher: it is named in a later status, once discovery has caught up."""


def topic_publishers(node, subscriptions):
    """Fully qualified names of the nodes publishing on the topics of ``subscriptions`` (from the ROS
    graph), comma-separated and sorted: who commands an actuator, for its status. A publisher the graph
    knows only by its endpoint so far (discovery race) is listed as ``UNNAMED_PUBLISHER``."""
    names = set()
    for sub in subscriptions:
        for info in node.get_publishers_info_by_topic(sub.topic_name):
            if info.node_name == UNKNOWN_GRAPH_NODE_NAME:
                names.add(UNNAMED_PUBLISHER)
            else:
                names.add(info.node_namespace.rstrip('/') + '/' + info.node_name)
    return ','.join(sorted(names))


def diagnostic_array(t_ns, name, hardware_id, level, message, values):
    """DiagnosticArray with one status.

    Parameters
    ----------
    t_ns : int
        Stamp, ns (bench time: the block time the status refers to).
    name, hardware_id : str
        Status name (the node) and the emulated device.
    level : int
        ``OK``, ``WARN`` or ``ERROR``.
    message : str
        Short human-readable state (the reason when not OK).
    values : dict
        Key (with unit) -> value, formatted with ``repr`` for floats.
    """
    return diagnostic_array_of(t_ns, [(name, hardware_id, level, message, values)])


def diagnostic_array_of(t_ns, statuses):
    """DiagnosticArray with several statuses, each ``(name, hardware_id, level, message, values)``
    as :func:`diagnostic_array`'s arguments."""
    msg = DiagnosticArray()
    msg.header.stamp = time_msg(t_ns)
    for name, hardware_id, level, message, values in statuses:
        status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
        status.values = [KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        msg.status.append(status)
    return msg


class BenchNode(Node):
    """rclpy ``Node`` whose publishers and subscriptions carry no middleware event handlers.

    rclpy gives each publisher and subscription two QoS event handlers by
    default (incompatible QoS, incompatible type) that only log a warning.
    Destroying them under the EventsExecutor was seen to block a node's
    teardown for good (docs/reliability.md), so bench nodes create none: an
    explicit ``event_callbacks`` is still honoured. What is given up: the
    warning when a foreign endpoint offers an incompatible QoS (``ros2 topic
    info --verbose`` shows the QoS of every endpoint).
    """

    def create_publisher(self, *args, **kwargs):
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, *args, **kwargs):
        kwargs.setdefault('event_callbacks', SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(*args, **kwargs)


class SideNode:
    """A :class:`BenchNode` in its own context, spun in its own thread, for a process that is
    not a node itself (the launcher's sequencer, the benchmark's monitor).

    :meth:`close` stops the spinning before it shuts the context down: shutting
    a context down destroys its nodes, and a timer or subscription callback still
    running in the spin thread then fails on the destroyed node (seen in CI,
    2026-12-20: ``InvalidHandle`` in the sequencer's timer).
    """

    def __init__(self, name, namespace, executor_class=EventsExecutor, **node_kwargs):
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = BenchNode(name, namespace=namespace, context=self.context, **node_kwargs)
        self._executor = executor_class(context=self.context)
        self._executor.add_node(self.node)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self):
        """Start spinning (after the node's publishers, subscriptions and timers are made)."""
        self._thread.start()

    def _spin(self):
        try:
            while not self._stopping.is_set() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            pass

    def close(self, join_timeout_s=5.0):
        """Stop spinning (the callback in progress ends), then destroy the node and the context."""
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(join_timeout_s)
        rclpy.try_shutdown(context=self.context)    # destroys self.node
        self._thread.join(join_timeout_s)


def run_node(node_class, args=None):
    """Run ``node_class()`` until SIGINT/SIGTERM, then end the process with its exit code.

    Signals only set a flag: the executor loop (``spin_once`` with a 0.1 s
    timeout) finishes the callback in progress and stops, so no callback is
    cut off by a shut-down context (no traceback on Ctrl-C).

    SIGUSR1 prints the stack of every thread to stderr (faulthandler), for a
    node that does not stop. The executor is rclpy's EventsExecutor (C++): about a third of the
    SingleThreadedExecutor's CPU per received message (measured 97-116 us
    against 361 us for a 48 kB block at 1 kHz on this machine). The node may
    define ``start()`` (called once spinning is set up, e.g. to start a worker
    thread), ``close()`` (stop threads, flush; called before the node is
    destroyed) and ``exit_code`` (returned; a failed worker sets it and sends
    SIGTERM to its own process).

    The process ends here (``os._exit``, after the rclpy teardown and a flush
    of stdout/stderr): Python's finalization would destroy what is left of
    rclpy's pybind11 objects in no set order. Exit code 0 after a clean
    shutdown, ``EXIT_PARAMETER_ERROR`` when the node refused its parameters
    (message on stderr), the node's ``exit_code`` when its worker failed,
    ``-TEARDOWN_DEADLINE_SIGNAL`` when the rclpy teardown passed its deadline.

    Parameters
    ----------
    node_class : callable
        Builds the node.
    args : list of str, optional
        Command line (default ``sys.argv``).
    """
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # `kill -USR1 <pid>`: every thread's Python stack on stderr, even with the main thread in C++ (a hang)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.RCLError as exc:     # a malformed --ros-args (rcl parses it here)
        print('[ERROR] %s: %s' % (node_class.__name__, ros_arguments_error(exc)), file=sys.stderr, flush=True)
        os._exit(EXIT_PARAMETER_ERROR)
    node = half_built = None
    code = 0
    executor = EventsExecutor()
    try:
        half_built = node_class.__new__(node_class)
        half_built.__init__()
        node, half_built = half_built, None
        executor.add_node(node)
        if hasattr(node, 'start'):
            node.start()
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        code = getattr(node, 'exit_code', 0)
    except NodeParameterError as exc:
        print(f'[ERROR] {exc}', file=sys.stderr, flush=True)
        code = EXIT_PARAMETER_ERROR
    finally:
        if node is not None and hasattr(node, 'close'):
            node.close()
        ignore_stop_signals()
        _teardown(executor, node, half_built)
    # skip Python's finalization: rclpy's handles are gone, nothing is left to flush (close() did)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


#: Longest wait [s] for the rclpy teardown (destroy the node, shut the executor and the context
#: down): past it every thread's stack goes to stderr, and one second later the kernel ends the
#: process with TEARDOWN_DEADLINE_SIGNAL.
TEARDOWN_DEADLINE_S = 5

#: How a process whose rclpy teardown passed its deadline ends (exit status -14): SIGALRM, whose
#: default action needs no GIL (the blocked call holds it) and which nothing else sends a node.
TEARDOWN_DEADLINE_SIGNAL = signal.SIGALRM


def _destroy_half_built(node):
    """Destroy a node whose constructor raised (a refused parameter), before the context goes.

    Left to the garbage collector (when the exception is dropped) its rcl
    handles went in no set order: a node exiting on a parameter error once
    ended with SIGSEGV there instead of its exit code (docs/reliability.md).
    """
    try:
        node.handle
    except AttributeError:      # rclpy's Node.__init__ did not get as far as creating the node
        return
    node.destroy_node()


def ros_arguments_error(exc):
    """One-line text for the RCLError rcl raises on a malformed ``--ros-args`` (no C source lines)."""
    text = str(exc).replace('failed to initialize rcl: ', '')
    text = re.sub(r', at /\S+:\d+', '', text)
    return ('the ROS arguments were refused: %s; the syntax is --ros-args -p name:=value '
            '-r __ns:=/namespace --params-file FILE' % text)


def _teardown(executor, node, half_built=None):
    """Destroy the node (or the ``half_built`` one whose constructor raised), the executor and
    the context, with a deadline that needs no GIL.

    Fast DDS was seen to block for good while deleting a DataWriter or a QoS
    event of a node stopping with its peers (docs/reliability.md); the call
    holds the GIL, so no Python code runs until it returns. faulthandler's
    watchdog thread (C) prints the stacks at the deadline, ``alarm`` has the
    kernel end the process a second later. Everything the node held was
    flushed by ``close()`` before.
    """
    faulthandler.dump_traceback_later(TEARDOWN_DEADLINE_S)
    signal.signal(TEARDOWN_DEADLINE_SIGNAL, signal.SIG_DFL)
    signal.alarm(TEARDOWN_DEADLINE_S + 1)
    if node is not None:
        executor.remove_node(node)
        node.destroy_node()
    if half_built is not None:
        _destroy_half_built(half_built)
    executor.shutdown()
    rclpy.try_shutdown()
    rclpy.get_default_context().destroy()
    signal.alarm(0)
    faulthandler.cancel_dump_traceback_later()


def ignore_stop_signals():
    """Ignore SIGINT and SIGTERM from here on: the process is on its way out.

    Python's finalization puts the handlers it installed back to SIG_DFL, so a
    second Ctrl-C in the ~0.3 s of interpreter and DDS teardown (``ros2
    launch`` forwards one) would kill the process with rc 130 / -2; ignored
    handlers it leaves alone.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def build_physics(node, factory, *args, **kwargs):
    """``factory(*args, **kwargs)`` turning a gear_model ``ParameterError`` into NodeParameterError.

    For the physics objects a node builds from its parameters (their own
    validation names the same fields as the node parameters).
    """
    from gear_model.physics.parameters import ParameterError
    try:
        return factory(*args, **kwargs)
    except ParameterError as exc:
        raise NodeParameterError(node.get_name(), exc.field, exc.value, exc.valid) from None


def load_program(node, scenario):
    """:class:`gear_model.bench.actuators.ProgramCursor` of the node's ``scenario`` parameter, or None if empty."""
    from gear_model.bench.actuators import ProgramCursor, load_scenario
    if not scenario:
        return None
    path = resolve_config_path(node.get_name(), 'scenario', scenario)
    return ProgramCursor(build_physics(node, load_scenario, path))


class SensorNode(BenchNode):
    """Base of the DAQ sensor nodes: plant block in, measured block (same t0_ns, seq) out.

    Subclasses give ``model_factory(sample_rate_hz)`` (a gear_model.bench.sensors
    model), the output topic and ``publish_typed(block, window)`` for the
    50 Hz typed topic, called once per ``TYPED_PERIOD_S`` of bench time (every
    second 10 ms block) with ``window``, the measured samples of that window
    (its blocks, in order). The node's parameters are published once,
    latched, on ``daq/sensor_parameters`` (std_msgs/String, JSON): a recorder
    keeps them in the bag, where compare, calibrate and diagnose find the
    bench's measurement chain.

    Parameters
    ----------
    node_name : str
    parameters : sequence of ParamSpec
    output_topic : str
        Block topic relative to the namespace (``daq/encoders``).
    """

    #: Period of the typed topics [s] (50 Hz).
    TYPED_PERIOD_S = 0.02

    def __init__(self, node_name, parameters, output_topic):
        super().__init__(node_name)
        self.params = declare_parameters(self, parameters)
        self.sample_rate_hz = 50_000
        self.model = build_physics(self, self.model_factory, self.sample_rate_hz)
        self.blocks_in = 0
        self._window = []
        self._block_pub = self.create_publisher(Float64MultiArray, output_topic, BLOCK_QOS)
        self.create_subscription(Float64MultiArray, 'truth/plant', self._on_plant, BLOCK_QOS)
        # the sensor's parameters, latched, so that a recorder puts them in the bag (gear_model.bench.chain)
        self._parameters_pub = self.create_publisher(String, SENSOR_PARAMETERS_TOPIC, LATCHED_QOS)
        self._parameters_pub.publish(String(data=sensor_parameters_json(node_name, vars(self.params))))

    def model_factory(self, sample_rate_hz):
        raise NotImplementedError

    def publish_typed(self, block, window):
        raise NotImplementedError

    def _on_plant(self, msg):
        block = msg_to_block(msg)
        if self.blocks_in == 0 and block.fs_hz != self.sample_rate_hz:
            self.sample_rate_hz = block.fs_hz
            self.model = build_physics(self, self.model_factory, self.sample_rate_hz)
        measured = self.model.measure(block.channels, block.data)
        self.blocks_in += 1
        self._block_pub.publish(block_to_msg(block.t0_ns, block.fs_hz, block.seq,
                                             self.model.CHANNELS, measured))
        self._window.append(measured)
        every = max(1, int(round(self.TYPED_PERIOD_S * block.fs_hz / block.n_samples)))
        if block.seq % every == every - 1:
            self.publish_typed(block, np.concatenate(self._window))
            self._window = []


def last_sample_ns(block):
    """Acquisition time of the last sample of ``block`` [ns]."""
    return block.t0_ns + (block.n_samples - 1) * block.period_ns
